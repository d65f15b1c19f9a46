# SPDX-License-Identifier: GPL-3.0-or-later
"""Jewel files: the examples validate (by our reader and by the real jsonschema), the published
schema is the generated one, and bad files get one clear message naming file and field."""

import copy
import json
from pathlib import Path

import jsonschema
import pytest

from jewel_mirror.domain import config
from jewel_mirror.domain.errors import JewelError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.json"))
SCHEMA_FILE = ROOT / "schemas" / "jewel.schema.json"


def load(name: str) -> dict:
    return json.loads((ROOT / "examples" / f"{name}.json").read_text())


def test_the_six_examples_exist():
    names = {p.stem for p in EXAMPLES}
    assert {"solitaire_ring", "halo_pendant", "pave_band", "stud_earrings", "signet_ring"} <= names
    assert any("brooch" in n for n in names)


def test_published_schema_is_the_generated_one():
    assert SCHEMA_FILE.read_text() == config.schema_text(), "schemas/jewel.schema.json is stale: run `make schema`"
    jsonschema.Draft202012Validator.check_schema(json.loads(SCHEMA_FILE.read_text()))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_examples_validate_with_our_reader_and_jsonschema(path):
    cfg = config.load(path)
    assert cfg.name == path.stem
    data = json.loads(path.read_text())
    jsonschema.Draft202012Validator(config.json_schema()).validate(data)
    # the canonical form validates too and reads back to the same configuration
    canonical = config.to_dict(cfg)
    jsonschema.Draft202012Validator(config.json_schema()).validate(canonical)
    assert config.to_dict(config.parse(canonical)) == canonical


def test_toml_reads_like_json(tmp_path):
    toml = tmp_path / "ring.toml"
    toml.write_text("""
format = "jewel_mirror.jewel"
version = 1
name = "toml_ring"
metal = "gold_18k_rose"
[[parts]]
id = "band"
kind = "shank"
ring_size = { system = "swiss", size = 14 }
[parts.params]
width = 3.0
""")
    cfg = config.load(toml)
    assert cfg.part("band").params["width"] == 3.0
    assert cfg.part("band").params["inner_diameter"] == pytest.approx(54.0 / 3.141592653589793, rel=1e-3)


def _bad(mutate, name="solitaire_ring"):
    data = load(name)
    mutate(data)
    return data


BAD = {
    "unknown top-level field": (lambda d: d.update(colour="red"), "colour"),
    "wrong format": (lambda d: d.update(format="gltf"), "format"),
    "future version": (lambda d: d.update(version=2), "version"),
    "unknown metal": (lambda d: d.update(metal="unobtainium"), "metal"),
    "no parts": (lambda d: d.update(parts=[]), "parts"),
    "bad id": (lambda d: d["parts"][0].update(id="Band 1"), "parts[0].id"),
    "duplicate id": (lambda d: d["parts"][1].update(id="band"), "parts[1].id"),
    "unknown kind": (lambda d: d["parts"][0].update(kind="tiara"), "parts[0].kind"),
    "dangling parent": (lambda d: d["parts"][1].update(parent="nowhere"), "parts[1].parent"),
    "holds a metal part": (lambda d: d["parts"][1].update(holds="band"), "parts[1].holds"),
    "unknown param": (lambda d: d["parts"][1]["params"].update(spikes=3), "parts[1].params.spikes"),
    "prongs out of range": (lambda d: d["parts"][1]["params"].update(prongs=9), "parts[1].params.prongs"),
    "prongs not whole": (lambda d: d["parts"][1]["params"].update(prongs=4.5), "parts[1].params.prongs"),
    "string for a number": (lambda d: d["parts"][0]["params"].update(width="wide"), "parts[0].params.width"),
    "bool for a number": (lambda d: d["parts"][0]["params"].update(width=True), "parts[0].params.width"),
    "unknown cut": (lambda d: d["parts"][2]["stone"].update(cut="rose"), "parts[2].stone.cut"),
    "unknown gem": (lambda d: d["parts"][2]["stone"].update(gem="kryptonite"), "parts[2].stone.gem"),
    "pavilion too steep": (
        lambda d: d["parts"][2].update(proportions={"pavilion_angle": 75}),
        "parts[2].proportions.pavilion_angle",
    ),
    "foreign proportion": (
        lambda d: d["parts"][2].update(proportions={"crown_step": 5}),
        "parts[2].proportions.crown_step",
    ),
    "ring size off the chart": (
        lambda d: d["parts"][0].update(ring_size={"system": "us", "size": 40}),
        "parts[0].ring_size.size",
    ),
    "ring size and diameter": (
        lambda d: d["parts"][0]["params"].update(inner_diameter=17.0),
        "parts[0].params.inner_diameter",
    ),
    "location not a vector": (lambda d: d["parts"][0].update(location=[1, 2]), "parts[0].location"),
    "metal on a stone": (lambda d: d["parts"][2].update(metal="platinum"), "parts[2].metal"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_names_file_field_and_expectation(case, tmp_path):
    mutate, field = BAD[case]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_bad(mutate)))
    with pytest.raises(JewelError) as info:
        config.load(path)
    err = info.value
    assert err.field == field
    message = str(err)
    assert message.startswith(f"{path}: {field}: got ")
    assert "expected" in message
    # the real validator agrees that the schema-level violations are violations
    schema_level = case not in {
        "dangling parent",
        "duplicate id",
        "holds a metal part",
        "pavilion too steep",
        "ring size off the chart",
        "ring size and diameter",
        "unknown metal",
        "unknown gem",
    }
    if schema_level:
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.Draft202012Validator(config.json_schema()).validate(_bad(mutate))


def test_malformed_json_names_line_and_column(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"format": "jewel_mirror.jewel",\n "version": 1,,}')
    with pytest.raises(JewelError) as info:
        config.load(path)
    assert info.value.field == "(syntax)" and "line 2" in str(info.value)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(JewelError) as info:
        config.load(tmp_path / "nope.json")
    assert "nope.json" in str(info.value)


def test_parent_cycle_is_refused():
    data = load("solitaire_ring")
    data["parts"][0]["parent"] = "head"
    with pytest.raises(JewelError) as info:
        config.parse(data)
    assert info.value.field.endswith(".parent")


def test_save_is_atomic_and_round_trips(tmp_path):
    cfg = config.load(ROOT / "examples" / "pave_band.json")
    target = tmp_path / "pave.json"
    target.write_text("precious user data")
    config.save(cfg, target)
    assert config.load(target) == cfg
    assert not list(tmp_path.glob(".*tmp"))


def test_write_atomic_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "report.json"
    target.write_text("good")

    with pytest.raises(TypeError):
        config.write_atomic(target, 12345)  # not text: the write fails midway
    assert target.read_text() == "good"
    assert not list(tmp_path.glob(".*tmp"))


def test_nothing_is_clamped():
    data = load("solitaire_ring")
    data["parts"][2]["stone"].update(size_by="width", width=30.0)
    assert config.parse(copy.deepcopy(data)).part("centre").stone["width"] == 30.0
    data["parts"][2]["stone"]["width"] = 30.01
    with pytest.raises(JewelError):
        config.parse(data)
