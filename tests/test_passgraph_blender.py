# SPDX-License-Identifier: GPL-3.0-or-later
"""The pass graph as a Blender node tree (``JewelPassGraphTree``): passes as nodes,
dependencies as links, parameters as node properties; editing changes the export; the JSON
round-trips through the tree; the export operator and its menu entry."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytestmark = pytest.mark.matrix  # every Blender of the matrix (make test)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture
def brooch(bpy_empty):
    from jewel_mirror.addon import scene
    from jewel_mirror.domain import config

    return scene.create_jewel(config.load(EXAMPLES / "crystal_brooch.json"))


def _graph(root):
    from jewel_mirror.addon import scene
    from jewel_mirror.export import gltf

    return gltf.passgraph_of(scene.built_jewel(root))


def test_tree_has_a_node_per_pass_and_a_link_per_dependency(brooch):
    from jewel_mirror.nodes import passgraph_tree as pt

    graph = _graph(brooch)
    tree = pt.build_tree(graph, brooch.name)
    assert tree.bl_idname == "JewelPassGraphTree"
    assert sorted(n.pass_id for n in tree.nodes) == sorted(p.id for p in graph.passes)
    links = sorted((link.from_node.pass_id, link.to_node.pass_id) for link in tree.links)
    expected = sorted((q, p.id) for p in graph.passes for q in graph.predecessors(p.id))
    assert sorted(set(links)) == sorted(set(expected))
    blur = tree.nodes["blur:crystal_brooch/plate"]
    assert blur.blur_radius == pytest.approx(3.0)
    comp = tree.nodes["composite"]
    assert comp.shadow_strength == pytest.approx(0.5)
    assert tuple(comp.shadow_offset) == pytest.approx((0.01, -0.02))


def test_json_round_trips_through_the_tree(brooch):
    from jewel_mirror.domain.passgraph import from_json, to_json
    from jewel_mirror.nodes import passgraph_tree as pt

    text = to_json(_graph(brooch))
    tree = pt.build_tree(from_json(text), brooch.name)
    assert to_json(pt.graph_from_tree(tree)) == text


def test_editing_the_tree_changes_the_export_and_reimports(brooch, tmp_path):
    from jewel_mirror.domain.passgraph import from_json, to_json
    from jewel_mirror.export import gltf
    from jewel_mirror.nodes import passgraph_tree as pt

    tree = pt.build_tree(_graph(brooch), brooch.name)
    tree.nodes["blur:crystal_brooch/crystal"].blur_radius = 5.5
    tree.nodes["composite"].shadow_strength = 0.25
    tree.nodes["composite"].shadow_offset = (0.03, -0.04)
    gltf.export_jewel(brooch, tmp_path)
    text = (tmp_path / "crystal_brooch.passgraph.json").read_text()
    data = json.loads(text)
    passes = {p["id"]: p for p in data["passes"]}
    assert passes["blur:crystal_brooch/crystal"]["params"]["radius_px"] == 5.5
    assert passes["blur:crystal_brooch/plate"]["params"]["radius_px"] == 3.0
    for shadow in passes["composite"]["params"]["shadows"]:
        assert shadow["strength"] == 0.25 and shadow["offset"] == [0.03, -0.04]
    # re-import of the exported JSON into a fresh tree gives the same JSON back
    tree2 = pt.build_tree(from_json(text), "other")
    assert to_json(pt.graph_from_tree(tree2)) == text


def test_a_stale_tree_is_rebuilt_from_the_geometry(brooch, tmp_path):
    from jewel_mirror.export import gltf
    from jewel_mirror.nodes import passgraph_tree as pt

    tree = pt.build_tree(_graph(brooch), brooch.name)
    tree.nodes.remove(tree.nodes["mask:crystal_brooch/plate"])
    result = gltf.export_jewel(brooch, tmp_path)
    assert len(result.graph.passes) == 8
    assert "mask:crystal_brooch/plate" in {n.pass_id for n in pt.tree_for(brooch.name).nodes}


def test_export_operator_and_menu(brooch, tmp_path, bpy_empty):
    bpy = bpy_empty
    from jewel_mirror.operators import export as export_ops

    bpy.context.view_layer.objects.active = brooch
    assert bpy.ops.jewel.export_gltf.poll()
    result = bpy.ops.jewel.export_gltf(filepath=str(tmp_path / "anything.glb"))
    assert result == {"FINISHED"}
    assert (tmp_path / "crystal_brooch.glb").is_file()
    assert (tmp_path / "crystal_brooch.passgraph.json").is_file()
    assert not (tmp_path / "crystal_brooch.passgraph.xml").exists()  # opt-in
    assert bpy.ops.jewel.export_gltf(filepath=str(tmp_path / "anything.glb"), write_xml=True) == {"FINISHED"}
    assert (tmp_path / "crystal_brooch.passgraph.xml").read_text().startswith("<?xml")
    assert bpy.ops.jewel.passgraph_tree() == {"FINISHED"}
    assert export_ops.menu_export in bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()
    bpy.context.view_layer.objects.active = None
    assert not bpy.ops.jewel.export_gltf.poll()
