# SPDX-License-Identifier: GPL-3.0-or-later
"""Turntable pipeline, Blender-free: synthetic captures (numpy rasteriser), stiff cases, bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from jewel_mirror.cli import main
from jewel_mirror.domain.errors import JewelError
from jewel_mirror.turntable import blending, calibration, capture, evaluate, hull, pipeline, silhouettes, synthetic


@pytest.fixture(scope="module")
def gem_capture(tmp_path_factory):
    """23 views at 8 degrees over +-88, 128 px, camera raised 20 degrees; 4 held-out views."""
    d = tmp_path_factory.mktemp("gem")
    v, f = synthetic.gem_mesh()
    synthetic.write_capture(d, v, f, np.arange(-88, 89, 8.0), 128, heldout=[-43.0, 3.0, 37.0, 62.0])
    return d


@pytest.fixture(scope="module")
def gem_model(gem_capture):
    """The default resolution and carving (the rig as given: refinement has its own test)."""
    return pipeline.reconstruct(gem_capture, pipeline.Options(refine=False, atlas_size=128))


def test_bracket_and_blends():
    A = [-10.0, 0.0, 5.0, 30.0]  # uneven steps
    assert blending.bracket(A, 0.0) == (1, 2, 0.0)
    assert blending.bracket(A, 30.0) == (2, 3, 1.0)
    assert blending.bracket(A, 99.0) == (2, 3, 1.0) and blending.bracket(A, -99.0) == (0, 1, 0.0)
    i, j, t = blending.bracket(A, 2.5)
    assert (i, j) == (1, 2) and t == pytest.approx(0.5)
    cf, cc = np.array([[10.0, 10, 10], [200, 200, 200]]), np.array([[12.0, 12, 12], [20, 20, 20]])
    for mode in blending.MODES:
        assert np.array_equal(blending.blend(cf, cc, 0.0, mode), cf)
        assert np.allclose(blending.blend(cf, cc, 1.0, mode), cc)
    lin = blending.blend(cf, cc, 0.25, "linear")
    bez = blending.blend(cf, cc, 0.25, "bezier", steepness=4.0)
    assert np.allclose(bez[0], lin[0], atol=0.1)  # small grey difference: ~linear
    assert abs(bez[1, 0] - cf[1, 0]) < abs(lin[1, 0] - cf[1, 0])  # highlight: stays nearer
    assert np.allclose(blending.bezier_weight(np.linspace(0, 1, 5), 0.0), np.linspace(0, 1, 5))
    with pytest.raises(JewelError):
        blending.blend(cf, cc, 0.5, "cubic")


def test_segmentation_shadow_and_highlight():
    bg = synthetic.background(64, 64)
    img = bg.copy()
    img[20:40, 20:40] = (200, 60, 40)  # jewel
    img[40:50, 20:40] = (bg[40:50, 20:40] * 0.6).astype(np.uint8)  # its shadow
    img[25:30, 38:45] = 255  # a glint at the jewel's edge
    m = silhouettes.segment(img, bg)
    assert m[30, 30] and not m[45, 30] and m[27, 42]


def test_reconstruction_covers_and_beats_naive(gem_capture, gem_model):
    m = gem_model
    assert len(m.faces) > 0 and np.isfinite(m.vertices).all()
    assert m.coverage.min() >= 0.98
    assert m.strip.image.shape[0] == m.strip.rows * 128
    # the strip's alpha is the views' silhouettes: opaque on the jewel, clear where the
    # conservative hull reaches beyond it (the backdrop there is not the jewel's colour)
    assert m.strip.image.shape[2] == 4
    alpha = m.strip.image[:128, :128, 3]
    covered = alpha[alpha > 0]
    assert np.mean(covered == 255) > 0.5 and (alpha < 128).any()  # measured 0.69
    cap = capture.load(gem_capture)
    # at a capture angle the renderer gives that view exactly
    for k in (0, 5, len(cap.angles) - 1):
        assert np.array_equal(blending.render_view(m, cap.angles[k], "bezier"), cap.images[k])
    # the disparity-compensated interpolation against the naive peer, same views (measured:
    # +2.5 .. +4.4 dB per view at 8 degrees spacing)
    for a, img, _ in cap.heldout:
        naive = np.mean((blending.naive_view(cap.images, cap.angles, a).astype(float) - img) ** 2)
        ours = blending.render_view(m, a, "linear")
        assert ours.dtype == np.uint8 and ours.shape == img.shape
        assert 10 * np.log10(naive / np.mean((ours.astype(float) - img) ** 2)) > 1.5, a


def test_beyond_the_range_clamps_to_the_end_view(gem_model):
    m = gem_model
    for a, k in ((m.angles[0] - 20.0, 0), (m.angles[-1] + 20.0, len(m.angles) - 1)):
        out = blending.render_view(m, a, "bezier")
        W, _, mask = blending.warped_pair(m, a, k, k)  # the end capture, turned with the hull
        assert mask.any() and np.abs(out[mask].astype(float) - W[mask]).max() <= 1.0
        assert np.array_equal(out[~mask], m.background[~mask])
    with pytest.raises(JewelError):
        blending.render_view(m, 3.0, "linear", method="magic")


def test_hull_iou_at_default_resolution(gem_capture, gem_model):
    """IoU with the exact visual hull of the true mesh from the same views (what carving,
    segmentation and meshing lose) and with the true mesh (bounded by that hull: a ring of
    views over +-88 degrees cannot carve the gem's concave seams)."""

    cap = capture.load(gem_capture)
    t = np.load(gem_capture / "truth.npz")
    exact = evaluate.exact_visual_hull(
        cap.K, cap.camera, cap.angles, cap.size, t["vertices"], t["faces"], scale=2, resolution=96
    )
    assert gem_model.options.resolution == 64 and gem_model.options.carving == "subpixel"
    assert evaluate.iou(gem_model.vertices, gem_model.faces, *exact) >= 0.9  # measured 0.95
    assert evaluate.iou(gem_model.vertices, gem_model.faces, t["vertices"], t["faces"]) >= 0.8  # 0.85
    # the footprint carving (bounding sphere of a voxel) is far looser at the same resolution
    sils = [s for s in gem_model.silhouettes]
    loose = hull.reconstruct(sils, gem_model.Ps, gem_model.volume, 64, carving="footprint")
    assert evaluate.iou(loose.vertices, loose.faces, *exact) < evaluate.iou(gem_model.vertices, gem_model.faces, *exact)


def test_iou_of_a_marching_cubes_mesh_and_of_an_open_one():
    """Marching cubes on a field with nodes exactly on the level gives near-degenerate
    triangles; merging their vertices (trimesh's ``process``) made the closed mesh
    non-manifold and the IoU 0 (or a crash). Measured as it is, the cube is the cube; the
    hull's marching cubes leaves no such triangles; a mesh with a hole is refused, not scored."""
    import trimesh
    from skimage import measure

    x = np.arange(-4.0, 5.0)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    field = np.maximum(np.maximum(np.abs(X), np.abs(Y)), np.abs(Z)) - 2.0
    v, f, _, _ = measure.marching_cubes(field.astype(np.float32), level=0.0)
    box = trimesh.creation.box(extents=(4, 4, 4))
    box.apply_translation((4, 4, 4))
    assert evaluate.iou(v, f, box.vertices, box.faces) == pytest.approx(1.0, abs=1e-6)
    g = hull.Grid(field <= 0, np.zeros(3), 1.0)
    hv, hf = hull.marching(g, 0.0, field)
    welded = trimesh.Trimesh(hv, hf, process=True)  # every coincident vertex merged
    assert welded.is_watertight and welded.is_winding_consistent and len(welded.vertices) == len(hv)
    # the surface a thousandth of a voxel outside the nodes on the level: 4.002^3 / 4^3
    assert evaluate.iou(hv, hf, box.vertices, box.faces) == pytest.approx(64 / 4.002**3, abs=2e-4)
    with pytest.raises(ValueError, match="mesh 1 is not a closed manifold"):
        evaluate.iou(v, f[: len(f) // 2], box.vertices, box.faces)


def test_tilted_views_carve_what_one_ring_cannot(tmp_path):
    """A stone on a plate: no view of a ring around the vertical axis looks along the plate
    beside the stone, so the ring's hull keeps that space; views of the second axis (the jewel
    tilted +-60 deg, a full turn each) carve it, and the hull still covers every silhouette."""
    from jewel_mirror.turntable import evaluate

    v, f = synthetic.plate_and_stone_mesh()
    ring = np.arange(-88, 89, 8.0)
    tilted = [(a, t) for t in (-60.0, 60.0) for a in np.arange(-180, 180, 30.0)]
    synthetic.write_capture(tmp_path / "ring", v, f, ring, 96)
    synthetic.write_capture(tmp_path / "both", v, f, ring, 96, tilted=tilted)
    one = pipeline.reconstruct(capture.load(tmp_path / "ring"), pipeline.Options(textures=False))
    cap = capture.load(tmp_path / "both")
    assert len(cap.tilted) == 24 and len(cap.angles) == len(ring)
    both = pipeline.reconstruct(cap, pipeline.Options(textures=False))
    iou_one, iou_both = (evaluate.iou(m.vertices, m.faces, v, f) for m in (one, both))
    assert iou_both > iou_one + 0.08, (iou_one, iou_both)
    assert both.coverage.min() > 0.97  # conservative for the ring and the tilted views
    assert list(both.angles) == list(ring)  # blending and export keep the ring
    assert capture.subset(cap, [0, 1], tilted=False).tilted == []


def test_tilted_views_checked_by_name(tmp_path):
    v, f = synthetic.gem_mesh()
    d = synthetic.write_capture(tmp_path / "t", v, f, [-40.0, 0.0, 40.0], 48, tilted=[(0.0, 45.0), (90.0, 45.0)])
    good = _manifest(d)
    for change, field in (
        (lambda m: m["tilted"][0].pop("tilt"), "tilted[0].tilt"),
        (lambda m: m["tilted"][1].update(angle=0.0), "tilted[1]"),
        (lambda m: m["tilted"][0].update(tilt=120), "tilted[0].tilt"),
        (lambda m: m["tilted"][1].update(file=m["views"][0]["file"]), "tilted[1].file"),
    ):
        m = json.loads(json.dumps(good))
        change(m)
        (d / "manifest.json").write_text(json.dumps(m))
        with pytest.raises(JewelError) as info:
            capture.load(d)
        assert info.value.field == field
    (d / "manifest.json").write_text(json.dumps(good))
    capture.write_image(d / good["tilted"][1]["file"], np.zeros((20, 30, 3), np.uint8))
    with pytest.raises(JewelError) as info:
        capture.load(d)
    assert info.value.field == "tilted[1].file"


def test_an_uncovered_silhouette_moves_the_surface_out_only_there(gem_model):
    """Coverage asked above what the first surface gives: the surface moves out first only at
    the nodes seen on the uncovered pixels (a small part of the grid), and covers more."""
    m = gem_model
    good = [i for i in range(len(m.silhouettes)) if i not in m.bad_views]
    sils, Ps = [m.silhouettes[i] for i in good], m.Ps[good]
    g, field, level = hull.carve_subpixel(sils, Ps, m.volume, 48)
    v, f = hull.marching(g, level, field)
    cov = hull.coverage(v, f, sils, Ps)
    wanted = min(float(cov.min()) + 0.003, 0.999)
    near = hull._seen_on_uncovered(g, v, f, sils, Ps, cov, wanted)
    assert 0 < near.mean() < 0.2
    res = hull.reconstruct(sils, Ps, m.volume, 48, min_coverage=wanted, cleanup_mesh=False)
    assert any("where silhouettes were uncovered" in n for n in res.notes), res.notes
    assert res.coverage.min() > cov.min()


def test_image_based_pass_graph(gem_model):
    from jewel_mirror.domain import passgraph as pg
    from jewel_mirror.turntable.export import passgraph_of

    g = passgraph_of(gem_model.pass_node(), "jewel")
    data = pg.to_dict(g)
    pg.check_schema(data)
    p = next(p for p in data["passes"] if p["kind"] == "image_based")
    assert p["draws"] == ["jewel"] and p["params"]["blend"] == "bezier"
    assert p["params"]["capture_angles"] == [float(a) for a in gem_model.angles]
    assert data["passes"][-1]["kind"] == "composite" and data["nodes"][0]["shading"] == "image_based"
    assert pg.to_json(pg.from_json(pg.to_json(g))) == pg.to_json(g)
    bad = dict(data, passes=[dict(p, params=dict(p["params"], blend="cubic"))] + data["passes"][1:])
    with pytest.raises(JewelError):
        pg.check_schema(bad)
    p2 = g.passes[0]
    p2.params = dict(p2.params, capture_angles=[0.0, 10.0, 5.0])
    with pytest.raises(JewelError, match="capture_angles"):
        pg.validate(g)


def test_thin_wire_is_not_lost(tmp_path):
    v, f = synthetic.wire_mesh(0.3)  # ~2 px wide in the images, 0.3 voxel thick at resolution 16
    synthetic.write_capture(tmp_path, v, f, np.arange(-80, 81, 20.0), 96)
    m = pipeline.reconstruct(tmp_path, pipeline.Options(refine=False, resolution=16, textures=False))
    assert m.grid.h > 0.3 if hasattr(m, "grid") else True
    assert m.coverage.min() >= 0.98 and not any(n.startswith("warning") for n in m.notes)
    assert m.vertices[:, 2].max() > 4.5  # the wire still reaches z = 5 mm
    # 0.12 mm, a quarter voxel: the field at its guard level alone loses coverage (measured);
    # the footprint rule for thin parts and the coverage check keep it
    v, f = synthetic.wire_mesh(0.12)
    synthetic.write_capture(tmp_path / "fine", v, f, np.arange(-80, 81, 20.0), 96)
    m = pipeline.reconstruct(tmp_path / "fine", pipeline.Options(refine=False, resolution=24, textures=False))
    assert m.options.carving == "subpixel" and m.coverage.min() >= 0.98 and m.vertices[:, 2].max() > 4.5
    # and where a hull does lose coverage it says so (here: one view blind to the wire)


def test_two_views_and_uneven_steps(tmp_path):
    v, f = synthetic.gem_mesh()
    synthetic.write_capture(tmp_path / "two", v, f, [-30.0, 40.0], 64)
    m = pipeline.reconstruct(tmp_path / "two", pipeline.Options(refine=False, resolution=24, textures=False))
    assert len(m.faces) and np.isfinite(m.vertices).all()
    out = blending.render_view(m, 5.0, "bezier")  # half way between the only two views
    assert out.shape == m.background.shape and (np.abs(out.astype(int) - m.background).max(2) > 20).any()
    synthetic.write_capture(tmp_path / "uneven", v, f, [-60.0, -50.0, -20.0, 0.0, 3.0, 45.0], 64)
    m = pipeline.reconstruct(tmp_path / "uneven", pipeline.Options(refine=False, resolution=24, textures=False))
    assert m.coverage.min() >= 0.98


def test_missing_view_is_a_gap(tmp_path):
    """A view missing from the sequence (-40 .. 40 every 10 without 10): the neighbours 0 and
    20 bracket it, the hull still covers every silhouette."""
    v, f = synthetic.gem_mesh()
    angles = [a for a in np.arange(-40.0, 41.0, 10.0) if a != 10.0]
    synthetic.write_capture(tmp_path, v, f, angles, 64)
    m = pipeline.reconstruct(tmp_path, pipeline.Options(refine=False, resolution=32, textures=False))
    assert m.coverage.min() >= 0.98
    i, j, t = blending.bracket(m.angles, 10.0)
    assert (m.angles[i], m.angles[j], t) == (0.0, 20.0, 0.5)
    assert blending.render_view(m, 10.0).shape == m.background.shape


def test_border_touching_silhouette(tmp_path):
    v, f = synthetic.gem_mesh()
    K, cam = synthetic.default_camera(3.0, 64)  # too close: the jewel overflows the frame
    synthetic.write_capture(tmp_path, v, f, np.arange(-60, 61, 20.0), 64, camera=cam, K=K)
    cap = capture.load(tmp_path)
    assert any(silhouettes.touches_border(s) for s in silhouettes.segment_all(cap.images, cap.background))
    m = pipeline.reconstruct(cap, pipeline.Options(refine=False, resolution=24, textures=False))
    assert len(m.faces) and m.coverage.min() >= 0.98


def test_specular_frame_left_out(tmp_path):
    v, f = synthetic.gem_mesh()
    white = np.full((64, 64, 3), 255, np.uint8)  # a fully blown-out frame
    synthetic.write_capture(tmp_path, v, f, np.arange(-60, 61, 20.0), 64, frames={3: white})
    messages = []
    m = pipeline.reconstruct(
        tmp_path,
        pipeline.Options(refine=False, resolution=24, textures=False),
        progress=lambda s, msg: messages.append(msg),
    )
    assert 3 in m.bad_views and any("left out" in x for x in messages)
    assert m.coverage.min() >= 0.98


def test_refinement_recovers_the_rig(tmp_path):
    """At 10 degrees of elevation the silhouettes see the elevation and the axis offset."""
    v, f = synthetic.gem_mesh()
    K, cam = synthetic.default_camera(float(np.linalg.norm(v, axis=1).max()), 96)
    synthetic.write_capture(tmp_path, v, f, np.arange(-88, 89, 8.0), 96, camera=dict(cam, elevation=10.0), K=K)
    cap = capture.load(tmp_path)
    sils = silhouettes.segment_all(cap.images, cap.background)
    vol = hull.auto_volume(sils, cap.K, cap.camera, cap.angles)
    wrong = dict(cap.camera, elevation=cap.camera["elevation"] + 3.0, offset=[0.5, 0.0])
    cam, before, after = calibration.refine_camera(
        sils, cap.K, wrong, cap.angles, vol, resolution=48, max_views=8, iterations=80
    )
    assert after < before and np.isfinite(after)
    assert abs(cam["elevation"] - cap.camera["elevation"]) < 1.5 and abs(cam["offset"][0]) < 0.25


@pytest.mark.parametrize("kind", ["chessboard", "charuco"])
def test_board_intrinsics(tmp_path, kind):
    from jewel_mirror.turntable.synthetic import board_images

    K = np.array([[240.0, 0, 47.5], [0, 240.0, 47.5], [0, 0, 1]])
    spec = board_images(K, 96, tmp_path, kind=kind)
    imgs = [capture.read_image(tmp_path / f, "b", "m") for f in spec["images"]]
    K2, rms = calibration.intrinsics_from_board(imgs, spec, (96, 96))
    assert rms < 1.0 and abs(K2[0, 0] - 240) / 240 < 0.03


# --- bad input through the CLI: a message naming the file, exit code 2, nothing written ---------
def _cli(capture_dir, out, capsys):
    rc = main(["turntable", str(capture_dir), "--out", str(out), "--no-blender", "--no-refine", "--resolution", "16"])
    return rc, capsys.readouterr().err


@pytest.fixture
def broken(tmp_path, gem_capture):
    d = tmp_path / "cap"
    shutil.copytree(gem_capture, d)
    return d


def _manifest(d):
    return json.loads((d / "manifest.json").read_text())


def test_missing_manifest(broken, tmp_path, capsys):
    (broken / "manifest.json").unlink()
    rc, err = _cli(broken, tmp_path / "out", capsys)
    assert rc == 2 and "manifest.json" in err and not (tmp_path / "out").exists()


def test_image_of_another_size(broken, tmp_path, capsys):
    name = _manifest(broken)["views"][4]["file"]
    capture.write_image(broken / name, np.zeros((50, 70, 3), np.uint8))
    rc, err = _cli(broken, tmp_path / "out", capsys)
    assert rc == 2 and name in err and not (tmp_path / "out").exists()


def test_angles_out_of_order_and_duplicated(broken, tmp_path, capsys):
    m = _manifest(broken)
    m["views"][2]["angle"], m["views"][3]["angle"] = m["views"][3]["angle"], m["views"][2]["angle"]
    (broken / "manifest.json").write_text(json.dumps(m))
    rc, err = _cli(broken, tmp_path / "out", capsys)
    assert rc == 2 and "out of order" in err and m["views"][3]["file"] in err
    m["views"][3]["angle"] = m["views"][2]["angle"]
    (broken / "manifest.json").write_text(json.dumps(m))
    rc, err = _cli(broken, tmp_path / "out", capsys)
    assert rc == 2 and "duplicated" in err and not (tmp_path / "out").exists()


def test_unreadable_image(broken, tmp_path, capsys):
    name = _manifest(broken)["views"][0]["file"]
    (broken / name).write_bytes(b"not a png")
    rc, err = _cli(broken, tmp_path / "out", capsys)
    assert rc == 2 and name in err and not (tmp_path / "out").exists()


def test_cli_writes_outputs(gem_capture, tmp_path, capsys):
    rc = main(
        [
            "turntable",
            str(gem_capture),
            "--out",
            str(tmp_path / "o"),
            "--no-blender",
            "--no-refine",
            "--resolution",
            "24",
            "--atlas",
            "64",
        ]
    )
    err = capsys.readouterr().err
    assert rc == 0 and "hull:" in err and "textures:" in err
    m = json.loads((tmp_path / "o" / "model.json").read_text())
    assert m["pass_node"]["kind"] == "image_based" and len(m["pass_node"]["capture_angles"]) == 23
    assert {p.name for p in (tmp_path / "o").iterdir()} >= {
        "hull.obj",
        "strip.png",
        "model.json",
        "jewel.passgraph.json",
    }
    from jewel_mirror.domain.passgraph import from_json

    g = from_json((tmp_path / "o" / "jewel.passgraph.json").read_text())  # schema + validation
    p = g.pass_by_id("image_based:jewel")
    assert p.params["capture_angles"] == m["angles"] and p.params["blend"] == "bezier"
    assert g.resource_by_id("tex.strip:jewel").uri == "strip.png"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".o.")]


def test_intrinsics_from_the_manifest_board(broken):
    from jewel_mirror.turntable.synthetic import board_images

    m = _manifest(broken)
    K = capture.parse_intrinsics(m.pop("intrinsics"), "intrinsics", "m")
    m["calibration"] = board_images(K, 128, broken)
    (broken / "manifest.json").write_text(json.dumps(m))
    K2, how = calibration.intrinsics(capture.load(broken))
    assert "chessboard" in how and abs(K2[0, 0] - K[0, 0]) / K[0, 0] < 0.03
    assert abs(K2[0, 2] - K[0, 2]) < 1.5


# --- transparent stones: two backdrops, holes through a stone, the second-backdrop set checked ---
def _glass_views():
    """One view in front of two backdrops: a metal ring (opaque), its open hole, and beside it
    a clear stone in a collar that passes 70 % of the backdrop and reflects exactly what makes
    it look like the first backdrop (I = F + 0.7 B with F = 0.3 B_1)."""
    b1 = np.full((64, 96, 3), 128, np.uint8)
    b2 = np.zeros_like(b1)
    b2[:] = (20, 160, 40)
    yy, xx = np.mgrid[:64, :96]
    i1, i2 = b1.copy(), b2.copy()
    ring = (np.hypot(yy - 32, xx - 24) < 16) & (np.hypot(yy - 32, xx - 24) > 8)
    collar = (np.hypot(yy - 32, xx - 70) < 16) & (np.hypot(yy - 32, xx - 70) > 11)
    stone = np.hypot(yy - 32, xx - 70) <= 11
    for m in (ring, collar):
        i1[m], i2[m] = (200, 170, 60), (200, 170, 60)
    lin = silhouettes._linear
    F = 0.3 * lin(b1)
    for img, b in ((i1, b1), (i2, b2)):
        comp = F + 0.7 * lin(b)
        srgb = np.where(comp <= 0.0031308, comp * 12.92, 1.055 * comp ** (1 / 2.4) - 0.055)
        img[stone] = np.clip(srgb * 255 + 0.5, 0, 255).astype(np.uint8)[stone]
    hole = np.hypot(yy - 32, xx - 24) < 6
    return i1, b1, i2, b2, hole, stone


def test_two_backdrops_keep_a_clear_stone_and_a_ring_hole():
    i1, b1, i2, b2, hole, stone = _glass_views()
    one = silhouettes.segment(i1, b1, silhouettes.SegmentParams(max_hole_px=0))
    assert not one[stone].any()  # one backdrop: the stone is a hole (what carving would remove)
    alpha = silhouettes.matte(i1, b1, i2, b2)
    assert abs(np.median(alpha[stone]) - 0.3) < 0.05 and np.median(alpha[hole]) < 0.02
    two = silhouettes.segment_matted(i1, b1, i2, b2)
    assert two[stone].all() and not two[hole].any()
    # a loose clear stone, no metal at all: invisible against one backdrop, found with two
    loose1, loose2 = b1.copy(), b2.copy()
    loose1[stone], loose2[stone] = i1[stone], i2[stone]
    assert not silhouettes.segment(loose1, b1).any()
    found = silhouettes.segment_matted(loose1, b1, loose2, b2)
    assert found[stone].all() and found.sum() == stone.sum()


def test_one_backdrop_keeps_a_stone_that_looks_like_a_shadow_and_a_ring_hole_open():
    """The backdrop through a stone in a collar, darkened with its colour kept, as a shadow
    is: filled as a hole inside the outline (the ring's hole, the backdrop itself, stays
    open); facetted, it is no shadow at all, while a smooth shadow beside the jewel is."""
    i1, b1, _, _, hole, stone = _glass_views()
    rng = np.random.default_rng(0)
    i1 = np.clip(i1.astype(int) + rng.integers(-1, 2, i1.shape), 0, 255).astype(np.uint8)  # noise
    i1[stone] = (b1[stone] * 0.6).astype(np.uint8)
    shadow = np.zeros(stone.shape, bool)
    shadow[52:60, 30:60] = True  # cast on the backdrop below the jewel
    i1[shadow] = (b1[shadow] * 0.6).astype(np.uint8)
    smooth = silhouettes.SegmentParams(shadow_texture=0.0, max_hole_px=0)
    m = silhouettes.segment(i1, b1, smooth)
    assert not m[stone].any() and not m[shadow].any()
    filled, n, unsure = silhouettes.fill_see_through(m, i1, b1, smooth)
    assert filled[stone].all() and not filled[hole].any() and not filled[shadow].any() and n == stone.sum()
    yy, xx = np.mgrid[:64, :96]
    facets = stone & ((xx + yy) % 4 == 0)
    i1[facets] = (b1[facets] * 0.4).astype(np.uint8)
    m = silhouettes.segment(i1, b1, silhouettes.SegmentParams(max_hole_px=0))
    assert m[stone].mean() > 0.95 and not m[shadow].any() and not m[hole].any()


def _with_second_backdrop(d):
    """The capture's views again as a second-backdrop set (the same images: a valid layout)."""
    m = _manifest(d)
    (d / "second").mkdir()
    shutil.copy(d / m["background"], d / "second" / "background.png")
    views = []
    for k, v in enumerate(m["views"]):
        shutil.copy(d / v["file"], d / "second" / f"v{k}.png")
        views.append({"file": f"second/v{k}.png", "angle": v["angle"]})
    m["second_backdrop"] = {"background": "second/background.png", "views": views}
    (d / "manifest.json").write_text(json.dumps(m))
    return m


def test_second_backdrop_set_is_read(broken):
    _with_second_backdrop(broken)
    cap = capture.load(broken)
    assert cap.second is not None and len(cap.second[1]) == len(cap.angles)
    sub = capture.subset(cap, [0, 2])
    assert len(sub.second[1]) == 2 and np.array_equal(sub.second[1][1], cap.second[1][2])


@pytest.mark.parametrize("what", ["count", "angle", "size"])
def test_second_backdrop_that_does_not_match_the_views(broken, tmp_path, capsys, what):
    m = _with_second_backdrop(broken)
    sb = m["second_backdrop"]
    if what == "count":
        sb["views"].pop()
    elif what == "angle":
        sb["views"][3]["angle"] += 1.0
    else:
        capture.write_image(broken / sb["views"][5]["file"], np.zeros((50, 70, 3), np.uint8))
    (broken / "manifest.json").write_text(json.dumps(m))
    rc, err = _cli(broken, tmp_path / "out", capsys)
    assert rc == 2 and not (tmp_path / "out").exists()
    assert "second_backdrop" in err and ("manifest.json" in err or sb["views"][5]["file"] in err)
    assert err.count("\n") <= 2  # one message, no traceback


def test_fallback_where_the_flow_contradicts_itself_on_a_small_motion():
    """A highlight in one capture only: the flow that moves it away does not come back
    (forward-backward check), and where the hull predicts the captures about a pixel apart
    the plain blend is kept; a consistent flow, or a large predicted motion, is believed."""
    A = np.zeros((32, 32, 2), np.float32)
    F = A.copy()
    F[8:16, 8:16] = (4.5, 1.5)  # the flash "moves" 4.7 px one way, nothing comes back
    err = blending.flow_check(F, A)
    small, large = np.full((32, 32), 0.6, np.float32), np.full((32, 32), 3.0, np.float32)
    assert blending.flow_trust(err, small)[10:14, 10:14].max() < 1e-3
    assert blending.flow_trust(err, small)[24:, 24:].min() == 1.0  # no motion, consistent
    assert blending.flow_trust(err, large).min() == 1.0
    F[:] = (1.0, 0.5)  # a real motion and its way back: consistent
    assert blending.flow_check(F, -F).max() < 1e-6


def test_fallback_is_never_far_below_naive_on_a_dense_capture(gem_model, gem_capture):
    """The held-out views of the 8-degree gem with the fallback on still gain (the fallback
    gives up nothing where the hull moves the captures pixels apart)."""
    cap = capture.load(gem_capture)
    for a, img, _ in cap.heldout:
        on = evaluate.psnr(blending.render_view(gem_model, a, "linear"), img)
        off = evaluate.psnr(blending.render_view(gem_model, a, "linear", fallback=False), img)
        assert on > off - 0.3, a
