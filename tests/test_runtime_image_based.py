# SPDX-License-Identifier: GPL-3.0-or-later
"""The runtime mirror's image-based pass in a real headless browser (Debian's Chromium, WebGL 2
on SwiftShader), driven by a real video and a rigid ANCHORS.json from the capture camera
(:mod:`jewel_mirror.turntable.mirror_views`): at a capture's own angle it gives that capture
back, at held-out angles it is no worse than the naive two-image blend, and the export carries
the capture cameras it projects through."""

from __future__ import annotations

import json

import numpy as np
import pytest
from clips import reconstruct

from jewel_mirror.turntable import blending, capture, evaluate, mirror_views, synthetic
from jewel_mirror.turntable.camera import rz

pytestmark = pytest.mark.slow

ANGLES = np.arange(-88, 89, 8.0)
HELDOUT = [-43.0, 3.0, 37.0, 62.0]
CAPTURE_PSNR = 40.0
"""dB at a capture's own angle (measured 51-55 dB on this capture; the neighbouring capture, 8
degrees away, scores about 25 dB, the same frame with the two cameras swapped or the angle
off by a step far below 40)."""
HELDOUT_MARGIN = 0.5
"""dB the runtime may fall below the naive blend on one held-out view (measured: -0.05 to +2.4)."""


@pytest.fixture(scope="module")
def jewel(tmp_path_factory):
    """The synthetic gem's capture (23 views, 64 px, 4 held out) reconstructed by the command
    line, with its jewel.glb (the Blender stage)."""
    d = tmp_path_factory.mktemp("ibr")
    v, f = synthetic.gem_mesh()
    synthetic.write_capture(d / "capture", v, f, ANGLES, 64, heldout=HELDOUT)
    r = reconstruct(d / "capture", d / "gem")
    assert r.returncode == 0, r.stderr[-3000:]
    cap = capture.load(d / "capture")
    own = [3, 10, 16]
    log = []
    views, _ = mirror_views.render(d / "gem", [float(cap.angles[k]) for k in own] + HELDOUT, log=log)
    frames = [mirror_views.over(c, a, cap.background) for c, a in views]
    assert not [x for x in log if x.startswith("console:")], log
    return dict(folder=d / "gem", cap=cap, own=own, frames=frames, alphas=[a for _, a in views])


def test_at_a_capture_angle_the_runtime_gives_that_capture_back(jewel):
    cap = jewel["cap"]
    for n, k in enumerate(jewel["own"]):
        frame = jewel["frames"][n]
        assert jewel["alphas"][n].max() > 0.99, "the jewel is drawn"
        p = evaluate.psnr(frame, cap.images[k])
        assert p > CAPTURE_PSNR, f"view {cap.angles[k]:g} deg: {p:.1f} dB"
        # the threshold tells angles apart: the capture one step away is far below it
        assert evaluate.psnr(frame, cap.images[k + 1]) < CAPTURE_PSNR - 10


def test_at_held_out_angles_the_runtime_is_no_worse_than_the_naive_blend(jewel):
    cap = jewel["cap"]
    ours, naive = [], []
    for n, (ang, img, _) in enumerate(cap.heldout):
        frame = jewel["frames"][len(jewel["own"]) + n]
        ours.append(evaluate.psnr(frame, img))
        naive.append(evaluate.psnr(blending.naive_view(cap.images, cap.angles, ang, "bezier"), img))
    assert all(o >= q - HELDOUT_MARGIN for o, q in zip(ours, naive)), (ours, naive)
    assert np.mean(ours) >= np.mean(naive), (ours, naive)


def test_the_export_carries_the_capture_cameras_the_runtime_projects_through(jewel):
    from jewel_mirror.domain import passgraph as pg
    from jewel_mirror.turntable import calibration

    folder = jewel["folder"]
    graph = json.loads((folder / "jewel.passgraph.json").read_text())
    pg.validate(pg.from_json(json.dumps(graph)))
    p = next(q for q in graph["passes"] if q["kind"] == "image_based")
    roles = {i["role"]: i["resource"] for i in p["inputs"]}
    assert set(roles) == {"views", "captures", "capture_depth"}
    for role in ("captures", "capture_depth"):
        uri = next(r["uri"] for r in graph["resources"] if r["id"] == roles[role])
        assert (folder / uri).is_file()
    cam = p["params"]["camera"]
    K, rig = np.array(cam["intrinsics"]), np.array(cam["rig"])
    m = json.loads((folder / "model.json").read_text())  # the refined rig the hull was carved with
    i = m["intrinsics"]
    K0 = np.array([[i["fx"], 0, i["cx"]], [0, i["fy"], i["cy"]], [0, 0, 1]])
    Ps = calibration.projections(K0, m["camera"], m["angles"])
    for k, a in enumerate(m["angles"]):
        T = np.eye(4)
        T[:3, :3] = rz(a)
        P = K @ (rig @ T)[:3]
        assert np.allclose(P / P[2, 3], Ps[k] / Ps[k][2, 3], atol=1e-4)
    assert cam["image_size"] == [64, 64]
    lay = p["params"]["capture_layout"]
    assert lay["count"] == len(ANGLES) and lay["cols"] * lay["rows"] >= len(ANGLES)


def test_an_export_without_the_capture_cameras_is_still_drawn_from_its_atlas(jewel, tmp_path):
    """A pass graph of the former layout (no captures, no cameras: what a 1.1.0 writer wrote)
    keeps its rules: the runtime draws the per-view atlas strip on the hull's coordinates."""
    import shutil

    folder = tmp_path / "old"
    shutil.copytree(jewel["folder"], folder)
    g = json.loads((folder / "jewel.passgraph.json").read_text())
    for q in g["passes"]:
        if q["kind"] == "image_based":
            q["inputs"] = [i for i in q["inputs"] if i["role"] == "views"]
            for key in ("camera", "capture_layout"):
                q["params"].pop(key)
    g["resources"] = [r for r in g["resources"] if not r["id"].startswith(("tex.captures", "tex.capture_depth"))]
    (folder / "jewel.passgraph.json").write_text(json.dumps(g))
    cap = jewel["cap"]
    k = jewel["own"][1]
    (c, a), *_ = mirror_views.render(folder, [float(cap.angles[k])])[0]
    frame = mirror_views.over(c, a, cap.background)
    assert a.max() > 0.99
    p = evaluate.psnr(frame, cap.images[k])
    # drawn, the right view, but through the atlas's resampling: below the projective lookups
    assert 20.0 < p < evaluate.psnr(jewel["frames"][1], cap.images[k])


def test_a_malformed_capture_camera_is_named_and_the_strip_drawn_instead(jewel, tmp_path):
    import shutil

    folder = tmp_path / "bad"
    shutil.copytree(jewel["folder"], folder)
    g = json.loads((folder / "jewel.passgraph.json").read_text())
    for q in g["passes"]:
        if q["kind"] == "image_based":
            q["params"]["camera"]["rig"] = [[1.0, 0.0, 0.0]]
    (folder / "jewel.passgraph.json").write_text(json.dumps(g))
    cap, log = jewel["cap"], []
    k = jewel["own"][1]
    (c, a), *_ = mirror_views.render(folder, [float(cap.angles[k])], log=log)[0]
    assert any("params.camera.rig" in line and "view strip" in line for line in log), log
    assert a.max() > 0.99 and np.isfinite(c).all()
    assert evaluate.psnr(mirror_views.over(c, a, cap.background), cap.images[k]) > 20.0
