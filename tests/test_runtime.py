# SPDX-License-Identifier: GPL-3.0-or-later
"""The runtime mirror (runtime/, a page on three.js) in a real headless browser.

Debian's Chromium runs the page (WebGL 2 on SwiftShader); the exports are Blender's exporter's,
the video a real file decoded by OpenCV's frame server, the anchors the tracking format. What a
person would notice is asserted: the jewel where its anchor is and nowhere else, the mirrored
video untouched around it, a lost anchor hiding it, an edited graph changing the picture, the
page's own message for bad input, no console error."""

from __future__ import annotations

import base64
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from clips import make_clip, reconstruct, second_anchors

from jewel_mirror.mirror.chromium import executable
from jewel_mirror.mirror.cli import PageError, Session

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
W, H = 160, 120
LOST = (7, 8)

pytestmark = pytest.mark.slow


def _executable_or_skip():
    try:
        return executable()
    except Exception as e:  # noqa: BLE001 - the set-up installs it; say so rather than fail obscurely
        pytest.fail(f"the runtime's tests need Chromium: {e}")


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Every bundled example exported by the command line (Blender's exporter)."""
    _executable_or_skip()
    out = tmp_path_factory.mktemp("exports")
    r = subprocess.run(
        [sys.executable, "-m", "jewel_mirror", "export", *map(str, EXAMPLES), "--out", str(out), "--workers", "1"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def turntable_jewel(tmp_path_factory):
    """An image-based jewel: the synthetic gem's turntable capture reconstructed by the command
    line, with its jewel.glb (the Blender stage)."""
    from jewel_mirror.turntable import synthetic

    d = tmp_path_factory.mktemp("turntable")
    v, f = synthetic.gem_mesh()
    synthetic.write_capture(d / "capture", v, f, np.arange(-88, 89, 8.0), 64)
    r = reconstruct(d / "capture", d / "gem")
    assert r.returncode == 0, r.stderr[-3000:]
    return d / "gem" / "jewel.glb"


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 160x120 mirror recording, 12 frames, the anchor lost on frames 7 and 8."""
    d = tmp_path_factory.mktemp("clip")
    return make_clip(d, n=12, lost=LOST, w=W, h=H)


def mirrored_frames(video) -> list[np.ndarray]:
    """The video's frames as the mirror shows them (RGB, flipped left-right)."""
    cap = cv2.VideoCapture(str(video))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(np.ascontiguousarray(f[:, ::-1, ::-1]))
    return out


def outside(box, shape, grow=1) -> np.ndarray:
    """Mask of the picture outside a pixel box [x0, y0, x1, y1] grown by ``grow``."""
    m = np.ones(shape[:2], bool)
    if box is not None:
        x0, y0, x1, y1 = box
        m[max(0, y0 - grow) : y1 + grow, max(0, x0 - grow) : x1 + grow] = False
    return m


def diff(a, b) -> np.ndarray:
    return np.abs(a.astype(np.int16) - b.astype(np.int16)).max(axis=2)


def render_all(session, frames=None):
    return [session.render(i) for i in (frames if frames is not None else session.range)]


def one_anchor(anchors):
    return [("clip", Path(anchors))]


# ---------------------------------------------------------------------------------------------
# Every example and a turntable jewel
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", [p.stem for p in EXAMPLES] + ["turntable"])
def test_each_jewel_worn_over_the_mirrored_video(name, exports, turntable_jewel, clip):
    video, anchors = clip
    glb = turntable_jewel if name == "turntable" else exports / f"{name}.glb"
    ref = mirrored_frames(video)
    with Session([(glb, None)], video, one_anchor(anchors)) as s:
        frames = render_all(s)
        errors = s.console_errors()
        log = "\n".join(s.log)
    assert not errors, errors
    assert len(frames) == 12
    key = next(iter(frames[0][1]["boxes"]))
    for i, (rgb, stats) in enumerate(frames):
        d = diff(rgb, ref[i])
        box = stats["boxes"][key]
        if i in LOST:  # hidden: nothing but the mirrored video, and its passes left out
            assert stats["hidden"] == [key] and box is None
            assert d.mean() < 1.0, (i, d.mean())
            assert stats["executed"] < stats["total"]
            continue
        assert box is not None and not stats["hidden"]
        out = outside(box, rgb.shape)
        assert d[out].mean() < 1.0, (i, d[out].mean())
        assert d[~out].max() > 40, (i, d[~out].max())  # the jewel is there
        assert stats["executed"] == stats["total"]
    assert "WebGL 2 on" in log and "SwiftShader" in log


def test_the_jewel_moves_with_its_anchor(exports, tmp_path):
    """Shifting the anchors by 20 px to the right in the recording moves the jewel 20 px to the
    left in the mirror."""
    video, a1 = make_clip(tmp_path, n=3, w=W, h=H)
    a2 = second_anchors(a1, (20.0, 0.0), "shifted")
    ref = mirrored_frames(video)[1]
    boxes = []
    for a in (a1, a2):
        with Session([(exports / "crystal_brooch.glb", None)], video, [("a", Path(a))]) as s:
            rgb, stats = s.render(1)
        box = stats["boxes"]["crystal_brooch"]
        boxes.append(np.array(box, float))
        assert diff(rgb, ref)[outside(box, rgb.shape)].mean() < 1.0
    centre = [(b[0] + b[2]) / 2 for b in boxes]
    assert abs((centre[0] - centre[1]) - 20.0) <= 1.0, boxes
    assert abs(boxes[0][1] - boxes[1][1]) <= 1 and abs(boxes[0][3] - boxes[1][3]) <= 1


# ---------------------------------------------------------------------------------------------
# Against the Blender preview and the Python camera model
# ---------------------------------------------------------------------------------------------
def _psnr(a, b, mask):
    e = ((a.astype(np.float64) - b.astype(np.float64)) ** 2)[mask].mean()
    return 10 * np.log10(255.0**2 / max(e, 1e-12))


def _blender_extent(scene, root, frame, W, H):
    """Where Blender's camera puts the jewel's bounds (their box in the jewel's frame, as the
    runtime takes them) at ``frame``: [x0, y0, x1, y1], pixel centres."""
    import mathutils
    from bpy_extras.object_utils import world_to_camera_view

    scene.frame_set(frame)
    inv = root.matrix_world.inverted()
    pts = []
    for o in root.children_recursive:
        if o.type == "MESH":
            rel = inv @ o.matrix_world
            pts += [rel @ mathutils.Vector(c) for c in o.bound_box]
    lo = [min(p[k] for p in pts) for k in range(3)]
    hi = [max(p[k] for p in pts) for k in range(3)]
    uv = []
    for x in (lo[0], hi[0]):
        for y in (lo[1], hi[1]):
            for z in (lo[2], hi[2]):
                c = world_to_camera_view(scene, scene.camera, root.matrix_world @ mathutils.Vector((x, y, z)))
                uv.append((c.x * W - 0.5, (1 - c.y) * H - 0.5))
    uv = np.array(uv)
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def test_screen_position_agrees_with_the_blender_preview(bpy_empty, exports, tmp_path):
    """The same jewel, video and anchors in the Blender preview and the runtime: where its
    bounds fall on every frame, by Blender's own camera and by the page's, within 1 px; the
    pictures (Cycles 16 spp against the runtime) compared on the jewel's region, printed."""
    from skimage.metrics import structural_similarity

    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, render, setup

    video, anchors = make_clip(tmp_path, n=4, w=W, h=H)
    inputs, frames = media.load_inputs(video, anchors)
    cfg = config.load(ROOT / "examples" / "crystal_brooch.json")
    scene, state = setup.build_preview(
        cfg, inputs, engine="cycles", samples=16, frames=frames, scene=bpy_empty.context.scene
    )
    root = state.jewels[0]
    ref = mirrored_frames(video)
    with Session([(exports / "crystal_brooch.glb", None)], video, one_anchor(anchors)) as s:
        runtime = render_all(s)
    for i, (rgb, stats) in enumerate(runtime):
        ours = np.array(stats["bounds"]["crystal_brooch"])
        theirs = _blender_extent(scene, root, state.frame_start + i, W, H)
        print(f"frame {i}: bounds runtime {ours.round(2)} Blender {theirs.round(2)}")
        np.testing.assert_allclose(ours, theirs, atol=1.0)
        if i == 2:
            blender = render.render_frame(scene, state.frame_start + i, str(tmp_path / "b.png"))
            box = stats["boxes"]["crystal_brooch"]
            region = ~outside(box, rgb.shape, grow=0)
            ssim = structural_similarity(rgb, blender, channel_axis=2, data_range=255)
            changed = [diff(img, ref[i]) > 40 for img in (rgb, blender)]
            iou = (changed[0] & changed[1]).sum() / max((changed[0] | changed[1]).sum(), 1)
            print(
                f"frame {i} against the preview (Cycles 16): jewel region PSNR "
                f"{_psnr(rgb, blender, region):.2f} dB, picture SSIM {ssim:.3f}, changed-pixel IoU {iou:.2f}"
            )
            assert diff(rgb, blender)[outside(box, rgb.shape, grow=8)].mean() < 1.5


def test_camera_model_and_alignment_agree_with_python(clip):
    """runtime/src/camera.js and formats.js under node against the preview's Python: anchor poses
    (mirror, rotation, depth), the projection onto pixel centres, and the alignment of anchors in
    time (other frame rates, shorter and longer anchors)."""
    from jewel_mirror.addon.camera import anchor_to_camera
    from jewel_mirror.preview import media
    from jewel_mirror.preview.setup import _mirrored_K
    from jewel_mirror.tracking.anchors import read_anchors

    _video, anchors = clip
    doc = read_anchors(anchors)
    recs = [f for f in doc["frames"] if not f["lost"]]
    # a rigid anchor too (position_mm), and a skewed camera
    skew = json.loads(json.dumps(doc))
    skew["intrinsics"][0][1] = 3.0
    rigid = dict(recs[2], position_mm=[12.0, -8.0, 400.0])
    cases = [(r, doc, 0.3) for r in recs] + [(recs[1], skew, 0.25), (rigid, doc, 0.3)]
    media_K = _mirrored_K(doc)
    pts = [[0.01, 0.02, -0.3], [-0.05, 0.01, -0.5], [0.0, 0.0, -1.0]]
    align_cases = [(doc, 30.0, 12), (doc, 15.0, 6), (doc, 60.0, 24), (doc, 30.0, 20), (doc, 30.0, 5)]
    req = {
        "poses": [{"rec": r, "doc": d, "distance": dist} for r, d, dist in cases],
        "align": [{"doc": d, "fps": f, "frames": n} for d, f, n in align_cases],
        "projections": [{"K": media_K.tolist(), "W": W, "H": H, "near": 0.01, "far": 100, "points": pts}],
    }
    out = json.loads(
        subprocess.run(
            ["node", str(ROOT / "tests" / "js" / "runtime_check.mjs")],
            input=json.dumps(req),
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
        ).stdout
    )
    for (r, d, dist), pose in zip(cases, out["poses"]):
        loc, R = anchor_to_camera(r, d, dist, True)
        np.testing.assert_allclose(pose["position"], loc, atol=1e-9)
        np.testing.assert_allclose(pose["rotation"], R, atol=1e-9)
    for p, uv in zip(pts, out["projections"][0]):  # a point of pixel (u, v) by K: that pixel's centre
        x, y, z = p
        K = media_K
        u = K[0, 0] * x / -z + K[0, 1] * (-y / -z) + K[0, 2]
        v = K[1, 1] * (-y / -z) + K[1, 2]
        np.testing.assert_allclose(uv, [u, v], atol=1e-6)
    for (d, fps, n), got in zip(align_cases, out["align"]):
        want, notes = media.align(d, fps, n)
        assert [None if w is None else w["index"] for w in want] == [
            None if g is None else g["index"] for g in got["value"]["records"]
        ]
        assert got["value"]["notes"] == notes


# ---------------------------------------------------------------------------------------------
# The graph executed is the exported one
# ---------------------------------------------------------------------------------------------
def _edited_export(exports, tmp_path, name, edit):
    folder = tmp_path / f"edited_{name}"
    folder.mkdir()
    shutil.copy(exports / "crystal_brooch.glb", folder)
    graph = json.loads((exports / "crystal_brooch.passgraph.json").read_text())
    edit(graph)
    (folder / "crystal_brooch.passgraph.json").write_text(json.dumps(graph))
    return folder / "crystal_brooch.glb"


def _composite(graph):
    return next(p for p in graph["passes"] if p["kind"] == "composite")


def test_edited_graph_changes_the_frames(exports, clip, tmp_path):
    video, anchors = clip
    ref = mirrored_frames(video)[2]

    def reverse(g):
        _composite(g)["params"]["layers"].reverse()

    def no_shadows(g):
        _composite(g)["params"]["shadows"] = []

    pictures = {}
    for name, edit in (("as_exported", None), ("reversed", reverse), ("no_shadows", no_shadows)):
        glb = exports / "crystal_brooch.glb" if edit is None else _edited_export(exports, tmp_path, name, edit)
        with Session([(glb, None)], video, one_anchor(anchors)) as s:
            pictures[name] = s.render(2)
            assert not s.console_errors()
    base, stats = pictures["as_exported"]
    box = stats["boxes"]["crystal_brooch"]
    # reversed: the crystal drawn first, the plate over it: the crystal's pixels change
    rev = diff(pictures["reversed"][0], base)
    assert rev.max() > 40 and rev[outside(box, rev.shape)].max() == 0
    # without shadows: the shadow's pixels beyond the jewel are the video again
    plain = pictures["no_shadows"][0]
    shadowed = diff(base, ref) > 3
    jewel = diff(plain, ref) > 3
    shadow_only = shadowed & ~jewel
    assert shadow_only.sum() > 30, shadow_only.sum()
    assert diff(plain, ref)[shadow_only].mean() < 1.0
    assert pictures["no_shadows"][1]["passes"] == stats["passes"]  # the passes are the same


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda g: g["passes"][1].update(kind="sparkle"), "passes[1].kind: got 'sparkle'"),
        (
            lambda g: g["passes"].insert(
                1, dict(g["passes"][1], kind="shadow", id="shadow:x", output="rt.mask:crystal_brooch/plate")
            ),
            "'shadow' is reserved",
        ),
        (lambda g: g.update(version="2.0.0"), "version: got '2.0.0'"),
        (lambda g: g.update(version="1.9.0"), "no newer than 1.1"),
        (lambda g: g["passes"][1].update(shader="jm_colour_sparkly"), "passes[1].shader"),
    ],
)
def test_a_graph_it_cannot_execute_stops_with_its_name(exports, clip, tmp_path, edit, field, capsys):
    from jewel_mirror.cli import main

    video, anchors = clip
    glb = _edited_export(exports, tmp_path, "bad", edit)
    out = tmp_path / "frames"
    assert main(["mirror", str(glb), "--video", str(video), "--anchors", str(anchors), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "crystal_brooch.passgraph.json" in err and field in err, err
    assert not out.exists() or not list(out.glob("*.png"))


# ---------------------------------------------------------------------------------------------
# Bad input: one message naming the file and what was expected, exit 2, no output
# ---------------------------------------------------------------------------------------------
def _not_ours(path):
    js = json.dumps({"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0}).encode()
    js += b" " * (-len(js) % 4)
    path.write_bytes(
        b"glTF"
        + (2).to_bytes(4, "little")
        + (12 + 8 + len(js)).to_bytes(4, "little")
        + len(js).to_bytes(4, "little")
        + b"JSON"
        + js
    )
    return path


def test_a_connection_the_browser_drops_prints_nothing(capfd):
    """A page closed while it sends a frame (the browser resets the connection mid-request) is
    no error of the frame server's: nothing is printed (a traceback reached the user before)."""
    import socket
    import struct
    import time

    from jewel_mirror.mirror.server import MirrorServer

    with MirrorServer() as server:
        c = socket.create_connection(("127.0.0.1", server.port))
        c.sendall(b"POST /sink/0 HTTP/1.1\r\nHost: x\r\nContent-Length: 1000000\r\n\r\n" + b"x" * 1000)
        time.sleep(0.2)
        c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # a reset
        c.close()
        time.sleep(0.5)
        with socket.create_connection(("127.0.0.1", server.port)) as ok:  # and it still serves
            ok.sendall(b"GET /nothing HTTP/1.1\r\nHost: x\r\n\r\n")
            assert ok.recv(64).startswith(b"HTTP/1.1 404")
    assert capfd.readouterr().err == ""


def test_bad_input_is_named_and_writes_nothing(exports, clip, tmp_path, capsys):
    from jewel_mirror.cli import main

    video, anchors = clip
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(exports / "solitaire_ring.glb", alone)
    other_video, other_anchors = make_clip(tmp_path, n=2, w=80, h=60, name="other")
    broken = tmp_path / "broken.avi"
    broken.write_text("not a video")
    cases = [
        (
            [str(alone / "solitaire_ring.glb"), "--video", video, "--anchors", anchors],
            ["solitaire_ring.glb", "passgraph", "beside it"],
        ),
        (
            [str(_not_ours(tmp_path / "plain.glb")), "--video", video, "--anchors", anchors],
            ["plain.glb", "a Jewel Mirror export"],
        ),
        (
            [str(exports / "solitaire_ring.glb"), "--video", video, "--anchors", other_anchors],
            ["other.ANCHORS.json", "frame_size", "[160, 120]"],
        ),
        ([str(exports / "solitaire_ring.glb"), "--video", str(broken), "--anchors", anchors], ["broken.avi", "decode"]),
        (
            [str(exports / "solitaire_ring.glb"), "--video", video, "--anchors", str(tmp_path / "none.json")],
            ["none.json", "existing"],
        ),
        (
            [str(exports / "solitaire_ring.glb") + "@nowhere", "--video", video, "--anchors", anchors],
            ["nowhere", "one of the anchors given: clip"],
        ),
    ]
    for k, (args, words) in enumerate(cases):
        out = tmp_path / f"out{k}.mp4"
        assert main(["mirror", *map(str, args), "--out", str(out)]) == 2, args
        err = capsys.readouterr().err
        assert err.count("error:") == 1 and all(w in err for w in words), (words, err)
        assert "Traceback" not in err
        assert not out.exists() and not list(tmp_path.glob(f".out{k}*")), list(tmp_path.iterdir())
    del other_video


def test_a_jewel_file_is_exported_first(clip, tmp_path):
    """The command takes a jewel file: exported through Blender first, then worn; stdout has only
    the output's path, the progress goes to stderr."""
    video, anchors = clip
    out = tmp_path / "frames"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "jewel_mirror",
            "mirror",
            str(ROOT / "examples" / "signet_ring.json"),
            "--video",
            str(video),
            "--anchors",
            str(anchors),
            "--out",
            str(out),
            "--frames",
            "2:5",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip() == str(out)
    assert sorted(p.name for p in out.iterdir()) == ["frame_00002.png", "frame_00003.png", "frame_00004.png"]
    assert "exporting" in r.stderr and "frame 4 (3/3)" in r.stderr and "SwiftShader" in r.stderr
    ref = mirrored_frames(video)[3]
    picture = cv2.imread(str(out / "frame_00003.png"))[..., ::-1]
    assert diff(picture, ref).max() > 40 and diff(picture, ref).mean() < 20


def test_a_failed_run_keeps_the_good_output(exports, clip, tmp_path, capsys):
    """A failure after a good run leaves the good file as it was (atomic output)."""
    from jewel_mirror.cli import main

    video, anchors = clip
    out = tmp_path / "good.mp4"
    assert (
        main(
            [
                "mirror",
                str(exports / "signet_ring.glb"),
                "--video",
                str(video),
                "--anchors",
                str(anchors),
                "--out",
                str(out),
                "--frames",
                "0:3",
            ]
        )
        == 0
    )
    before = out.read_bytes()
    assert (
        main(
            [
                "mirror",
                str(exports / "signet_ring.glb"),
                "--video",
                str(video),
                "--anchors",
                str(anchors),
                "--out",
                str(out),
                "--frames",
                "5:2",
            ]
        )
        == 2
    )
    assert out.read_bytes() == before
    capsys.readouterr()


# ---------------------------------------------------------------------------------------------
# Stiff and extreme cases
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pave_1000(tmp_path_factory):
    """A band with about a thousand pave stones (eleven rows all round), exported."""
    cfg = json.loads((ROOT / "examples" / "pave_band.json").read_text())
    cfg["name"] = "pave_band_1000"
    cfg["parts"][0]["params"]["width"] = 10.0
    cfg["parts"][1]["stone"]["width"] = 0.65
    cfg["parts"][1]["params"].update(rows=11, start_angle=-180, end_angle=180, gap=0.05)
    d = tmp_path_factory.mktemp("pave1000")
    (d / "pave_band_1000.json").write_text(json.dumps(cfg))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "jewel_mirror",
            "export",
            str(d / "pave_band_1000.json"),
            "--out",
            str(d),
            "--workers",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return d / "pave_band_1000.glb"


def test_a_thousand_stones_are_one_draw(pave_1000, clip):
    import re

    video, anchors = clip
    with Session([(pave_1000, None)], video, one_anchor(anchors), frames="0:2") as s:
        rgb, stats = s.render(0)
        log = "\n".join(s.log)
        assert not s.console_errors()
    parts = [int(m.group(1)) for m in re.finditer(r": (\d+) parts in 1 draw call", log)]
    assert max(parts) > 1000, log
    assert stats["boxes"]["pave_band_1000"] is not None


def _anchors_with(anchors, tmp_path, name, change):
    from jewel_mirror.tracking.anchors import read_anchors, write_anchors

    doc = read_anchors(anchors)
    change(doc)
    path = tmp_path / f"{name}.ANCHORS.json"
    write_anchors(path, doc)
    return path


def test_a_jewel_filling_the_frame_and_one_of_four_pixels(exports, clip, tmp_path):
    video, anchors = clip
    ref = mirrored_frames(video)

    def region(width):
        def change(doc):
            x, y = doc["anchor"]
            doc["region"] = [x - width / 2, y - width / 2, x + width / 2, y + width / 2]

        return change

    big = _anchors_with(anchors, tmp_path, "big", region(2.2 * W))
    tiny = _anchors_with(anchors, tmp_path, "tiny", region(8.0))
    for path, check in ((big, lambda n: n > 0.4 * W * H), (tiny, lambda n: 0 < n < 120)):
        with Session([(exports / "solitaire_ring.glb", None)], video, [("a", path)], frames="0:3") as s:
            for i in s.range:
                rgb, stats = s.render(i)
                changed = int((diff(rgb, ref[i]) > 12).sum())
                assert check(changed), (path.name, i, changed)
            assert not s.console_errors()


def test_anchors_leaving_the_frame(exports, clip, tmp_path):
    video, anchors = clip
    ref = mirrored_frames(video)

    def leave(doc):
        for k, f in enumerate(doc["frames"]):
            if f["anchor"] is not None:
                dx = [0, W * 0.55, W * 3.0][min(k, 2)]  # in, half out (mirrored: at the left), far out
                f["anchor"] = [f["anchor"][0] + dx, f["anchor"][1]]

    path = _anchors_with(anchors, tmp_path, "leaving", leave)
    with Session([(exports / "crystal_brooch.glb", None)], video, [("a", path)], frames="0:3") as s:
        (a, sa), (b, sb), (c, sc) = render_all(s)
        assert not s.console_errors()
    assert sa["boxes"]["crystal_brooch"] is not None
    x0, _y0, x1, _y1 = sb["boxes"]["crystal_brooch"]
    assert x0 == 0 and x1 < W  # cut by the frame's edge
    assert sc["hidden"] == ["crystal_brooch"] and diff(c, ref[2]).mean() < 1.0
    assert sc["executed"] < sc["total"]


def test_video_and_anchors_of_other_lengths_and_frame_rates(exports, tmp_path):
    """Anchors longer than the video are cut, anchors at twice the frame rate resampled (as the
    preview does): the same pictures as anchors that match."""
    video, anchors = make_clip(tmp_path, n=6, w=W, h=H)
    _v2, longer = make_clip(tmp_path, n=6, anchor_frames=9, w=W, h=H, name="longer")
    _v3, faster = make_clip(tmp_path, n=6, anchor_fps=60.0, anchor_frames=12, w=W, h=H, name="faster")
    glb = exports / "halo_pendant.glb"
    pictures = {}
    for name, a in (("same", anchors), ("longer", longer), ("faster", faster)):
        with Session([(glb, None)], video, [("a", Path(a))]) as s:
            pictures[name] = [rgb for rgb, _ in render_all(s)]
            log = "\n".join(s.log)
        if name == "longer":
            assert "past the video's end: ignored" in log
        if name == "faster":
            assert "anchors at 60 fps, video at 30 fps: anchors resampled" in log
    for name in ("longer", "faster"):
        for k, (a, b) in enumerate(zip(pictures["same"], pictures[name])):
            assert diff(a, b).max() <= 1, (name, k)


def test_a_frame_budget_steps_the_stones_down_and_a_met_one_changes_nothing(exports, clip):
    """A budget no frame meets steps the traced stones down, one level a frame, to their entry
    alone (the stone's pixels change, nothing outside the jewel); a budget every frame meets
    keeps them at full quality: the very pictures of no budget."""
    video, anchors = clip
    glb = exports / "solitaire_ring.glb"
    run = dict(frames="0:7", size=(640, 480))
    with Session([(glb, None)], video, one_anchor(anchors), **run) as s:
        full = render_all(s)
    with Session([(glb, None)], video, one_anchor(anchors), budget=1e5, **run) as s:
        met = render_all(s)
    with Session([(glb, None)], video, one_anchor(anchors), budget=0.001, **run) as s:
        missed = render_all(s)
        log = "\n".join(s.log)
        errors = s.console_errors()
    assert not errors, errors
    assert "frame budget 0.001 ms" in log
    assert [st["quality"]["level"] for _, st in met] == [0] * 7
    for (a, _), (b, _) in zip(full, met):
        assert np.array_equal(a, b)
    # the first frame compiles the shaders and does not count; then one level down a frame (the
    # stones' programs without dispersion were compiled when the page opened)
    assert [st["quality"]["level"] for _, st in missed] == [0, 0, 1, 2, 3, 4, 5]
    assert missed[-1][1]["quality"]["stones"] == "no internal bounce, no dispersion"
    key = next(iter(full[-1][1]["boxes"]))
    d = diff(full[-1][0], missed[-1][0])
    out = outside(full[-1][1]["boxes"][key], d.shape)
    assert d[out].max() == 0
    assert d[~out].max() > 20  # the centre stone without its internal light
    assert np.array_equal(full[1][0], missed[1][0])  # full quality until a frame was timed


def test_budget_and_profile_arguments(exports, clip, tmp_path, capsys):
    """--budget takes ms or auto (not a studio still), and the page times each pass when asked."""
    from jewel_mirror.cli import main

    video, anchors = clip
    glb = exports / "solitaire_ring.glb"
    for value in ("0", "-3", "fast"):
        code = main(
            [
                "mirror",
                str(glb),
                "--video",
                str(video),
                "--anchors",
                str(anchors),
                "--budget",
                value,
                "--out",
                str(tmp_path / "out.mp4"),
            ]
        )
        assert code == 2 and "--budget" in capsys.readouterr().err
        assert not (tmp_path / "out.mp4").exists()
    with Session(
        [(glb, None)], video, one_anchor(anchors), frames="0:2", budget="auto", page_options={"profile": True}
    ) as s:
        _rgb, stats = s.render(1)
        assert "frame budget 33.333 ms" in "\n".join(s.log)  # the clip's 30 fps
    assert {"environment faces", "environment mean", "composite"} <= set(stats["passMs"])
    assert all(ms >= 0 for ms in stats["passMs"].values())


def test_resize_mid_play_and_a_lost_context(exports, clip):
    video, anchors = clip
    with Session([(exports / "stud_earrings.glb", None)], video, one_anchor(anchors)) as s:
        small, st = s.render(3)
        s.set_size(2 * W, 2 * H)
        large, sl = s.render(3)
        assert large.shape == (2 * H, 2 * W, 3)
        b0, b1 = np.array(st["bounds"]["stud_earrings"]), np.array(sl["bounds"]["stud_earrings"])
        np.testing.assert_allclose(2 * (b0 + 0.5) - 0.5, b1, atol=0.01)  # the same place, twice as big
        s.set_size(W, H)
        before, _ = s.render(3)
        s.call("loseContext")
        s.page.wait_for_function("() => window.jewelMirror.isLost()")
        with pytest.raises(PageError, match="context is lost"):
            s.render(4)
        s.call("restoreContext")
        s.page.wait_for_function("() => !window.jewelMirror.isLost()")
        after, _ = s.render(3)
        assert diff(before, after).max() <= 1  # restored, not a dead canvas
        assert not s.console_errors()


def test_several_jewels_each_on_its_anchor(exports, turntable_jewel, clip, tmp_path):
    """The earrings on two anchors and the image-based jewel on a third: every jewel where its
    anchor is; one environment, one composition, ordered per pixel by depth."""
    video, anchors = clip
    left = second_anchors(anchors, (-45.0, 0.0), "left")
    right = second_anchors(anchors, (45.0, 0.0), "right")
    ref = mirrored_frames(video)
    with Session(
        [(exports / "stud_earrings.glb", "left"), (exports / "stud_earrings.glb", "right"), (turntable_jewel, "clip")],
        video,
        [("clip", Path(anchors)), ("left", Path(left)), ("right", Path(right))],
    ) as s:
        rgb, stats = s.render(2)
        log = "\n".join(s.log)
        assert not s.console_errors()
    boxes = stats["boxes"]
    assert set(boxes) == {"stud_earrings_left", "stud_earrings_right", "jewel"}
    centre = {k: ((b[0] + b[2]) / 2) for k, b in boxes.items()}
    # anchors moved left in the recording are on the right in the mirror
    assert centre["stud_earrings_left"] > centre["jewel"] > centre["stud_earrings_right"]
    assert "per pixel by depth: jewels" in log
    d = diff(rgb, ref[2])
    for b in boxes.values():
        assert d[b[1] : b[3], b[0] : b[2]].max() > 40


# ---------------------------------------------------------------------------------------------
# Open in Mirror, from Blender
# ---------------------------------------------------------------------------------------------
def test_open_in_mirror_serves_the_active_jewel_to_a_browser(bpy_empty, clip):
    """The operator exports the active jewel and serves the page on 127.0.0.1; a browser opened
    on the address it reports plays the jewel on its anchor, with no console error."""
    from jewel_mirror.addon.scene import create_jewel
    from jewel_mirror.domain import config
    from jewel_mirror.mirror import host
    from jewel_mirror.mirror.chromium import Browser

    bpy = bpy_empty
    video, anchors = clip
    root = create_jewel(config.load(ROOT / "examples" / "signet_ring.json"))
    bpy.context.view_layer.objects.active = root
    try:
        with pytest.raises(RuntimeError, match="bad.json.*an existing ANCHORS.json"):  # reported
            bpy.ops.jewel.open_in_mirror(video=video, anchors="bad.json", open_browser=False)
        assert bpy.ops.jewel.open_in_mirror(video=video, anchors=anchors, open_browser=False, see_setting=True) == {
            "FINISHED"
        }
        url = bpy.context.window_manager["jewel_mirror_url"]
        assert url.startswith("http://127.0.0.1:") and "frames-from=" in url and "autoplay=1" in url
        assert "see-setting=8" in url, url
        with Browser() as b:
            b.page.goto(url)
            b.page.wait_for_function(
                "() => window.jewelMirror.stats && window.jewelMirror.stats.frame >= 2", timeout=60_000
            )
            stats = b.page.evaluate("() => window.jewelMirror.stats")
            shown = b.page.evaluate("() => document.getElementById('counter').textContent")
            errors = b.console_errors()
        assert not errors, errors
        assert stats["boxes"]["signet_ring"] is not None and shown.startswith("frame ")
    finally:
        host.stop()


# ---------------------------------------------------------------------------------------------
# The page for a person
# ---------------------------------------------------------------------------------------------
def _h264(video, out):
    """The clip as MP4/H.264, a video the browser plays itself."""
    import imageio.v3 as iio

    frames = [np.ascontiguousarray(g[:, ::-1]) for g in mirrored_frames(video)]  # as recorded, RGB
    # BT.709, limited range, said in the stream: what a browser assumes of an untagged one too
    iio.imwrite(
        out,
        np.stack(frames),
        fps=30,
        codec="libx264",
        macro_block_size=1,
        output_params=[
            "-vf",
            "scale=out_color_matrix=bt709:out_range=tv",
            "-pix_fmt",
            "yuv420p",
            "-colorspace",
            "bt709",
            "-color_primaries",
            "bt709",
            "-color_trc",
            "bt709",
            "-color_range",
            "tv",
            "-crf",
            "12",
        ],
    )
    return out


def test_picked_files_play_in_the_page(exports, clip, tmp_path):
    """A person picks the export, an MP4 and the anchors: the page plays them with the video the
    browser decodes (no frame server), shows the frame counter, speed and passes, and the same
    jewel as the frame server's pictures (the page's frame budget off: by default it follows the
    video's frame rate, and SwiftShader cannot give the stones every bounce at 30 frames a second;
    the speed line says so)."""
    from jewel_mirror.mirror.chromium import Browser
    from jewel_mirror.mirror.server import MirrorServer

    video, anchors = clip
    mp4 = _h264(video, tmp_path / "clip.mp4")
    files = [exports / "halo_pendant.glb", exports / "halo_pendant.passgraph.json", mp4, Path(anchors)]
    with MirrorServer() as server, Browser() as b:
        b.page.goto(server.page_url())
        b.page.set_input_files("#files", [str(f) for f in files])
        b.page.wait_for_function(
            "() => window.jewelMirror.stats && window.jewelMirror.stats.frame >= 3", timeout=60_000
        )
        assert "(budget 33 ms)" in b.page.text_content("#speed")  # the video's 30 fps
        b.page.goto(server.page_url({"budget": "off"}))
        assert b.page.is_visible("#intro")
        b.page.set_input_files("#files", [str(f) for f in files])
        b.page.wait_for_function(
            "() => window.jewelMirror.stats && window.jewelMirror.stats.frame >= 3", timeout=60_000
        )
        b.page.click("#play")  # pause
        texts = {k: b.page.text_content(f"#{k}") for k in ("counter", "speed", "passes", "log")}
        b.page.fill("#scrub", "2")
        b.page.dispatch_event("#scrub", "input")
        b.page.wait_for_function("() => window.jewelMirror.stats.frame === 2")
        stats = b.page.evaluate("() => window.jewelMirror.stats")
        raw = base64.b64decode(b.page.evaluate("() => window.jewelMirror.pixelsBase64()"))
        picture = np.frombuffer(raw, np.uint8).reshape(H, W, 4)[..., :3]
        errors = b.console_errors()
    assert not errors, errors
    assert texts["counter"].startswith("frame ") and "/ 12" in texts["counter"]
    assert "ms/frame" in texts["speed"] and texts["passes"].startswith("passes: ")
    assert "halo_pendant on anchor clip" in texts["log"]
    with Session([(exports / "halo_pendant.glb", None)], video, one_anchor(anchors)) as s:
        served, st = s.render(2)
    box = st["boxes"]["halo_pendant"]
    assert stats["boxes"]["halo_pendant"] == box
    # the same picture but for the video codec's loss (H.264, 4:2:0)
    loss = np.abs(picture.astype(np.int16) - served).mean()
    print(f"picked files against the frame server: {loss:.2f} grey levels")
    assert loss < 3.0


def test_serve_prints_the_page_for_a_person(exports, clip):
    """--serve: the URL it prints opens the page, which plays by itself; with --see-setting the
    page's centre stone sees its setting where its rays meet it (the page's log says so)."""
    import select
    import time

    from jewel_mirror.mirror.chromium import Browser

    video, anchors = clip
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "jewel_mirror",
            "mirror",
            str(exports / "solitaire_ring.glb"),
            "--video",
            str(video),
            "--anchors",
            str(anchors),
            "--see-setting",
            "--serve",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        t0 = time.time()
        url = ""
        while not url.startswith("http") and time.time() - t0 < 60:
            if select.select([proc.stdout], [], [], 1.0)[0]:
                url = proc.stdout.readline().strip()
        assert url.startswith("http://127.0.0.1:") and "see-setting=8" in url, url
        with Browser() as b:
            b.page.goto(url)
            b.page.wait_for_function(
                "() => window.jewelMirror.stats && window.jewelMirror.stats.frame >= 1", timeout=60_000
            )
            assert not b.console_errors()
            log = b.page.evaluate("() => document.getElementById('log').textContent")
        assert "the parts behind it seen from its centre (where its rays meet them: 8 steps)" in log, log
    finally:
        proc.terminate()
        proc.wait(timeout=30)
