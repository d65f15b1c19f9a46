# SPDX-License-Identifier: GPL-3.0-or-later
"""The extension on every Blender it supports (``make test``: 4.2 LTS, 4.5 LTS, 5.0): the
compatibility table (:mod:`jewel_mirror.addon.compat`) against the running Blender, the code
paths it chooses, what the user is told where a feature is missing, and that the matrix, the
set-up and the manifest name the same versions."""

from __future__ import annotations

import re
import struct
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from glb import read_json as glb_json

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
sys.path.insert(0, str(Path(__file__).resolve().parent))

pytestmark = [pytest.mark.blender, pytest.mark.matrix]


def _f32(x: float) -> float:
    return struct.unpack("f", struct.pack("f", x))[0]


def test_this_blender_is_one_the_matrix_names_and_the_manifest_admits(bpy_session):
    bpy = bpy_session
    from jewel_mirror.addon import compat

    assert tuple(bpy.app.version[:2]) in compat.SUPPORTED
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    assert manifest["blender_version_min"] == "%d.%d.0" % compat.SUPPORTED[0]
    makefile = (ROOT / "Makefile").read_text()
    blenders = re.search(r"^BLENDERS := (.+)$", makefile, re.M).group(1).split()
    main = re.search(r"^MAIN_BPY := (.+)$", makefile, re.M).group(1).strip()
    assert blenders == ["%d.%d" % v for v in compat.SUPPORTED]
    pins = {main: (ROOT / "requirements.txt").read_text()}
    for v in blenders:
        if v != main:
            pins[v] = (ROOT / f"requirements-bpy{v.replace('.', '')}.txt").read_text()
    for v, text in pins.items():  # each venv holds the Blender of its name
        assert re.search(rf"^bpy=={re.escape(v)}\.\d+$", text, re.M), v


def test_every_feature_is_where_the_table_says(bpy_session):
    """A probe that disagrees with the release the table gives is a wrong row (or a Blender
    that changed again): the table is what the README and the panels tell users."""
    bpy = bpy_session
    from jewel_mirror.addon import compat

    version = tuple(bpy.app.version[:2])
    for name, feature in compat.FEATURES.items():
        expected = feature.since is not None and version >= feature.since
        assert compat.found(name) is expected, (name, feature.since, version)
    with compat.disabled("metallic_bsdf"):
        assert not compat.has("metallic_bsdf")
    assert compat.has("metallic_bsdf") is compat.found("metallic_bsdf")
    assert compat.eevee_engine() in {
        e.identifier for e in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items
    }


@pytest.mark.parametrize("conductor", [True, False], ids=["this_blender", "without_metallic_bsdf"])
def test_metals_are_the_catalogues_on_either_path(bpy_empty, tmp_path, conductor):
    """``JM Metal``: the Metallic BSDF's physical conductor where Blender has it, else (4.2, or
    forced here on any Blender) the Principled BSDF's F82 tint model of the same metal; either
    renders (Cycles, one small frame: a metal sphere, not a missing node's magenta) and exports
    the same glTF metal."""
    bpy = bpy_empty
    import numpy as np

    from jewel_mirror.addon import compat
    from jewel_mirror.domain import catalogue
    from jewel_mirror.nodes import materials

    if conductor and not compat.has("metallic_bsdf"):
        pytest.skip("this Blender has no Metallic BSDF (4.3 on): the other case is its path")
    metal = catalogue.metal("gold_18k_yellow")
    with compat.disabled(*(() if conductor else ("metallic_bsdf",))):
        mat = materials.metal_material("gold_18k_yellow")
    group = mat.node_tree.nodes["Jewel Mirror"].node_tree
    kinds = {n.bl_idname for n in group.nodes}
    node = mat.node_tree.nodes["Jewel Mirror"]
    if conductor:
        assert "ShaderNodeBsdfMetallic" in kinds and "F82 Tint" not in node.inputs
    else:
        assert "ShaderNodeBsdfMetallic" not in kinds
        bsdf = next(n for n in group.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
        assert bsdf.inputs["Metallic"].default_value == 1.0
        assert bsdf.inputs["Specular Tint"].links[0].from_socket.name == "F82 Tint"
        assert tuple(node.inputs["Base Colour"].default_value)[:3] == pytest.approx(metal.base_colour, abs=1e-6)
        assert tuple(node.inputs["F82 Tint"].default_value)[:3] == pytest.approx(metal.f82_tint, abs=1e-6)
    assert tuple(node.inputs["IOR"].default_value) == pytest.approx(metal.n, abs=1e-6)

    # one frame: the sphere under a white world shows gold (red > green > blue), not magenta
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0, 0, 0))
    bpy.context.active_object.data.materials.append(mat)
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    cam.location = (0, -4, 0)
    cam.rotation_euler = (np.pi / 2, 0, 0)
    scene.camera = cam
    scene.world = bpy.data.worlds.new("w")
    compat.use_nodes(scene.world)
    scene.world.node_tree.nodes["Background"].inputs["Color"].default_value = (1, 1, 1, 1)
    scene.render.engine = "CYCLES"
    scene.cycles.device, scene.cycles.samples = "CPU", 4
    scene.render.resolution_x = scene.render.resolution_y = 24
    scene.render.filepath = str(tmp_path / "metal.png")
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(tmp_path / "metal.png"))
    px = np.array(img.pixels[:]).reshape(24, 24, 4)[8:16, 8:16, :3].mean((0, 1))
    assert px[0] > px[1] > px[2] > 0.05, px

    from jewel_mirror.export import gltf

    obj = bpy.context.active_object
    gltf.export_objects([obj], tmp_path / "metal.glb")
    out = next(m for m in glb_json(tmp_path / "metal.glb")["materials"] if m["name"] == mat.name)
    assert out["pbrMetallicRoughness"]["baseColorFactor"][:3] == pytest.approx(metal.base_colour, abs=1e-6)
    assert out["pbrMetallicRoughness"].get("metallicFactor", 1.0) == 1.0


def test_what_this_blender_lacks_is_told_in_the_panel_and_the_cli(bpy_empty, tmp_path):
    """Where a feature is missing the extension says what it does instead: a box in the Jewel
    panel, a warning of the first jewel built, a note on the command line's stderr; on a
    Blender with every feature none of them."""
    bpy = bpy_empty
    import ui_check

    from jewel_mirror.addon import compat

    lines = compat.limitations()
    assert [f.name for f in compat.missing()] == ([] if compat.has("metallic_bsdf") else ["metallic_bsdf"])
    assert all(bpy.app.version_string in line for line in lines)
    drawn = " ".join(text for kind, text in ui_check.draw(bpy.types.JEWEL_PT_jewel, bpy.context) if kind == "label")
    for line in lines:
        assert " ".join(line.split()) in " ".join(drawn.split())
    proc = subprocess.run(
        [sys.executable, "-m", "jewel_mirror", "export", str(EXAMPLES / "signet_ring.json"), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    notes = [line.removeprefix("note: ") for line in proc.stderr.splitlines() if line.startswith("note: ")]
    assert notes == lines
    assert (tmp_path / "signet_ring.glb").is_file()


def test_dispersion_is_what_the_exporter_writes_itself(bpy_empty, tmp_path):
    """KHR_materials_dispersion of a gem. Where Blender's exporter writes the extension itself
    (feature ``exporter_dispersion``, 5.2 on: from a ``glTF Material Output`` node's Dispersion
    input, with the volume from a Volume Absorption), the gem exported from those nodes is the
    same material, extension for extension and in the same order, as the one the hooks write
    without them; and with the nodes in place, the exporter's own values go out and the file is
    the same again. A Blender whose exporter writes none has only the hooks' (the value the
    exporter would write: the socket's single precision)."""
    bpy = bpy_empty
    from jewel_mirror.addon import compat, scene
    from jewel_mirror.domain import catalogue, config
    from jewel_mirror.export import gltf

    root = scene.create_jewel(config.load(EXAMPLES / "crystal_brooch.json"))
    gltf.export_jewel(root, tmp_path / "ours", report=False)
    doc = glb_json(tmp_path / "ours" / "crystal_brooch.glb")
    ours = {m["name"]: m for m in doc["materials"]}["JM Gem topaz"]
    stone = catalogue.stone("topaz")
    assert ours["extensions"]["KHR_materials_dispersion"] == {"dispersion": _f32(20.0 / stone.abbe)}
    keys = list(ours["extensions"])
    assert keys.index("KHR_materials_dispersion") == keys.index("KHR_materials_ior") - 1
    if not compat.has("exporter_dispersion"):
        assert not any(g.name.lower().startswith("gltf material output") for g in bpy.data.node_groups)
        pytest.skip(
            f"Blender {bpy.app.version_string}'s exporter writes no KHR_materials_dispersion "
            "(5.2 on): the hooks' extension is the one checked"
        )

    from test_export import exporter_volume_nodes

    thickness = ours["extensions"]["KHR_materials_volume"]["thicknessFactor"]
    with exporter_volume_nodes(bpy.data.materials["JM Gem topaz"], stone, thickness, 20.0 / stone.abbe):
        gltf.export_objects(gltf.jewel_objects(root), tmp_path / "ref.glb", bare=True)
        gltf.export_jewel(root, tmp_path / "native", report=False)
    ref = {m["name"]: m for m in glb_json(tmp_path / "ref.glb")["materials"]}["JM Gem topaz"]
    assert ref["extensions"]["KHR_materials_dispersion"] == ours["extensions"]["KHR_materials_dispersion"]
    assert [k for k in ours["extensions"] if k in ref["extensions"]] == list(ref["extensions"])
    for key, value in ref["extensions"].items():
        if key != "KHR_materials_specular":  # the hooks state it, the exporter drops defaults
            assert ours["extensions"][key] == value, key
    native = glb_json(tmp_path / "native" / "crystal_brooch.glb")
    assert native["materials"] == doc["materials"]
    assert native["extensionsUsed"] == doc["extensionsUsed"]


def test_the_preview_shadow_is_the_same_picture_on_either_path(bpy_empty, tmp_path):
    """The preview's shadow is a blurred mask moved about the anchor. Blender 4.2's compositor
    reads garbage along the picture's border when it moves a blurred image, so there the mask is
    moved first and blurred after (feature ``transform_of_blur``): the frame's border is the
    mirrored video wherever neither jewel nor shadow reaches it, and on a Blender with the
    feature both paths give the same frame to one level in 255."""
    bpy = bpy_empty
    import numpy as np
    from test_preview import H, W, _build, brooch_graph, make_clip

    from jewel_mirror.addon import compat
    from jewel_mirror.preview import render, setup

    clip = make_clip(tmp_path, n=2)
    png = str(tmp_path / "frame.png")
    frames = {}
    for path in ("this_blender", "moved_first"):
        if path == "moved_first" and not compat.has("transform_of_blur"):
            break  # this Blender's own path is that one
        with compat.disabled(*(("transform_of_blur",) if path == "moved_first" else ())):
            scene, state = _build(
                bpy, tmp_path, clip=clip, engine="cycles", samples=4, graph=brooch_graph(), scene=bpy.context.scene
            )
        assert state.plan.shadows and state.plan.blurs
        frame = render.render_frame(scene, scene.frame_start, png).astype(float)
        video = np.array(bpy.data.images["JM Video"].pixels[:]).reshape(H, W, 4)[::-1, :, :3] * 255
        off = np.abs(frame - video).max(-1)
        border = np.concatenate([off[0], off[-1], off[:, 0], off[:, -1]])
        assert border.max() < 1.0, f"{path}: the border differs from the video by {border.max():.0f}"
        assert (off > 3).sum() > 100  # the jewel and its shadow are there
        frames[path] = frame
        setup._STATES.pop(scene.name, None)
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    if len(frames) == 2:
        assert np.abs(frames["this_blender"] - frames["moved_first"]).max() <= 1.0
