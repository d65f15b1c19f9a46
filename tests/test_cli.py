# SPDX-License-Identifier: GPL-3.0-or-later
"""The headless command line, run as users run it: ``python -m jewel_mirror ...``."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, cwd=None, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "jewel_mirror", *map(str, args)],
        cwd=cwd or ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_report_prints_the_product_report():
    proc = cli("report", ROOT / "examples" / "stud_earrings.json")
    assert proc.returncode == 0, proc.stderr
    assert "left_stone" in proc.stdout and "0.500" in proc.stdout and "g metal" in proc.stdout
    assert "reading" in proc.stderr and "weighing" in proc.stderr  # a line per step


def test_bad_config_exits_2_with_one_message_and_writes_nothing(tmp_path):
    data = json.loads((ROOT / "examples" / "solitaire_ring.json").read_text())
    data["parts"][1]["params"]["prongs"] = 12
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    out = tmp_path / "out"
    out.mkdir()
    (out / "bad.report.json").write_text("earlier good report")
    proc = cli("report", bad, "--out", out, "--no-picture")
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert errors == [f"error: {bad}: parts[1].params.prongs: got 12, expected an integer in [3, 8]"]
    assert "Traceback" not in proc.stderr
    assert (out / "bad.report.json").read_text() == "earlier good report"
    assert sorted(p.name for p in out.iterdir()) == ["bad.report.json"]


def test_validate_checks_every_file(tmp_path):
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    proc = cli("validate", *sorted((ROOT / "examples").glob("*.json")), broken)
    assert proc.returncode == 2
    assert proc.stdout.count("ok ") == 6
    assert "broken.json: (syntax)" in proc.stderr


def test_schema_command_prints_the_published_schema():
    proc = cli("schema")
    assert proc.returncode == 0
    assert proc.stdout == (ROOT / "schemas" / "jewel.schema.json").read_text()


@pytest.mark.slow
@pytest.mark.matrix
@pytest.mark.blender
def test_demo_runs_the_whole_product_on_bundled_samples(tmp_path):
    """The README's demo: report + picture, export, a turntable capture reconstructed, a
    generated mirror video tracked at two anchors, and the mirror preview of the brooch and the
    image-based ring on it (tiny Cycles renders)."""
    # a relative --out, as `make demo` gives it: every step writes under the caller's folder
    proc = cli("demo", "--out", "demo", cwd=tmp_path, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    names = sorted(p.name for p in (tmp_path / "demo").iterdir())
    assert names == [
        "beside.ANCHORS.json",
        "capture",
        "export",
        "image_based",
        "mirror.ANCHORS.json",
        "mirror.avi",
        "preview.log",
        "preview.mp4",
        "runtime.mp4",
        "solitaire_ring.png",
        "solitaire_ring.report.csv",
        "solitaire_ring.report.html",
        "solitaire_ring.report.json",
    ]
    # the ring's turntable capture, reconstructed and worn beside the brooch
    rec = tmp_path / "demo" / "image_based"
    assert (rec / "jewel.glb").read_bytes()[:4] == b"glTF" and (rec / "model.json").is_file()
    log = (tmp_path / "demo" / "preview.log").read_text()
    assert "view layer JM colour:image_based/capture" in log and "crystal_brooch/crystal" in log
    _check_demo_mirror(tmp_path / "demo", proc.stderr)
    png = (tmp_path / "demo" / "solitaire_ring.png").read_bytes()
    assert png.startswith(b"\x89PNG")
    import numpy as np
    from PIL import Image

    image = np.asarray(Image.open(tmp_path / "demo" / "solitaire_ring.png").convert("RGB"), dtype=float)
    assert image.shape == (256, 256, 3)
    # the jewel is in the picture: a good part of it differs from the plain studio background
    background = image[:8, :8].mean(axis=(0, 1))
    jewel = np.abs(image - background).max(axis=2) > 30
    assert 0.05 < jewel.mean() < 0.8
    # gold is yellow: among the jewel's pixels, many have red and green well above blue
    yellow = jewel & (image[..., 0] > image[..., 2] + 30) & (image[..., 1] > image[..., 2] + 15)
    assert yellow.sum() > 0.1 * jewel.sum()
    report = json.loads((tmp_path / "demo" / "solitaire_ring.report.json").read_text())
    assert report["stones"][0]["carat_each"] == pytest.approx(1.0, abs=1e-3)
    assert "data:image/png;base64," in (tmp_path / "demo" / "solitaire_ring.report.html").read_text()
    assert "rendering" in proc.stderr
    # quiet: our progress lines only, none of Blender's render log (Cycles prints it on fd 1)
    for line in (proc.stdout + proc.stderr).splitlines():
        assert not line.startswith(("Fra:", "Saved:", "Time:")) and " | Sample " not in line, line
    steps = [line for line in proc.stderr.splitlines() if line.startswith("demo: ")]
    assert len(steps) >= 8 and steps[-1].startswith("demo: done"), steps


def _check_demo_mirror(out, stderr):
    import cv2
    import numpy as np

    for jewel in ("solitaire_ring", "crystal_brooch"):
        assert (out / "export" / f"{jewel}.glb").read_bytes()[:4] == b"glTF"
        graph = json.loads((out / "export" / f"{jewel}.passgraph.json").read_text())
        assert graph["passes"][-1]["output"] == "screen"
    anchors = json.loads((out / "mirror.ANCHORS.json").read_text())
    assert anchors["frame_count"] == 12 and not any(f["lost"] for f in anchors["frames"])
    for made in ("preview.mp4", "runtime.mp4"):  # Blender's preview and the web runtime
        video, preview = cv2.VideoCapture(str(out / "mirror.avi")), cv2.VideoCapture(str(out / made))
        frames = 0
        while True:
            ok_v, raw = video.read()
            ok_p, shown = preview.read()
            if not (ok_v and ok_p):
                break
            frames += 1
            assert shown.shape == raw.shape == (180, 240, 3)
            # the mirror shows the recording flipped, with the brooch on it: a compact part of the
            # picture differs from the flipped recording, the rest is the recording
            changed = np.abs(shown.astype(int) - raw[:, ::-1].astype(int)).max(axis=2) > 40
            assert 0.005 < changed.mean() < 0.3, (made, frames, changed.mean())
        assert frames == 12 and not (ok_v or ok_p), made
    assert "frame 11 (12/12)" in stderr and "demo: done" in stderr
