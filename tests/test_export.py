# SPDX-License-Identifier: GPL-3.0-or-later
"""Export of every example through Blender's own glTF exporter, checked against things we did
not write: the Khronos glTF-Validator, Blender's glTF importer and three.js's GLTFLoader (both
npm tools run with node, see ``tests/js``). One export of all examples is shared by the module."""

from __future__ import annotations

import contextlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from glb import read_json as glb_json

pytestmark = [pytest.mark.blender, pytest.mark.matrix]  # every Blender of the matrix (make test)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

NODE = shutil.which("node")
HAVE_NPM_TOOLS = (
    NODE is not None
    and (ROOT / "node_modules" / "gltf-validator").is_dir()
    and (ROOT / "node_modules" / "three").is_dir()
)
needs_node = pytest.mark.skipif(not HAVE_NPM_TOOLS, reason="node + npm tools (tools/setup.sh)")

VARIANTS = {"rose": {"metal": "gold_18k_rose"}, "white": {"metal": "gold_18k_white"}, "sapphire": {"stone": "sapphire"}}
JUSTIFIED_WARNINGS: dict[str, str] = {}
"""Validator message codes accepted as warnings, with the reason. Empty: every example validates
with zero errors, zero warnings (and zero infos and hints)."""


def _loadable(path):
    from jewel_mirror.domain import config
    from jewel_mirror.domain.errors import JewelError

    try:
        return config.load(path)
    except JewelError:
        return None


def exporter_settings_group():
    """Blender's exporter's own ``glTF Material Output`` node group (made if missing); its
    helpers' module was renamed after Blender 4.2."""
    import bpy

    try:
        from io_scene_gltf2.blender.com.material_helpers import create_settings_group, get_gltf_node_name
    except ImportError:  # Blender 4.2
        from io_scene_gltf2.blender.com.gltf2_blender_material_helpers import (
            create_settings_group,
            get_gltf_node_name,
        )
    return bpy.data.node_groups.get(get_gltf_node_name()) or create_settings_group(get_gltf_node_name())


@contextlib.contextmanager
def exporter_volume_nodes(mat, stone, thickness: float, dispersion: float | None = None):
    """What Blender's exporter reads a gem's volume (and, 5.2 on, dispersion) from, in ``mat``
    for the duration: a Volume Absorption with the stone's colour and density on the glTF
    form's output (the one the exporter reads) and its ``glTF Material Output`` node."""
    nt = mat.node_tree
    out = nt.get_output_node("ALL")
    absorb = nt.nodes.new("ShaderNodeVolumeAbsorption")
    absorb.inputs["Color"].default_value = (*stone.absorption.colour, 1.0)
    absorb.inputs["Density"].default_value = stone.absorption.density_per_m
    nt.links.new(absorb.outputs["Volume"], out.inputs["Volume"])
    settings = nt.nodes.new("ShaderNodeGroup")
    settings.node_tree = exporter_settings_group()
    settings.inputs["Thickness"].default_value = thickness
    if dispersion is not None:
        settings.inputs["Dispersion"].default_value = dispersion
    try:
        yield
    finally:
        nt.nodes.remove(settings)
        nt.nodes.remove(absorb)


@pytest.fixture(scope="module")
def exported(bpy_session, tmp_path_factory):
    """Every loadable example exported once: {name: ExportResult}; the brooch with variants."""
    bpy = bpy_session
    from jewel_mirror.addon import scene
    from jewel_mirror.export import gltf

    out = tmp_path_factory.mktemp("export")
    results = {}
    for path in sorted(EXAMPLES.glob("*.json")):
        cfg = _loadable(path)
        if cfg is None:
            continue
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        scene.clear_caches()
        root = scene.create_jewel(cfg)
        variants = VARIANTS if cfg.name == "crystal_brooch" else cfg.options.get("variants")
        results[cfg.name] = gltf.export_jewel(root, out, variants=variants)
    return out, results


def test_every_export_matches_the_published_extras_schema(exported):
    """The extras a runtime reads (schemas/export.schema.json, docs/export.md): root, node ids,
    stone and metal optics, and per stone mesh its facet planes or why it has none."""
    import jsonschema

    schema = json.loads((ROOT / "schemas" / "export.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    out, results = exported
    stone_meshes = 0
    for name in results:
        doc = glb_json(out / f"{name}.glb")
        jsonschema.validate(doc, schema)
        stone_meshes += sum("planes" in m.get("extras", {}).get("jewel_mirror", {}) for m in doc["meshes"])
    assert stone_meshes >= len(results)  # every example has a stone mesh
    bad = glb_json(out / "solitaire_ring.glb")
    mesh = next(m for m in bad["meshes"] if "planes" in m.get("extras", {}).get("jewel_mirror", {}))
    mesh["extras"]["jewel_mirror"]["planes"] = [[0, 1, 0]]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_every_example_gives_the_three_outputs(exported):
    out, results = exported
    assert {"crystal_brooch", "solitaire_ring", "pave_band"} <= set(results)
    for name in results:
        for suffix in (".glb", ".passgraph.json", ".report.json"):
            assert (out / f"{name}{suffix}").stat().st_size > 0, (name, suffix)
        assert not (out / f"{name}.passgraph.xml").exists(), "the XML is written on request only"
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "temporary files left"


def test_pass_graph_references_glTF_nodes_by_stable_ids(exported):
    out, results = exported
    for name in results:
        doc = glb_json(out / f"{name}.glb")
        nodes = {n["name"]: n for n in doc["nodes"]}
        graph = json.loads((out / f"{name}.passgraph.json").read_text())
        drawn = {d for p in graph["passes"] for d in p["draws"]}
        assert drawn == {n["id"] for n in graph["nodes"]}
        for nid in drawn:
            assert nid in nodes, (name, nid)
            # the id only: jewel, role, shading and the drawing passes are the pass graph's
            assert nodes[nid]["extras"]["jewel_mirror"] == {"id": nid}
        named = [n for n in doc["nodes"] if "extras" in n]
        assert len(named) == len(doc["nodes"])
        assert all(n["extras"]["jewel_mirror"] == {"id": n["name"]} for n in named)
        assert doc["extras"]["jewel_mirror"]["passgraph"] == f"{name}.passgraph.json"
        assert doc["extras"]["jewel_mirror"]["node_extras"] == ["id"]


def test_pave_instances_are_nodes_named_as_the_decomposition_names_them(exported):
    out, results = exported
    doc = glb_json(out / "pave_band.glb")
    stones = sorted(n["name"] for n in doc["nodes"] if "#" in n["name"])
    assert stones and stones[0] == "pave_band/pave.stones#0000"
    assert len(stones) == len({n["name"] for n in doc["nodes"]} & set(stones))
    meshes = {n["mesh"] for n in doc["nodes"] if "#" in n["name"]}
    assert len(meshes) == 1, "linked duplicates share one glTF mesh"


def test_stone_materials_carry_transmission_ior_volume_specular_dispersion(exported):
    from jewel_mirror.domain import catalogue

    out, _ = exported
    doc = glb_json(out / "crystal_brooch.glb")
    mats = {m["name"]: m for m in doc["materials"]}
    topaz = mats["JM Gem topaz"]
    ext = topaz["extensions"]
    stone = catalogue.stone("topaz")
    assert ext["KHR_materials_transmission"]["transmissionFactor"] == 1
    assert ext["KHR_materials_ior"]["ior"] == pytest.approx(stone.ior, abs=1e-6)
    assert ext["KHR_materials_volume"]["thicknessFactor"] > 0
    assert ext["KHR_materials_specular"] == {"specularFactor": 1, "specularColorFactor": [1, 1, 1]}
    assert ext["KHR_materials_dispersion"]["dispersion"] == pytest.approx(20 / stone.abbe, rel=1e-5)
    assert topaz["extras"]["jewel_mirror"]["passes"] == ["colour:crystal_brooch/crystal"]
    for extension in (
        "KHR_materials_transmission",
        "KHR_materials_ior",
        "KHR_materials_volume",
        "KHR_materials_specular",
        "KHR_materials_dispersion",
    ):
        assert extension in doc["extensionsUsed"]
    silver = mats["JM Metal silver_925"]
    assert silver["pbrMetallicRoughness"]["baseColorFactor"][:3] == pytest.approx(
        catalogue.metal("silver_925").base_colour, abs=1e-6
    )
    assert "extensions" not in silver or "KHR_materials_transmission" not in silver["extensions"]


def test_variants_go_out_as_KHR_materials_variants(exported):
    out, _ = exported
    doc = glb_json(out / "crystal_brooch.glb")
    names = [v["name"] for v in doc["extensions"]["KHR_materials_variants"]["variants"]]
    assert sorted(names) == ["default", "rose", "sapphire", "white"]  # the exporter's order
    mats = [m["name"] for m in doc["materials"]]
    by_mesh = {m["name"]: m["primitives"][0] for m in doc["meshes"]}
    plate = by_mesh["crystal_brooch:plate"]
    mapping = {
        names[v]: mats[m["material"]]
        for m in plate["extensions"]["KHR_materials_variants"]["mappings"]
        for v in m["variants"]
    }
    assert mapping == {
        "default": "JM Metal silver_925",
        "rose": "JM Metal gold_18k_rose",
        "white": "JM Metal gold_18k_white",
        "sapphire": "JM Metal silver_925",
    }
    crystal = by_mesh["crystal_brooch:crystal"]
    mapping = {
        names[v]: mats[m["material"]]
        for m in crystal["extensions"]["KHR_materials_variants"]["mappings"]
        for v in m["variants"]
    }
    assert mapping["sapphire"] == "JM Gem sapphire" and mapping["rose"] == "JM Gem topaz"


def test_bad_variants_are_reported_with_their_field():
    from jewel_mirror.domain import config
    from jewel_mirror.domain.errors import JewelError
    from jewel_mirror.export.gltf import parse_variants

    cfg = config.load(EXAMPLES / "crystal_brooch.json")
    with pytest.raises(JewelError, match=r"options\.variants\.x\.metal"):
        parse_variants({"x": {"metal": "unobtainium"}}, cfg)
    with pytest.raises(JewelError, match="default"):
        parse_variants({"default": {"metal": "gold_24k"}}, cfg)
    assert parse_variants(None, cfg) == []


def test_export_leaves_the_scene_as_it_was(exported, bpy_session):
    bpy = bpy_session
    assert not [m.name for m in bpy.data.materials if m.name.endswith("(glTF)")]
    assert all(len(me.gltf2_variant_mesh_data) == 0 for me in bpy.data.meshes if hasattr(me, "gltf2_variant_mesh_data"))
    assert "jewel_mirror" not in bpy.context.preferences.addons


def _node_trees(bpy):
    return {
        m.name: (
            sorted((n.name, n.bl_idname) for n in m.node_tree.nodes),
            sorted(
                (lk.from_node.name, lk.from_socket.identifier, lk.to_node.name, lk.to_socket.identifier)
                for lk in m.node_tree.links
            ),
        )
        for m in bpy.data.materials
        if m.use_nodes and m.node_tree is not None
    }


def test_export_leaves_every_material_node_tree_as_it_was(bpy_empty, tmp_path):
    """The materials carry their glTF form (a Principled BSDF on the output the exporter reads):
    the export adds, removes and relinks nothing, for the design and its variant materials."""
    bpy = bpy_empty
    from jewel_mirror.addon import scene
    from jewel_mirror.domain import config
    from jewel_mirror.export import gltf

    root = scene.create_jewel(config.load(EXAMPLES / "crystal_brooch.json"))
    from jewel_mirror.nodes import materials

    materials.material_for("metal", "gold_18k_rose")  # a variant's material, made beforehand
    before = _node_trees(bpy)
    assert any("JM Gem" in name for name in before)
    gltf.export_jewel(root, tmp_path, variants={"rose": {"metal": "gold_18k_rose"}})
    assert _node_trees(bpy) == before
    doc = glb_json(tmp_path / "crystal_brooch.glb")
    assert any("KHR_materials_transmission" in (m.get("extensions") or {}) for m in doc["materials"])


@needs_node
def test_khronos_validator_zero_errors_zero_warnings(exported):
    out, results = exported
    files = [str(out / f"{name}.glb") for name in sorted(results)]
    proc = subprocess.run(
        [NODE, str(ROOT / "tests/js/validate.mjs"), *files],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    reports = json.loads(proc.stdout)
    for file, report in reports.items():
        issues = report["issues"]
        assert issues["numErrors"] == 0, (file, issues["messages"])
        unjustified = [m for m in issues["messages"] if m["severity"] == 1 and m["code"] not in JUSTIFIED_WARNINGS]
        assert not unjustified, (file, unjustified)
        assert issues["numInfos"] == 0 and issues["numHints"] == 0, (file, issues["messages"])
        used = report["info"].get("extensionsUsed", [])
        assert "KHR_materials_dispersion" in used or "KHR_materials_transmission" not in used


@needs_node
def test_three_js_sees_transmission_ior_volume_dispersion(exported):
    from jewel_mirror.domain import catalogue

    out, _ = exported
    files = [str(out / "crystal_brooch.glb"), str(out / "pave_band.glb")]
    proc = subprocess.run(
        [NODE, str(ROOT / "tests/js/three_load.mjs"), *files],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    seen = json.loads(proc.stdout)
    for file, key in ((files[0], "topaz"), (files[1], "diamond")):
        stone = catalogue.stone(key)
        m = seen[file]["materials"][f"JM Gem {key}"]
        assert m["type"] == "MeshPhysicalMaterial"
        assert m["transmission"] == 1
        assert m["ior"] == pytest.approx(stone.ior, abs=1e-5)
        assert m["thickness"] > 0
        assert m["dispersion"] == pytest.approx(20 / stone.abbe, rel=1e-5)
        assert m["specularIntensity"] == 1
    topaz = seen[files[0]]["materials"]["JM Gem topaz"]
    assert topaz["attenuationDistance"] == pytest.approx(
        1 / (catalogue.stone("topaz").absorption.density_per_mm * 1000), rel=1e-5
    )
    assert sorted(seen[files[0]]["variants"]) == ["default", "rose", "sapphire", "white"]
    graph = json.loads((out / "pave_band.passgraph.json").read_text())
    assert {n["id"] for n in graph["nodes"]} <= set(seen[files[1]]["nodes"])
    assert "crystal_brooch/crystal" in seen[files[0]]["nodes"]


def test_blender_reimport_gives_back_parts_names_and_materials(exported, bpy_empty):
    from jewel_mirror.domain import catalogue

    bpy = bpy_empty
    out, results = exported
    for name in ("crystal_brooch", "solitaire_ring"):
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        bpy.ops.import_scene.gltf(filepath=str(out / f"{name}.glb"))
        graph = results[name].graph
        names = {o.name for o in bpy.data.objects}
        assert {n.id for n in graph.nodes} <= names
        for obj in bpy.data.objects:
            if obj.type != "MESH":
                continue
            mat = obj.active_material
            bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
            if mat.name.startswith("JM Gem "):
                stone = catalogue.stone(mat.name.removeprefix("JM Gem "))
                assert bsdf.inputs["IOR"].default_value == pytest.approx(stone.ior, abs=1e-4)
                assert bsdf.inputs["Transmission Weight"].default_value == pytest.approx(1.0)
            else:
                metal = catalogue.metal(mat.name.removeprefix("JM Metal "))
                assert tuple(bsdf.inputs["Base Color"].default_value)[:3] == pytest.approx(metal.base_colour, abs=1e-4)
                assert bsdf.inputs["Metallic"].default_value == pytest.approx(1.0)


def test_pass_graph_json_is_byte_identical_across_two_exports(exported, bpy_empty, tmp_path):
    import xml.etree.ElementTree as ET

    from jewel_mirror.addon import scene
    from jewel_mirror.domain import config
    from jewel_mirror.domain.passgraph import from_json
    from jewel_mirror.domain.passgraph_xml import to_xml
    from jewel_mirror.export import gltf

    out, _ = exported
    root = scene.create_jewel(config.load(EXAMPLES / "crystal_brooch.json"))
    result = gltf.export_jewel(root, tmp_path, variants=VARIANTS, xml=True)
    assert (tmp_path / "crystal_brooch.passgraph.json").read_bytes() == (
        out / "crystal_brooch.passgraph.json"
    ).read_bytes()
    # asked for, the XML is written beside it: the same graph, as the writer gives it
    assert tmp_path / "crystal_brooch.passgraph.xml" in result.paths
    text = (tmp_path / "crystal_brooch.passgraph.xml").read_text(encoding="utf-8")
    assert text == to_xml(from_json((out / "crystal_brooch.passgraph.json").read_text()))
    steps = ET.fromstring(text).find("passes")
    assert [s.get("id") for s in steps] == [p.id for p in result.graph.passes]


def test_crystal_brooch_gives_the_papers_eight_steps(exported):
    from jewel_mirror.domain.passgraph import from_json

    out, _ = exported
    graph = from_json((out / "crystal_brooch.passgraph.json").read_text())
    plate, crystal = "crystal_brooch/plate", "crystal_brooch/crystal"
    assert [p.id for p in graph.passes] == [
        "environment",
        f"colour:{plate}",
        f"mask:{plate}",
        f"colour:{crystal}",
        f"mask:{crystal}",
        f"blur:{plate}",
        f"blur:{crystal}",
        "composite",
    ]
    assert graph.predecessors(f"colour:{crystal}") == ["environment", f"colour:{plate}"]
    assert graph.predecessors(f"blur:{plate}") == [f"mask:{plate}"]
    assert graph.predecessors(f"blur:{crystal}") == [f"mask:{crystal}"]
    assert set(graph.predecessors("composite")) == {
        f"colour:{plate}",
        f"colour:{crystal}",
        f"blur:{plate}",
        f"blur:{crystal}",
    }
    assert graph.pass_by_id("composite").output == "screen"


def _metal_only_config(tmp_path):
    """The signet ring when the build knows its kinds; else its band alone (metal only too)."""
    path = EXAMPLES / "signet_ring.json"
    if _loadable(path) is not None:
        return path
    data = json.loads(path.read_text())
    data["parts"] = [p for p in data["parts"] if p["kind"] == "shank"]
    alt = tmp_path / "signet_ring.json"
    alt.write_text(json.dumps(data))
    return alt


def test_metal_only_signet_ring_has_no_refraction_and_no_unused_resources(bpy_empty, tmp_path):
    from jewel_mirror.addon import scene
    from jewel_mirror.domain import config
    from jewel_mirror.export import gltf

    root = scene.create_jewel(config.load(_metal_only_config(tmp_path)))
    result = gltf.export_jewel(root, tmp_path / "out")
    graph = json.loads((tmp_path / "out" / "signet_ring.passgraph.json").read_text())
    assert {n["shading"] for n in graph["nodes"]} == {"reflective"}
    assert not [
        p for p in graph["passes"] if "refractive" in p["shader"] or any(i["role"] == "background" for i in p["inputs"])
    ]
    cube = next(r for r in graph["resources"] if r["id"] == "env.cube")
    assert "y-" not in cube["faces"]
    used = (
        {i["resource"] for p in graph["passes"] for i in p["inputs"]}
        | {p["output"] for p in graph["passes"]}
        | {p["depth"] for p in graph["passes"] if p["depth"]}
    )
    assert {r["id"] for r in graph["resources"]} <= used
    assert any(line.startswith("no_transmission") for line in result.log)
    doc = glb_json(tmp_path / "out" / "signet_ring.glb")
    assert "KHR_materials_transmission" not in doc.get("extensionsUsed", [])
    assert "KHR_materials_dispersion" not in doc.get("extensionsUsed", [])


def test_failed_export_leaves_earlier_output_untouched(exported, bpy_empty, tmp_path, monkeypatch):
    from jewel_mirror.addon import scene
    from jewel_mirror.domain import config
    from jewel_mirror.export import gltf

    out, _ = exported
    for p in out.glob("crystal_brooch.*"):
        shutil.copy(p, tmp_path / p.name)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    root = scene.create_jewel(config.load(EXAMPLES / "crystal_brooch.json"))

    def broken(*args, **kwargs):
        raise RuntimeError("exporter broke")

    monkeypatch.setattr(gltf, "export_objects", broken)
    with pytest.raises(RuntimeError, match="exporter broke"):
        gltf.export_jewel(root, tmp_path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def _cli(*args, timeout=240):
    return subprocess.run(
        [sys.executable, "-m", "jewel_mirror", "export", *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def test_cli_bad_config_exit_2_and_no_output(tmp_path):
    bad = tmp_path / "bad.json"
    data = json.loads((EXAMPLES / "crystal_brooch.json").read_text())
    data["metal"] = "unobtainium"
    bad.write_text(json.dumps(data))
    proc = _cli(bad, "--out", tmp_path / "out")
    assert proc.returncode == 2, proc.stderr
    assert "unobtainium" in proc.stderr and "FAILED" in proc.stderr
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_cli_batch_with_one_bad_jewel_still_writes_the_good_ones(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "jewel_mirror.jewel", "version": 1, "name": "bad"}')
    out = tmp_path / "out"
    proc = _cli(
        EXAMPLES / "crystal_brooch.json", bad, EXAMPLES / "solitaire_ring.json", "--out", out, "--workers", "2", "--xml"
    )  # --xml: through the workers too
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert any("ok crystal_brooch" in line for line in lines)
    assert any("ok solitaire_ring" in line for line in lines)
    assert any("FAILED" in line and "bad.json" in line and "metal" in line for line in lines)
    assert any(line.startswith("exported 2 of 3 jewels") for line in lines)
    for name in ("crystal_brooch", "solitaire_ring"):
        for suffix in (".glb", ".passgraph.json", ".passgraph.xml", ".report.json"):
            assert (out / f"{name}{suffix}").is_file()
    assert not list(out.glob("bad*"))
    assert sorted(line.split("\t")[0] for line in proc.stdout.splitlines()) == ["crystal_brooch", "solitaire_ring"]


def test_cli_gltf_format_writes_gltf_and_bin(tmp_path):
    proc = _cli(EXAMPLES / "crystal_brooch.json", "--out", tmp_path, "--format", "gltf", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "crystal_brooch.gltf").read_text())
    assert (tmp_path / doc["buffers"][0]["uri"]).is_file()
    assert "crystal_brooch/crystal" in {n["name"] for n in doc["nodes"]}


# --- a designer's own objects (not made by the extension) ---------------------------------------
def _principled_material(bpy, name, metallic=0.0, transmission=0.0, ior=1.5, colour=(0.8, 0.8, 0.8)):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*colour, 1.0)
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Transmission Weight"].default_value = transmission
    bsdf.inputs["IOR"].default_value = ior
    bsdf.inputs["Roughness"].default_value = 0.1
    return mat


def _own_model(bpy):
    """Two designs of plain bpy objects: a ring (an Empty parenting a metal torus, a ruby-like
    stone and an opaque enamel bead) and, in a collection, a pair of linked-duplicate stones."""
    gold = _principled_material(bpy, "My Gold", metallic=1.0, colour=(1.0, 0.77, 0.33))
    ruby = _principled_material(bpy, "My Ruby", transmission=1.0, ior=1.762, colour=(0.9, 0.1, 0.2))
    ruby["abbe"] = 72.2
    enamel = _principled_material(bpy, "My Enamel", colour=(0.1, 0.2, 0.8))
    ring = bpy.data.objects.new("MyRing", None)
    bpy.context.scene.collection.objects.link(ring)
    bpy.ops.mesh.primitive_torus_add(major_radius=0.009, minor_radius=0.0012, location=(0, 0, 0))
    band = bpy.context.active_object
    band.name = "band"
    bpy.ops.mesh.primitive_ico_sphere_add(radius=0.003, subdivisions=2, location=(0, 0, 0.0115))
    stone = bpy.context.active_object
    stone.name = "stone"
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.001, location=(0.006, 0, 0.0085))
    bead = bpy.context.active_object
    bead.name = "bead"
    for obj, mat in ((band, gold), (stone, ruby), (bead, enamel)):
        obj.data.materials.append(mat)
        obj.parent = ring
    coll = bpy.data.collections.new("Studs")
    bpy.context.scene.collection.children.link(coll)
    bpy.ops.mesh.primitive_ico_sphere_add(radius=0.002, subdivisions=2, location=(0.1, 0, 0))
    left = bpy.context.active_object
    left.name = "stud_left"
    left.data.materials.append(ruby)
    right = bpy.data.objects.new("stud_right", left.data)  # a linked duplicate
    right.location = (0.12, 0, 0)
    for obj in (left, right):
        for c in list(obj.users_collection):
            c.objects.unlink(obj)
        coll.objects.link(obj)
    return ring, coll


def test_own_objects_export_classified_from_their_materials(bpy_empty, tmp_path):
    """A designer's own bpy scene (no extension data): classified from the Principled BSDF,
    one branch per top-level parent / collection, stable ids in the glTF, dispersion from the
    material's Abbe number; Blender's exporter + hooks, checked by the Khronos validator."""
    bpy = bpy_empty
    from jewel_mirror.export import selection

    ring, coll = _own_model(bpy)
    result = selection.export_selection([ring, *coll.objects], tmp_path, "own_model")
    names = sorted(p.name for p in result.paths)
    assert names == ["own_model.glb", "own_model.passgraph.json", "own_model.report.json"]
    graph = json.loads((tmp_path / "own_model.passgraph.json").read_text())
    shading = {n["id"]: n["shading"] for n in graph["nodes"]}
    assert shading == {
        "MyRing/band": "reflective",
        "MyRing/stone": "refractive",
        "MyRing/bead": "opaque",
        "Studs/stud_left": "refractive",
        "Studs/stud_right": "refractive",
    }
    assert {b["id"]: b["jewels"] for b in graph["branches"]} == {"MyRing": ["MyRing"], "Studs": ["Studs"]}
    doc = glb_json(tmp_path / "own_model.glb")
    by_name = {n["name"]: n for n in doc["nodes"]}
    for nid in shading:
        # the id and the Blender object; shading and passes are the pass graph's
        assert by_name[nid]["extras"]["jewel_mirror"] == {"id": nid, "object": nid.split("/")[1]}
    empty = by_name["MyRing"]["extras"]["jewel_mirror"]  # no graph node: says what it is
    assert empty == {"id": "MyRing", "object": "MyRing", "jewel": "MyRing", "role": "group"}
    mats = {m["name"]: m for m in doc["materials"]}
    ruby = mats["My Ruby"]["extensions"]
    assert ruby["KHR_materials_ior"]["ior"] == pytest.approx(1.762, abs=1e-3)
    assert ruby["KHR_materials_transmission"]["transmissionFactor"] == pytest.approx(1.0)
    assert ruby["KHR_materials_dispersion"]["dispersion"] == pytest.approx(20 / 72.2, abs=1e-5)
    assert mats["My Gold"]["pbrMetallicRoughness"].get("metallicFactor", 1.0) == pytest.approx(1.0)  # glTF default
    report = json.loads((tmp_path / "own_model.report.json").read_text())
    assert {p["id"]: p["role"] for p in report["parts"]}["MyRing/stone"] == "stone"
    if HAVE_NPM_TOOLS:
        proc = subprocess.run(
            [NODE, str(ROOT / "tests/js/validate.mjs"), str(tmp_path / "own_model.glb")],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
        )
        for file, rep in json.loads(proc.stdout).items():
            issues = rep["issues"]
            assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, (file, issues["messages"])
    # the scene is left as it was: no material or object added or renamed
    assert sorted(o.name for o in bpy.data.objects) == ["MyRing", "band", "bead", "stone", "stud_left", "stud_right"]


def test_own_objects_bad_input_names_the_field(bpy_empty, tmp_path):
    bpy = bpy_empty
    from jewel_mirror.domain.errors import JewelError
    from jewel_mirror.export import selection

    bpy.ops.mesh.primitive_cube_add(size=0.01)
    bare = bpy.context.active_object
    bare.name = "no_material"
    with pytest.raises(JewelError) as err:
        selection.export_selection([bare], tmp_path, "bad")
    assert "objects['no_material'].material_slots" in str(err.value)
    empty = bpy.data.objects.new("lonely", None)
    bpy.context.scene.collection.objects.link(empty)
    with pytest.raises(JewelError) as err:
        selection.export_selection([empty], tmp_path, "bad")
    assert "selection" in str(err.value)
    assert not list(tmp_path.iterdir())


def test_export_operator_uses_the_selection_without_an_active_jewel(bpy_empty, tmp_path):
    bpy = bpy_empty
    ring, _ = _own_model(bpy)
    for o in bpy.data.objects:
        o.select_set(o.name in {"MyRing", "band", "stone", "bead"})
    bpy.context.view_layer.objects.active = bpy.data.objects["stone"]
    result = bpy.ops.jewel.export_gltf(filepath=str(tmp_path / "my ring.glb"))
    assert result == {"FINISHED"}
    graph = json.loads((tmp_path / "my_ring.passgraph.json").read_text())
    assert sorted(n["id"] for n in graph["nodes"]) == ["MyRing/band", "MyRing/bead", "MyRing/stone"]
    assert {n["name"] for n in glb_json(tmp_path / "my_ring.glb")["nodes"]} >= {
        "MyRing",
        "MyRing/band",
        "MyRing/bead",
        "MyRing/stone",
    }


def test_cli_blend_of_own_objects_whole_file_and_one_collection(bpy_empty, tmp_path):
    bpy = bpy_empty
    _own_model(bpy)
    blend = tmp_path / "own.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), check_existing=False)
    out = tmp_path / "out"
    proc = _cli(blend, "--out", out, "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    graph = json.loads((out / "own.passgraph.json").read_text())
    assert sorted(b["id"] for b in graph["branches"]) == ["MyRing", "Studs"]
    proc = _cli(blend, "--out", out, "--collection", "Studs", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    graph = json.loads((out / "Studs.passgraph.json").read_text())
    assert sorted(n["id"] for n in graph["nodes"]) == ["Studs/stud_left", "Studs/stud_right"]
    proc = _cli(blend, "--out", out, "--collection", "Nope", "--workers", "1")
    assert proc.returncode == 2
    assert "--collection" in proc.stderr and "Nope" in proc.stderr and "Studs" in proc.stderr


def test_gem_volume_from_the_hook_is_what_the_exporter_writes_from_nodes(bpy_empty, tmp_path):
    """The hook writes a gem's KHR_materials_volume (no glTF Material Output group node is put
    into the material: that rebuilt the dependency graph of every object). It must be what
    Blender's exporter itself writes for a Volume Absorption with the stone's colour and density
    and that group node with the same thickness: same values, same key order, the extension at
    the same place, the material single-sided; and no node group is left in the file."""
    bpy = bpy_empty
    from jewel_mirror.addon import scene
    from jewel_mirror.domain import catalogue, config
    from jewel_mirror.export import gltf

    root = scene.create_jewel(config.load(EXAMPLES / "crystal_brooch.json"))
    groups_before = sorted(g.name for g in bpy.data.node_groups)
    gltf.export_jewel(root, tmp_path / "ours", report=False)
    assert sorted(g.name for g in bpy.data.node_groups) == groups_before
    ours = {m["name"]: m for m in glb_json(tmp_path / "ours" / "crystal_brooch.glb")["materials"]}
    topaz = ours["JM Gem topaz"]
    volume = topaz["extensions"]["KHR_materials_volume"]
    stone = catalogue.stone("topaz")
    assert stone.absorption.density_per_m > 0  # the case with an attenuation distance

    # the exporter's own volume: the nodes it reads, in the material, our hooks not enabled
    with exporter_volume_nodes(bpy.data.materials["JM Gem topaz"], stone, volume["thicknessFactor"]):
        gltf.export_objects(gltf.jewel_objects(root), tmp_path / "ref.glb", bare=True)
    ref = {m["name"]: m for m in glb_json(tmp_path / "ref.glb")["materials"]}["JM Gem topaz"]
    ref_volume = ref["extensions"]["KHR_materials_volume"]
    assert list(volume.items()) == list(ref_volume.items())
    assert "attenuationDistance" in volume
    assert topaz["doubleSided"] is ref["doubleSided"] is False
    ours_order = [k for k in topaz["extensions"] if k in ref["extensions"]]
    assert ours_order == list(ref["extensions"])
