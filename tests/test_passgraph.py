# SPDX-License-Identifier: GPL-3.0-or-later
"""Pass graph: the paper's 8-step brooch, pruning rules, JSON (schema, determinism, round
trip), validation errors, the XML writer."""

from __future__ import annotations

import dataclasses
import json
import random
import re
import xml.etree.ElementTree as ET

import jsonschema
import pytest

from jewel_mirror.domain.decomposition import (
    CRYSTAL,
    GOLD,
    Environment,
    Geometry,
    Material,
    Part,
    Scene,
    SceneOptions,
    brooch_scene,
    disc_points,
    pave_band_scene,
    round_stone_points,
)
from jewel_mirror.domain.errors import JewelError
from jewel_mirror.domain.passgraph import (
    SCHEMA_PATH,
    VERSION,
    PassInput,
    build_passgraph,
    export_log,
    from_json,
    to_dict,
    to_json,
    validate,
)
from jewel_mirror.domain.passgraph_xml import to_xml

ENAMEL = Material("diffuse", roughness=0.8, base_colour=(0.1, 0.2, 0.7), name="enamel")


def rules(graph):
    return {e.rule for e in graph.log}


def kinds(graph):
    return [p.kind for p in graph.passes]


def metal_only_scene(**opts):
    plate = Part("pin/plate", "pin", "metal", GOLD, Geometry(disc_points((0, 0, 0), 8, 1.5), convex=True))
    bead = Part("pin/bead", "pin", "metal", GOLD, Geometry(round_stone_points((0, 3, 0), 4.0), convex=True))
    return Scene([plate, bead], SceneOptions(**opts))


def enamel_scene(**opts):
    return Scene(
        [Part("badge/enamel", "badge", "other", ENAMEL, Geometry(disc_points((0, 0, 0), 8, 1.5), convex=True))],
        SceneOptions(**opts),
    )


# --- the paper's brooch: 8 steps, two parallel chains and a final composition ---------------------
def test_brooch_has_the_papers_eight_steps():
    g = build_passgraph(brooch_scene())
    step = {i: p for i, p in enumerate(g.passes, 1)}
    assert len(g.passes) == 8
    assert kinds(g) == ["environment_cubemap", "colour", "mask", "colour", "mask", "blur", "blur", "composite"]
    pred = {i: {j for j, q in step.items() if q.id in g.predecessors(p.id)} for i, p in step.items()}
    # 1: the environment cube map (fixed shots + mirrored live video), read by both colour passes
    assert pred[1] == set() and step[1].draws == ()
    assert any(i.resource == "video.mirror" for i in step[1].inputs)
    # chain 2-3-6: the metal part; chain 4-5-7: the crystal, whose colour pass reads the metal's
    assert step[2].draws == ("brooch/metal",) and step[4].draws == ("brooch/crystal",)
    assert pred[2] == {1} and pred[3] == {2} and pred[6] == {3}
    assert pred[4] == {1, 2} and pred[5] == {4} and pred[7] == {5}
    assert step[6].kind == step[7].kind == "blur"
    # 8: back to front over the video, from the colours and blurred masks; shadows from the
    # blurred masks, scaled and offset
    assert pred[8] == {2, 4, 6, 7} and step[8].output == "screen"
    assert any(i.resource == "video.mirror" for i in step[8].inputs)
    layers = step[8].params["layers"]
    assert [x["colour"] for x in layers] == [step[2].output, step[4].output]  # metal first
    assert [x["mask"] for x in layers] == [step[6].output, step[7].output]
    shadows = step[8].params["shadows"]
    assert [s["mask"] for s in shadows] == [step[6].output, step[7].output]
    assert all(s["scale"] == 1.05 and s["strength"] == 0.5 for s in shadows)
    # the two chains are parallel: neither reads the other's mask or blur
    assert not ({3, 6} & (pred[4] | pred[5] | pred[7])) and not ({4, 5, 7} & (pred[3] | pred[6]))


def test_brooch_refraction_reads_the_metal_and_the_video_face():
    g = build_passgraph(brooch_scene())
    crystal = g.pass_by_id("colour:brooch/crystal")
    assert crystal.shader == "jm_colour_refractive_dispersive"
    assert crystal.params["transmission_face"] == "y-"
    assert "y-" in g.resource_by_id("env.cube").faces
    assert PassInput("rt.colour:brooch/metal", "background") in crystal.inputs


# --- pruning rules: one scene that needs it, one that does not ------------------------------------
def test_no_refraction_for_metal_only_jewel():
    metal = build_passgraph(metal_only_scene())
    assert all(not p.shader.startswith("jm_colour_refractive") for p in metal.passes)
    assert all(i.role != "background" for p in metal.passes for i in p.inputs)
    assert "y-" not in metal.resource_by_id("env.cube").faces
    assert "no_transmission" in rules(metal)
    brooch = build_passgraph(brooch_scene())
    assert any(i.role == "background" for p in brooch.passes for i in p.inputs)
    assert "no_transmission" not in rules(brooch)


def test_no_environment_if_nothing_reflects():
    g = build_passgraph(enamel_scene())
    assert "environment_cubemap" not in kinds(g)
    assert all(r.id != "env.cube" and not r.id.startswith("env.shot") for r in g.resources)
    assert "environment_unused" in rules(g)
    assert g.pass_by_id("colour:badge/enamel").inputs == ()
    assert "environment_cubemap" in kinds(build_passgraph(metal_only_scene()))


def test_no_live_update_when_no_face_is_live():
    static = build_passgraph(metal_only_scene(environment=Environment(live=())))
    assert "environment_cubemap" not in kinds(static)
    cube = static.resource_by_id("env.cube")
    assert (cube.kind, cube.source) == ("cubemap", "static")
    assert "video.mirror" not in [i.resource for p in static.passes[:-1] for i in p.inputs]
    assert "static_environment" in rules(static)
    live = build_passgraph(metal_only_scene())
    assert live.resource_by_id("env.cube").source == "rendered"
    assert "static_environment" not in rules(live)


def test_no_shadows_when_off():
    off = build_passgraph(brooch_scene(SceneOptions(shadows=False)))
    assert off.passes[-1].params["shadows"] == []
    assert "shadows_off" in rules(off)
    on = build_passgraph(brooch_scene())
    assert len(on.passes[-1].params["shadows"]) == 2


def test_no_shadow_for_parts_that_cast_none():
    parts = brooch_scene().parts
    parts[0] = dataclasses.replace(parts[0], casts_shadow=False)
    g = build_passgraph(Scene(parts))
    assert [s["mask"] for s in g.passes[-1].params["shadows"]] == ["rt.blur:brooch/crystal"]
    assert "no_shadow_caster" in rules(g)


def test_no_mask_blur_without_edge_against_the_video():
    small = build_passgraph(brooch_scene(SceneOptions(shadows=False), crystal_diameter=4))
    ids = [p.id for p in small.passes]
    assert "mask:brooch/crystal" not in ids and "blur:brooch/crystal" not in ids
    assert "blur:brooch/metal" in ids
    layer = small.passes[-1].params["layers"][1]
    assert layer == {"colour": "rt.colour:brooch/crystal", "mask": None, "branch": "brooch"}
    assert "no_video_edge" in rules(small)
    big = build_passgraph(brooch_scene(SceneOptions(shadows=False)))
    assert "blur:brooch/crystal" in [p.id for p in big.passes]


def test_blur_kept_for_the_shadow_of_an_inner_part():
    g = build_passgraph(brooch_scene(crystal_diameter=4))  # shadows on
    assert "blur:brooch/crystal" in [p.id for p in g.passes]
    assert g.passes[-1].params["layers"][1]["mask"] is None  # no soft edge against metal


def test_unused_resources_are_not_written():
    g = build_passgraph(brooch_scene())
    ids = [r.id for r in g.resources]
    assert len(ids) == len(set(ids))
    used = {i.resource for p in g.passes for i in p.inputs} | {p.output for p in g.passes}
    assert set(ids) <= used
    assert "env.shot.y-" not in ids  # y- is all live video
    assert any(e.rule == "unused_resources" and "env.shot.y-" in e.subjects for e in g.log)
    half = build_passgraph(brooch_scene(SceneOptions(environment=Environment(live=(("y-", 0.5), ("y+", 0.5))))))
    assert "env.shot.y-" in [r.id for r in half.resources]


# --- branches -------------------------------------------------------------------------------
def test_one_branch_per_jewel_and_one_composition():
    def moved(jewel, x):
        return [
            Part(
                p.id.replace("brooch", jewel),
                jewel,
                p.role,
                p.material,
                Geometry(p.geometry.points + [x, 0, 0], convex=p.geometry.convex),
            )
            for p in brooch_scene().parts
        ]

    g = build_passgraph(Scene(moved("left", -80) + moved("right", 80)))
    assert [b.id for b in g.branches] == ["left", "right"]
    assert len(g.passes) == 1 + 2 * 6 + 1
    assert {p.branch for p in g.passes if p.kind == "colour"} == {"left", "right"}
    assert kinds(g).count("composite") == 1 and kinds(g).count("environment_cubemap") == 1
    for p in g.passes:  # no pass of one branch reads another branch
        for q in g.predecessors(p.id):
            assert g.pass_by_id(q).branch in (p.branch, "shared") or p.branch == "shared"


def test_impostor_reads_previous_frame():
    prisms = [
        Part(
            f"j/{n}",
            "j",
            "stone",
            CRYSTAL,
            Geometry([[x + sx, sy, sz] for sx in (-1, 1) for sy in (-4, 4) for sz in (-1, 1)], convex=True),
        )
        for n, x in (("a", -1.3), ("b", 1.3))
    ]
    g = build_passgraph(Scene(prisms, SceneOptions(cycle_rule="impostor")))
    a = g.pass_by_id("colour:j/a")
    assert PassInput("rt.colour:j/b", "background", "previous") in a.inputs
    assert g.resource_by_id("rt.colour:j/b").history
    merged = build_passgraph(Scene(prisms))
    assert [p.draws for p in merged.passes if p.kind == "colour"] == [("j/a", "j/b")]


# --- JSON -----------------------------------------------------------------------------------
def test_json_round_trip_and_determinism():
    g = build_passgraph(brooch_scene())
    text = to_json(g)
    assert from_json(text) == g
    assert to_json(from_json(text)) == text
    shuffled = brooch_scene()
    shuffled.parts.reverse()
    assert to_json(build_passgraph(shuffled)) == text
    assert "time" not in text.lower()


def test_pave_json_deterministic_across_input_order():
    scene = pave_band_scene(60)
    text = to_json(build_passgraph(scene))
    random.Random(3).shuffle(scene.parts)
    assert to_json(build_passgraph(scene)) == text


def test_json_matches_published_schema():
    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    for scene in (brooch_scene(), metal_only_scene(), enamel_scene(), pave_band_scene(30)):
        data = json.loads(to_json(build_passgraph(scene)))
        jsonschema.validate(data, schema, cls=jsonschema.Draft202012Validator)
        assert data["version"] == VERSION
        assert re.fullmatch(schema["properties"]["version"]["pattern"], VERSION)


def test_reader_takes_older_minor_versions_and_refuses_newer_ones():
    data = to_dict(build_passgraph(brooch_scene()))
    assert from_json(json.dumps(dict(data, version="1.0.0"))).version == "1.0.0"
    major, minor, _ = VERSION.split(".")
    newer = f"{major}.{int(minor) + 1}.0"
    with pytest.raises(JewelError) as info:
        from_json(json.dumps(dict(data, version=newer)))
    assert info.value.field == "version" and VERSION in info.value.expected


def test_json_topological_and_references():
    g = build_passgraph(pave_band_scene(40))
    written = set()
    res = {r.id: r for r in g.resources}
    nodes = {n.id for n in g.nodes}
    for p in g.passes:
        for i in p.inputs:
            if res[i.resource].source == "rendered" and i.frame == "current":
                assert i.resource in written
        assert set(p.draws) <= nodes
        written.update({p.output, p.depth})
    drawn = {n for p in g.passes for n in p.draws}
    assert drawn == nodes


def _broken(mutate):
    data = to_dict(build_passgraph(brooch_scene()))
    mutate(data)
    return json.dumps(data)


@pytest.mark.parametrize(
    "mutate, field, expected",
    [
        (
            lambda d: d["passes"][3]["inputs"].append(
                {"resource": "rt.colour:nowhere", "role": "background", "frame": "current"}
            ),
            "passes[3].inputs[2]",
            "dangling",
        ),
        (
            lambda d: d["passes"][1]["inputs"].append(
                {"resource": "rt.colour:brooch/crystal", "role": "background", "frame": "current"}
            ),
            "passes",
            "acyclic",
        ),
        (lambda d: d["passes"][4].update(id=d["passes"][2]["id"]), "passes[4].id", "no other"),
        (lambda d: d["resources"].append(dict(d["resources"][0])), "resources[", "no other"),
        (lambda d: d["passes"][1]["draws"].append("brooch/ghost"), "passes[1].draws[1]", "glTF node"),
        (lambda d: d["passes"].insert(1, d["passes"].pop(3)), "passes[1].inputs[1]", "topological"),
        (lambda d: d["passes"][0].pop("shader"), "passes[0]", "schema"),
        (lambda d: d.update(version="2.0.0"), "version", "schema"),
    ],
)
def test_malformed_graph_raises_clear_error(mutate, field, expected):
    with pytest.raises(JewelError) as info:
        from_json(_broken(mutate))
    assert info.value.field.startswith(field), str(info.value)
    assert expected in info.value.expected, str(info.value)


def test_cycle_error_names_the_passes():
    with pytest.raises(JewelError) as info:
        from_json(
            _broken(
                lambda d: d["passes"][1]["inputs"].append(
                    {"resource": "rt.colour:brooch/crystal", "role": "background", "frame": "current"}
                )
            )
        )
    assert set(info.value.value) == {"colour:brooch/metal", "colour:brooch/crystal"}


def test_not_json_raises_jewel_error():
    with pytest.raises(JewelError):
        from_json("{not json")


def test_validate_rejects_unused_resource():
    g = build_passgraph(brooch_scene())
    g.resources.append(dataclasses.replace(g.resources[0], id="rt.spare"))
    with pytest.raises(JewelError) as info:
        validate(g)
    assert "reads or writes" in info.value.expected


# --- log and XML ----------------------------------------------------------------------------
def test_export_log_lines():
    lines = export_log(build_passgraph(brooch_scene(SceneOptions(shadows=False), crystal_diameter=4)))
    assert any(line.startswith("no_video_edge: brooch/crystal") for line in lines)
    assert any(line.startswith("shadows_off") for line in lines)


def test_non_finite_number_is_named_by_its_path():
    g = build_passgraph(brooch_scene())
    g.passes[-1].params["bad"] = float("inf")
    with pytest.raises(JewelError, match="finite") as info:
        to_json(g)
    assert "bad" in info.value.field


def test_xml_writer_deterministic_and_complete():
    g = build_passgraph(brooch_scene())
    text = to_xml(g)
    assert text == to_xml(from_json(to_json(g)))
    root = ET.fromstring(text)
    steps = root.findall("./passes/pass")
    assert [s.get("id") for s in steps] == [p.id for p in g.passes]
    assert [s.get("step") for s in steps] == [str(i) for i in range(1, 9)]
    assert {e.get("id") for e in root.find("resources")} == {r.id for r in g.resources}
    crystal = steps[3]
    assert [d.get("node") for d in crystal.findall("draw")] == ["brooch/crystal"]
    assert crystal.find("shader").get("name") == "jm_colour_refractive_dispersive"
    assert root.find("./passes/pass[@id='composite']/output").get("target") == "screen"


# --- mutual occlusion and batching ------------------------------------------------------------
def test_mutual_occlusion_gets_depth_targets_only_where_needed():
    # Two opaque metal prisms side by side: each in front of the other for some directions.
    bars = [
        Part(
            f"j/{n}",
            "j",
            "metal",
            GOLD,
            Geometry([[x + sx, sy, sz] for sx in (-1, 1) for sy in (-4, 4) for sz in (-1, 1)], convex=True),
        )
        for n, x in (("a", -1.3), ("b", 1.3))
    ]
    g = build_passgraph(Scene(bars))
    assert [p.depth for p in g.passes if p.kind == "colour"] == ["rt.depth:j/a", "rt.depth:j/b"]
    assert {x.get("depth_group") for x in g.passes[-1].params["layers"]} == {0}
    assert "mutual_occlusion" in rules(g)
    brooch = build_passgraph(brooch_scene())
    assert all(p.depth == "" for p in brooch.passes)
    assert "mutual_occlusion" not in rules(brooch)


def test_batching_draws_independent_units_in_one_pass():
    stones = [
        Part(f"j/s{i}", "j", "stone", CRYSTAL, Geometry(round_stone_points((9.0 * i, 0, 0), 4.0), convex=True))
        for i in range(5)
    ]
    plain = build_passgraph(Scene(stones))
    assert kinds(plain).count("colour") == 5
    batched = build_passgraph(Scene(stones, SceneOptions(batch=True)))
    (colour,) = (p for p in batched.passes if p.kind == "colour")
    assert colour.draws == tuple(f"j/s{i}" for i in range(5))
    assert "batched" in rules(batched)
    # the brooch's crystal reads the metal: different levels, never batched
    assert len(build_passgraph(brooch_scene(SceneOptions(batch=True))).passes) == 8


def test_crystal_set_into_the_metal_keeps_eight_steps_with_depth():
    parts = brooch_scene().parts
    crystal = parts[1]
    sunk = Geometry(crystal.geometry.points - [0, 2.0, 0], convex=True)  # pavilion in the plate
    g = build_passgraph(Scene([parts[0], Part(crystal.id, "brooch", "stone", CRYSTAL, sunk)]))
    assert kinds(g) == ["environment_cubemap", "colour", "mask", "colour", "mask", "blur", "blur", "composite"]
    assert [p.depth for p in g.passes if p.kind == "colour"] == ["rt.depth:brooch/metal", "rt.depth:brooch/crystal"]
    assert "rt.colour:brooch/metal" in [i.resource for i in g.pass_by_id("colour:brooch/crystal").inputs]


def test_zero_blur_radius_uses_masks_unblurred():
    g = build_passgraph(brooch_scene(SceneOptions(blur_radius=0.0)))
    assert "blur" not in kinds(g) and len(g.passes) == 6
    assert [x["mask"] for x in g.passes[-1].params["layers"]] == ["rt.mask:brooch/metal", "rt.mask:brooch/crystal"]
    assert "blur_radius_zero" in rules(g)


def test_batching_is_automatic_beyond_the_sampler_budget():
    stones = [
        Part(f"j/s{i:02d}", "j", "stone", CRYSTAL, Geometry(round_stone_points((9.0 * i, 0, 0), 4.0), convex=True))
        for i in range(12)
    ]
    auto = build_passgraph(Scene(stones))  # 12 layers: 25 textures > 16
    assert kinds(auto).count("colour") == 1 and "sampler_budget" in rules(auto)
    forced_off = build_passgraph(Scene(stones, SceneOptions(batch=False)))
    assert kinds(forced_off).count("colour") == 12
    assert "sampler_budget_exceeded" in rules(forced_off)
    assert "sampler_budget" not in rules(build_passgraph(Scene(stones[:5])))
