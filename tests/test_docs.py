# SPDX-License-Identifier: GPL-3.0-or-later
"""The format specifications in docs/ say what their schemas hold: every key, pass kind,
resource kind and shading a schema allows is named in its specification, and every shader the
runtime executes is specified."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("schema, spec", [("passgraph.schema.json", "passgraph.md"),
                                          ("anchors.schema.json", "anchors.md")])
def test_every_key_of_the_schema_is_specified(schema, spec):
    s = json.loads((ROOT / "schemas" / schema).read_text())
    doc = (ROOT / "docs" / spec).read_text()
    keys = [*s["properties"], *(s["$defs"].get("frame") or {}).get("properties", {})]
    missing = [k for k in keys if f"`{k}`" not in doc]
    assert not missing, f"{spec} does not specify {missing}"


def test_every_extra_of_the_export_is_specified():
    s = json.loads((ROOT / "schemas" / "export.schema.json").read_text())
    doc = (ROOT / "docs" / "export.md").read_text()
    keys = [k for part in ("root", "node", "material", "mesh") for k in s["$defs"][part]["properties"]]
    missing = [k for k in keys if f"`{k}`" not in doc]
    assert not missing, f"export.md does not specify {missing}"


def test_every_pass_kind_resource_kind_and_shader_is_specified():
    s = json.loads((ROOT / "schemas" / "passgraph.schema.json").read_text())
    doc = (ROOT / "docs" / "passgraph.md").read_text()
    props = s["properties"]
    kinds = props["passes"]["items"]["properties"]["kind"]["enum"]
    resources = props["resources"]["items"]["properties"]["kind"]["enum"]
    shadings = props["nodes"]["items"]["properties"]["shading"]["enum"]
    for word in [*kinds, *resources, *shadings]:
        assert f"`{word}`" in doc, word
    # the runtime's own list of shaders (runtime/src/formats.js) is the specification's
    js = (ROOT / "runtime" / "src" / "formats.js").read_text()
    shaders = set(re.findall(r"'(jm_[a-z_]+)'", js[js.index("PASS_SHADERS"):js.index("RESERVED_KINDS")]))
    assert shaders and all(f"`{sh}`" in doc for sh in shaders), sorted(shaders)
    # and the Python writer's version is the one the specification describes
    from jewel_mirror.domain.passgraph import VERSION

    major, minor = VERSION.split(".")[:2]
    assert f"format {major}.{minor}" in doc
    assert f"PASSGRAPH_READER = [{major}, {minor}]" in js
