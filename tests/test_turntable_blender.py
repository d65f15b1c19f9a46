# SPDX-License-Identifier: GPL-3.0-or-later
"""Turntable on the bpy module: the "JM Image-Based" node group rendered at a capture angle and
between two; one small Cycles capture shared by the module; the import operator."""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from clips import reconstruct

bpy = pytest.importorskip("bpy")
pytestmark = [pytest.mark.blender, pytest.mark.matrix]  # every Blender of the matrix

ROOT = Path(__file__).resolve().parents[1]


def _render_plane(angle, mode, steepness, colours, layout, alphas=None):
    """Emission plane facing the camera; tiles of flat colours (and ``alphas``: the strip's
    alpha per tile, default opaque); returns the centre pixel (linear RGB, or RGBA with
    ``alphas``: the film is transparent)."""
    from jewel_mirror.nodes import ibr

    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    n = layout["count"]
    S = 4
    img = bpy.data.images.new("strip", layout["cols"] * S, layout["rows"] * S, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    px = np.zeros((layout["rows"] * S, layout["cols"] * S, 4), np.float32)
    px[..., 3] = 1
    for k in range(n):
        r, c = k // layout["cols"], k % layout["cols"]
        px[(layout["rows"] - 1 - r) * S : (layout["rows"] - r) * S, c * S : (c + 1) * S, :3] = colours[k]
        if alphas is not None:
            px[(layout["rows"] - 1 - r) * S : (layout["rows"] - r) * S, c * S : (c + 1) * S, 3] = alphas[k]
    img.pixels.foreach_set(px.ravel())
    angles = [-20.0, 0.0, 10.0, 40.0]
    mat = ibr.image_based_material("m", angles, layout, img, mode, steepness)
    bpy.ops.mesh.primitive_plane_add(size=2.0, rotation=(math.pi / 2, 0, 0))
    plane = bpy.context.active_object
    bpy.ops.object.transform_apply(location=False, rotation=True, scale=False)
    plane.data.materials.append(mat)
    for uv in plane.data.uv_layers.active.data:
        uv.uv = (0.5, 0.5)  # every point samples the tile centres
    plane.rotation_euler = (0, 0, math.radians(angle))  # the jewel turned to the view angle
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 0.5
    sc.collection.objects.link(cam)
    cam.location = (0, -5, 0)
    cam.rotation_euler = (math.pi / 2, 0, 0)
    sc.camera = cam
    sc.render.engine = "CYCLES"
    sc.cycles.samples = 1
    sc.cycles.use_adaptive_sampling = False
    sc.cycles.seed = 0
    sc.cycles.filter_width = 0.01
    sc.cycles.device = "CPU"
    sc.render.resolution_x = sc.render.resolution_y = 4
    sc.render.film_transparent = alphas is not None
    sc.view_settings.view_transform = "Standard"
    sc.render.dither_intensity = 0.0
    sc.render.filter_size = 0.01
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.image_settings.color_depth = "32"
    sc.render.image_settings.exr_codec = "ZIP"  # lossless
    with tempfile.TemporaryDirectory() as tmp:
        sc.render.filepath = str(Path(tmp) / "r.exr")
        bpy.ops.render.render(write_still=True)
        out = bpy.data.images.load(sc.render.filepath)
        a = np.array(out.pixels[:]).reshape(4, 4, 4)
    return a[2, 2] if alphas is not None else a[2, 2, :3]


def test_ibr_group_capture_angle_and_between():
    """Grey tiles rendered through the group (Cycles, 4x4 px EXR). Blender's film adds a
    deterministic per-pixel deviation of a few percent even to a constant emission (measured:
    0.2 -> 0.208), so values are compared with a 6 % tolerance; the tile values are 0.1, 0.2,
    0.9, 0.5 and the Bezier/linear difference tested is 20 %."""
    from jewel_mirror.turntable.blending import bezier_weight

    layout = {"cols": 2, "rows": 2, "count": 4, "tile": 4}
    colours = [(0.1, 0.1, 0.1), (0.2, 0.2, 0.2), (0.9, 0.9, 0.9), (0.5, 0.5, 0.5)]

    def grey(angle, mode="linear", steepness=4.0):
        return _render_plane(angle, mode, steepness, colours, layout)

    def close(x, y):
        return np.allclose(x, y, rtol=0.06, atol=0)

    assert close(grey(10.0, "bezier"), 0.9)  # a capture angle: that view
    assert close(grey(0.0, "bezier"), 0.2)
    assert close(grey(40.0), 0.5)
    assert close(grey(65.0), 0.5)  # beyond the range: clamps
    assert close(grey(-55.0), 0.1)
    lin = grey(2.5)  # t = 0.25 between 0 and 10 deg
    assert close(lin, 0.2 + 0.25 * 0.7)
    bez = grey(2.5, "bezier")
    w = bezier_weight(0.25, 4.0 * 0.7)
    assert close(bez, 0.2 + w * 0.7) and (bez < 0.9 * lin).all()
    assert close(grey(7.0, "nearest"), 0.9)


def test_ibr_material_is_clear_where_the_views_saw_no_jewel():
    """The strip's alpha (each view's silhouette) makes the material transparent: a view whose
    tile is clear gives a clear pixel, half way to an opaque one half of it."""
    layout = {"cols": 2, "rows": 2, "count": 4, "tile": 4}
    colours = [(0.5, 0.5, 0.5)] * 4
    alphas = [1.0, 1.0, 0.0, 1.0]  # the capture at 10 deg saw none of the jewel here
    for angle, want in ((0.0, 1.0), (10.0, 0.0), (5.0, 0.5), (25.0, 0.5)):
        rgba = _render_plane(angle, "linear", 4.0, colours, layout, alphas)
        assert abs(rgba[3] - want) < 0.03, (angle, rgba)


@pytest.fixture(scope="module")
def blender_capture(tmp_path_factory):
    """One small Cycles capture (7 views at 30 deg, 64 px, 4 samples, 2 views tilted by 60 deg)
    in a child process."""
    d = tmp_path_factory.mktemp("cycles_capture")
    _render_capture(
        ROOT / "examples" / "crystal_brooch.json",
        d,
        "30.0, 90.0, 64, 4, heldout=[15.0], tilted=[(0.0, 60.0), (90.0, -60.0)]",
    )
    return d


def _render_capture(jewel: Path, folder: Path, arguments: str) -> None:
    """``render_capture.render(jewel, folder, ARGUMENTS)`` in a child process (Blender's own)."""
    code = (
        "import sys,os; from jewel_mirror.turntable.blender import render_capture as r; "
        f"r.render({str(jewel)!r}, {str(folder)!r}, {arguments}, progress=lambda m: None); "
        "sys.stdout.flush(); os._exit(0)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=300)


def test_tilted_views_have_the_pose_of_calibration(blender_capture):
    """The Cycles render's tilt (the turntable Empty's Euler XYZ) is the pose the hull carves
    with (calibration.view_pose): the true mesh seen through it is the tilted view's silhouette."""
    from jewel_mirror.turntable import calibration, capture, silhouettes
    from jewel_mirror.turntable.raster import mesh_mask

    cap = capture.load(blender_capture)
    truth = np.load(blender_capture / "truth.npz")
    assert [(a, t) for a, t, _, _ in cap.tilted] == [(0.0, 60.0), (90.0, -60.0)]
    w, h = cap.size
    for a, tilt, img, _ in cap.tilted:
        P = calibration.projections(cap.K, cap.camera, [a], [tilt])[0]
        true = mesh_mask(truth["vertices"], truth["faces"], P, (h, w))
        seen = silhouettes.segment(img, cap.background)
        assert (true & seen).sum() / (true | seen).sum() > 0.8


@pytest.fixture(scope="module")
def reconstruction(blender_capture, tmp_path_factory):
    """``turntable`` on the module's capture: the reconstruction folder, and the command's log."""
    out = tmp_path_factory.mktemp("rec") / "rec"
    r = reconstruct(blender_capture, out, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return out, r.stderr


def test_capture_reconstruct_and_import(reconstruction, bpy_empty):
    out, log = reconstruction
    assert "2 tilted views carve too" in log
    assert (out / "jewel.glb").stat().st_size > 0 and (out / "jewel.blend").is_file()
    # the glTF node carries the image-based pass node and names its pass in jewel.passgraph.json
    import json
    import struct

    from jewel_mirror.domain.passgraph import from_json

    glb = (out / "jewel.glb").read_bytes()
    (n,) = struct.unpack("<I", glb[12:16])
    gltf = json.loads(glb[20 : 20 + n])
    extras = next(nd["extras"] for nd in gltf["nodes"] if nd.get("name") == "jewel")
    assert extras["jewel_mirror"] == {"id": "jewel"}  # found like a modelled jewel's node
    node = json.loads(extras["jm_image_based"])
    graph = from_json((out / node["passgraph"]).read_text())
    p = graph.pass_by_id(node["pass_id"])
    assert p.kind == "image_based" and p.draws == ("jewel",) and p.params["capture_angles"] == node["capture_angles"]
    # the strip is the material's emissive texture, clamped at its edges as the group reads it
    (mat,) = gltf["materials"]
    tex = gltf["textures"][mat["emissiveTexture"]["index"]]
    assert gltf["images"][tex["source"]]["name"] == "strip"
    assert gltf["samplers"][tex["sampler"]]["wrapS"] == 33071 == gltf["samplers"][tex["sampler"]]["wrapT"]
    _khronos_valid(out / "jewel.glb")
    assert bpy.ops.jewel.import_capture(directory=str(out), blend="linear", steepness=2.0) == {"FINISHED"}
    obj = bpy.context.view_layer.objects.active
    node = obj.data.materials[0].node_tree.nodes["JM Image-Based"]
    assert node.inputs["Blend Mode"].default_value == 1.0 and node.inputs["Steepness"].default_value == 2.0
    assert len(obj.data.polygons) > 0
    # the Mirror Preview takes the imported jewel: its folder, with the material's blend
    from jewel_mirror.operators.preview import _jewel_object, _jewel_of

    node.inputs["Steepness"].default_value = 3.0
    assert _jewel_object(obj) is obj
    jewel = _jewel_of(obj)
    assert jewel.folder == out.resolve() and jewel.name == obj.name.replace(".", "_")
    assert (jewel.node["blend"], jewel.node["steepness"]) == ("linear", 3.0)
    # jewel.blend keeps the image-based group on the emission (the exporter's shortcut undone)
    bpy.ops.wm.open_mainfile(filepath=str(out / "jewel.blend"))
    tree = next(m for m in bpy.data.materials if m.name.startswith("JM Image-Based")).node_tree
    emission = next(nd for nd in tree.nodes if nd.type == "EMISSION")
    assert [lk.from_node.name for lk in emission.inputs["Color"].links] == ["JM Image-Based"]
    assert not [nd for nd in tree.nodes if nd.type == "TEX_IMAGE"]


def test_blender_draws_the_captures_through_the_hull(reconstruction, blender_capture, bpy_empty):
    """The imported jewel's material is the runtime's method in shader nodes (projective lookups
    through the hull into the two nearest captures): rendered by Cycles from the capture camera
    it gives a capture back at that capture's angle, and half way between two captures 30
    degrees apart it is closer to the held-out photograph than the two captures blended, with
    Cycles and with EEVEE; the hull is drawn grown by its modifier while the .glb keeps it as
    carved."""
    import json
    import struct

    from jewel_mirror.turntable import blending, capture, evaluate, mirror_views
    from jewel_mirror.turntable.blender import views

    out, _ = reconstruction
    cap = capture.load(blender_capture)
    (held_angle, held, _), *_ = cap.heldout
    colour, alpha, _ = views.render_views(out, [30.0, held_angle], "linear")
    frames = [mirror_views.over(c, a, cap.background) for c, a in zip(colour, alpha)]
    at_capture = evaluate.psnr(frames[0], cap.images[list(cap.angles).index(30.0)])
    naive = evaluate.psnr(blending.naive_view(cap.images, cap.angles, held_angle, "linear"), held)
    between = evaluate.psnr(frames[1], held)
    assert at_capture > 32.0, at_capture  # 64 px, a hull of 32 voxels: 34.9 (Blender 5.0) to 39 (4.5)
    assert between > naive + 1.5, (between, naive)
    # EEVEE draws it alike (it reads the captures texel by texel: its own filtering blurred them)
    colour_e, alpha_e, _ = views.render_views(out, [held_angle], "linear", engine="eevee")
    eevee = evaluate.psnr(mirror_views.over(colour_e[0], alpha_e[0], cap.background), held)
    assert eevee > naive + 1.5, (eevee, between, naive)
    assert np.isfinite(colour).all() and 0.0 <= alpha.min() and alpha.max() <= 1.0
    from jewel_mirror.nodes import ibr
    from jewel_mirror.turntable.blender.model import read_obj

    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    group = ibr.group_node(obj.active_material).node_tree
    assert group["jm_projective"] and [m.name for m in obj.modifiers] == ["JM Grown Hull"]
    glb = (out / "jewel.glb").read_bytes()
    (n,) = struct.unpack("<I", glb[12:16])
    gltf = json.loads(glb[20 : 20 + n])
    acc = gltf["accessors"][gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    hull = read_obj(out / "hull.obj")[0]
    carved = 0.001 * (hull.max(0) - hull.min(0))[[0, 2, 1]]  # Blender's axes (mm) -> glTF's (m)
    assert np.allclose(np.array(acc["max"]) - np.array(acc["min"]), carved, rtol=1e-3)

    # the pass node's "occlusion": false and "fallback": false turn them off, as in the runtime
    def reads(g):
        return [n.image.name for n in g.nodes if n.type == "TEX_IMAGE" and n.name != ibr.STRIP_NODE]

    node = json.loads((out / "model.json").read_text())["pass_node"]
    images = {Path(n.image.filepath).name: n.image for n in group.nodes if n.type == "TEX_IMAGE"}
    cap_img = images[Path(node["textures"]["captures"]).name]
    depth_img = images[Path(node["textures"]["capture_depth"]).name]
    plain = ibr.build_projective_group(dict(node, occlusion=False, fallback=False), cap_img, depth_img, name="JM plain")
    assert depth_img.name in reads(group) and depth_img.name not in reads(plain)
    assert len(reads(plain)) < len(reads(group)) - 2  # the fallback's own lookups are gone too


def _khronos_valid(glb):
    """The Khronos glTF-Validator (npm, run with node) finds no error and no warning. One info
    is expected and justified: the view strip is not a power of two in size (tiles of the
    capture size side by side), which WebGL 2 samples and mipmaps like any other texture."""
    import json
    import shutil

    node = shutil.which("node")
    root = Path(__file__).resolve().parents[1]
    if node is None or not (root / "node_modules" / "gltf-validator").is_dir():
        pytest.skip("node + npm gltf-validator (tools/setup.sh)")
    proc = subprocess.run(
        [node, str(root / "tests/js/validate.mjs"), str(glb)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    issues = json.loads(proc.stdout)[str(glb)]["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    assert {m["code"] for m in issues["messages"]} <= {"IMAGE_NPOT_DIMENSIONS"}, issues["messages"]


def test_a_second_backdrop_keeps_a_stone_the_backdrop_shows_through(tmp_path):
    """The pendant with a pale stone in an open bezel, against a grey backdrop seen through
    it, captured again in front of a green one: the capture reads the second set, and the
    silhouettes from the two backdrops cover the true mesh's silhouette."""
    from jewel_mirror.turntable import calibration, capture, silhouettes
    from jewel_mirror.turntable.raster import mesh_mask

    d = tmp_path / "pendant"
    _render_capture(
        ROOT / "benchmarks" / "jewels" / "glass_pendant.json",
        d,
        "90.0, 90.0, 64, 4, heldout=[], backdrop=(0.5, 0.5, 0.5), second_backdrop=(0.05, 0.35, 0.08), see_through=True",
    )
    cap = capture.load(d)
    assert cap.second is not None and len(cap.second[1]) == len(cap.angles) == 3
    assert np.abs(cap.second[0].astype(int) - cap.background.astype(int)).max() > 50  # another backdrop
    truth = np.load(d / "truth.npz")
    Ps = calibration.projections(cap.K, cap.camera, cap.angles)
    for k in range(3):
        true = mesh_mask(truth["vertices"], truth["faces"], Ps[k], cap.background.shape[:2])
        two = silhouettes.segment_matted(cap.images[k], cap.background, cap.second[1][k], cap.second[0])
        assert (two & true).sum() >= 0.97 * true.sum(), cap.angles[k]
