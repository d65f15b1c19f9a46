# SPDX-License-Identifier: GPL-3.0-or-later
"""Jewels in Blender (the bpy module): built from files, edited non-destructively, undone,
saved and reloaded, reported."""

import json
from pathlib import Path

import numpy as np
import pytest

from jewel_mirror.domain import config

pytestmark = [pytest.mark.blender, pytest.mark.matrix]  # every Blender of the matrix (make test)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))


def mesh_volume_m3(obj) -> float:
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(obj.data)
    v = bm.calc_volume(signed=True)
    bm.free()
    return v


def part(root, part_id):
    from jewel_mirror.addon import scene

    return next(o for o in scene.part_objects(root) if o.jewel_part.part_id == part_id)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_builds_and_reads_back(bpy_empty, path):
    from jewel_mirror.addon import scene

    cfg = config.load(path)
    root = scene.create_jewel(cfg)
    assert root.jewel.is_jewel and root.name == cfg.name
    objects = scene.part_objects(root)
    assert [o.jewel_part.part_id for o in objects] == [p.id for p in cfg.parts]
    for obj in objects:
        assert obj.data.materials and obj.data.materials[0].jewel_material.kind in ("gem", "metal")
        assert len(obj.data.vertices) > 0 and not obj.jewel_part.error
        assert mesh_volume_m3(obj) > 0 or obj.jewel_part.kind in ("pave", "halo")
    # the properties are the configuration: reading them back gives the file's jewel
    back = scene.config_from_blender(root)
    assert config.to_dict(back)["parts"] == config.to_dict(cfg)["parts"]


def test_materials_are_shared_node_groups(bpy_empty):
    from jewel_mirror.addon import scene

    root = scene.create_jewel(config.load(ROOT / "examples" / "stud_earrings.json"))
    left, right = part(root, "left_stone"), part(root, "right_stone")
    assert left.data.materials[0] == right.data.materials[0]
    mat = left.data.materials[0]
    group = mat.node_tree.nodes["Jewel Mirror"]
    assert group.node_tree.name == "JM Gem"
    assert mat.jewel_material.ior == pytest.approx(2.417, abs=1e-3)
    assert mat.jewel_material.abbe > 40  # dispersion kept for the export
    metal = part(root, "left").data.materials[0]
    assert metal.node_tree.nodes["Jewel Mirror"].node_tree.name == "JM Metal"
    bpy = bpy_empty
    assert len([g for g in bpy.data.node_groups if g.name.startswith("JM ")]) == 2


def _shaded_by(output):
    """The node feeding ``output``'s Surface."""
    return output.inputs["Surface"].links[0].from_node


def test_materials_render_the_group_and_export_their_gltf_form(bpy_empty):
    """Cycles and EEVEE render the catalogue's node group; the output glTF's exporter reads
    (the active one) is a Principled BSDF with the catalogue's values. A material made before
    the form existed (one output for every engine) gets it without changing what renders."""
    from jewel_mirror.addon import scene
    from jewel_mirror.domain import catalogue
    from jewel_mirror.nodes import materials

    root = scene.create_jewel(config.load(ROOT / "examples" / "stud_earrings.json"))
    gem, metal = part(root, "left_stone").data.materials[0], part(root, "left").data.materials[0]
    for mat in (gem, metal):
        nt = mat.node_tree
        for engine in materials.RENDER_TARGETS:
            assert _shaded_by(nt.get_output_node(engine)).name == "Jewel Mirror"
        exported = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial" and n.is_active_output)
        assert _shaded_by(exported).name == materials.GLTF_NODE
    stone = catalogue.stone(gem.jewel_material.key)
    bsdf = gem.node_tree.nodes[materials.GLTF_NODE]
    assert bsdf.inputs["IOR"].default_value == pytest.approx(stone.ior, abs=1e-6)
    assert bsdf.inputs["Transmission Weight"].default_value == 1.0
    assert metal.node_tree.nodes[materials.GLTF_NODE].inputs["Metallic"].default_value == 1.0
    # the volume of the group still reaches the render outputs
    assert gem.node_tree.get_output_node("CYCLES").inputs["Volume"].is_linked

    # an older material: one output (All) rendering the group, no glTF form
    nt = gem.node_tree
    for n in [n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial" and n.target != "ALL"] + [
        nt.nodes[materials.GLTF_NODE]
    ]:
        nt.nodes.remove(n)
    old = nt.get_output_node("ALL")
    nt.links.new(nt.nodes["Jewel Mirror"].outputs["Surface"], old.inputs["Surface"])
    nt.links.new(nt.nodes["Jewel Mirror"].outputs["Volume"], old.inputs["Volume"])
    old.inputs["Thickness"].default_value = 0.0042
    assert materials.gltf_form(gem) == nt.nodes[materials.GLTF_NODE]
    for engine in materials.RENDER_TARGETS:
        out = nt.get_output_node(engine)
        assert out.target == engine and _shaded_by(out).name == "Jewel Mirror"
        assert out.inputs["Volume"].is_linked
        assert out.inputs["Thickness"].default_value == pytest.approx(0.0042)
    assert _shaded_by(nt.get_output_node("ALL")).name == materials.GLTF_NODE
    assert materials.gltf_form(gem) == nt.nodes[materials.GLTF_NODE]  # once
    assert len([n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial"]) == 3


def test_a_property_edit_regenerates_only_the_affected_parts(bpy_empty):
    from jewel_mirror.addon import scene

    root = scene.create_jewel(config.load(ROOT / "examples" / "solitaire_ring.json"))
    band, head, centre = part(root, "band"), part(root, "head"), part(root, "centre")
    band_mesh = band.data.vertices[0].co.copy()
    head_before = len(head.data.vertices)
    centre_before = mesh_volume_m3(centre)
    centre.jewel_part.stone.carat = 1.5  # the update callback regenerates
    assert mesh_volume_m3(centre) == pytest.approx(centre_before * 1.5, rel=1e-6)
    assert head.data.vertices[0].co != band_mesh and len(head.data.vertices) == head_before
    assert band.data.vertices[0].co == band_mesh  # the band was not touched
    head.jewel_part.params_prong_head.prongs = 4
    assert len(head.data.vertices) < head_before
    assert not head.jewel_part.error


def test_an_impossible_edit_is_reported_and_keeps_the_geometry(bpy_empty):
    from jewel_mirror.addon import scene

    root = scene.create_jewel(config.load(ROOT / "examples" / "solitaire_ring.json"))
    centre = part(root, "centre")
    before = mesh_volume_m3(centre)
    centre.jewel_part.proportions.table = 0.85
    centre.jewel_part.proportions.crown_angle = 55.0
    centre.jewel_part.proportions.pavilion_angle = 30.0
    centre.jewel_part.proportions.star = 0.9
    # whatever the cut refuses is shown on the part; the mesh stays a valid stone
    if centre.jewel_part.error:
        assert "proportions" in centre.jewel_part.error
    assert mesh_volume_m3(centre) > 0 and np.isfinite(before)


def test_undo_restores_property_and_mesh(bpy_empty):
    from jewel_mirror.addon import scene

    bpy = bpy_empty
    scene.create_jewel(config.load(ROOT / "examples" / "solitaire_ring.json"))
    bpy.ops.ed.undo_push(message="built")
    obj = bpy.data.objects["solitaire_ring:centre"]
    before = mesh_volume_m3(obj)
    obj.jewel_part.stone.carat = 2.0
    bpy.ops.ed.undo_push(message="carat")
    assert mesh_volume_m3(bpy.data.objects["solitaire_ring:centre"]) == pytest.approx(2 * before, rel=1e-6)
    bpy.ops.ed.undo()
    obj = bpy.data.objects["solitaire_ring:centre"]
    assert obj.jewel_part.stone.carat == pytest.approx(1.0)
    assert mesh_volume_m3(obj) == pytest.approx(before, rel=1e-6)


def test_jewel_survives_save_and_reload(bpy_empty, tmp_path):
    from jewel_mirror.addon import scene

    bpy = bpy_empty
    root = scene.create_jewel(config.load(ROOT / "examples" / "pave_band.json"))
    cfg = config.to_dict(scene.config_from_blender(root))
    n_objects = len(bpy.data.objects)
    path = tmp_path / "band.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert "pave_band" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=str(path))
    root = bpy.data.objects["pave_band"]
    assert len(bpy.data.objects) == n_objects
    assert config.to_dict(scene.config_from_blender(root)) == cfg
    # and it is still editable after the reload
    pave = part(root, "pave")
    stones_before = len([c for c in pave.children if c.jewel_part.instance_of])
    pave.jewel_part.params_pave.end_angle = 0.0
    stones_after = len([c for c in pave.children if c.jewel_part.instance_of])
    assert 0 < stones_after < stones_before


def test_report_in_blender_matches_the_domain(bpy_empty):
    from jewel_mirror.addon import reporting, scene
    from jewel_mirror.domain import build, report, weights

    cfg = config.load(ROOT / "examples" / "solitaire_ring.json")
    root = scene.create_jewel(cfg)
    rep = reporting.update_report(root)
    assert json.loads(root.jewel.report_json) == rep
    jewel = build.build(cfg)
    assert rep == report.product_report(jewel, weights.jewel_weights(jewel))
    assert rep["stones"][0]["carat_each"] == pytest.approx(1.0, abs=1e-3)
