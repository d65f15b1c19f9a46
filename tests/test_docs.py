# SPDX-License-Identifier: GPL-3.0-or-later
"""The format specifications in docs/ say what their schemas hold: every key, pass kind,
resource kind and shading a schema allows is named in its specification, and every shader the
runtime executes is specified."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "schema, spec", [("passgraph.schema.json", "passgraph.md"), ("anchors.schema.json", "anchors.md")]
)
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
    shaders = set(re.findall(r"'(jm_[a-z_]+)'", js[js.index("PASS_SHADERS") : js.index("RESERVED_KINDS")]))
    assert shaders and all(f"`{sh}`" in doc for sh in shaders), sorted(shaders)
    # and the Python writer's version is the one the specification describes
    from jewel_mirror.domain.passgraph import VERSION

    major, minor = VERSION.split(".")[:2]
    assert f"format {major}.{minor}" in doc
    assert f"PASSGRAPH_READER = [{major}, {minor}]" in js


def _schema_keys(node, out: set) -> set:
    """Every property name anywhere in a JSON schema."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "properties" and isinstance(value, dict):
                out.update(value)
            _schema_keys(value, out)
    elif isinstance(node, list):
        for value in node:
            _schema_keys(value, out)
    return out


def test_the_jewel_file_page_names_every_key_of_its_schema():
    schema = json.loads((ROOT / "schemas" / "jewel.schema.json").read_text())
    doc = (ROOT / "docs" / "jewel-file.md").read_text()
    keys = _schema_keys(schema, set())
    assert {"parts", "kind", "prongs", "pavilion_angle", "ring_size"} <= keys
    missing = sorted(k for k in keys if f"`{k}`" not in doc)
    assert not missing, f"jewel-file.md does not specify {missing}"
    kinds = schema["$defs"]["part"]["properties"]["kind"]["enum"]
    assert all(f"`{k}`" in doc for k in kinds)


def test_the_jewel_file_page_generated_part_is_the_schema():
    """Its tables of parameters and proportions are what tools/jewel_file_doc.py makes of the
    schema now (run it to rewrite them)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("jewel_file_doc", ROOT / "tools" / "jewel_file_doc.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    schema = json.loads((ROOT / "schemas" / "jewel.schema.json").read_text())
    page = (ROOT / "docs" / "jewel-file.md").read_text()
    assert tool.generated(page) == tool.render(schema)
    changed = json.loads(json.dumps(schema))
    changed["$defs"]["part"]["allOf"][1]["then"]["properties"]["params"]["properties"]["prongs"]["maximum"] = 9
    assert tool.render(changed) != tool.render(schema)


def test_the_capture_page_names_every_key_a_capture_has(tmp_path):
    """Every key the loader reads (turntable/capture.py) and every key of a capture folder the
    synthetic turntable writes is named on docs/capture.md."""
    from jewel_mirror.turntable import capture, synthetic

    doc = (ROOT / "docs" / "capture.md").read_text()
    source = (ROOT / "turntable" / "capture.py").read_text()
    read = set(re.findall(r"""m(?:\.get\(|\[)"(\w+)"|"(\w+)" in m\b""", source))
    read = {a or b for a, b in read}
    assert {"views", "background", "intrinsics", "tilted"} <= read
    v, f = synthetic.gem_mesh()
    folder = synthetic.write_capture(
        tmp_path / "cap", v, f, [-20.0, 0.0, 20.0], size=32, heldout=[10.0], tilted=[(0.0, 45.0)]
    )
    synthetic.board_images(np.array([[40.0, 0, 16], [0, 40.0, 16], [0, 0, 1]]), 32, folder)
    manifest = json.loads((folder / capture.MANIFEST).read_text())
    assert capture.load(folder).angles.tolist() == [-20.0, 0.0, 20.0]
    written = _keys_of(manifest, set()) - {"0", "1"}
    missing = sorted(k for k in read | written if f"`{k}`" not in doc)
    assert not missing, f"capture.md does not specify {missing}"


def _keys_of(value, out: set) -> set:
    if isinstance(value, dict):
        for key, v in value.items():
            out.add(key)
            _keys_of(v, out)
    elif isinstance(value, list):
        for v in value:
            _keys_of(v, out)
    return out


def test_the_brooch_example_is_what_the_writer_writes():
    """docs/passgraph.md's worked example lists the brooch's passes as build_passgraph writes
    them: ids, kinds, shaders, inputs and outputs, in order."""
    from jewel_mirror.domain.decomposition import brooch_scene
    from jewel_mirror.domain.passgraph import build_passgraph, to_json

    doc = (ROOT / "docs" / "passgraph.md").read_text()
    table = doc[doc.index("<!-- brooch:start -->") : doc.index("<!-- brooch:end -->")]
    graph = json.loads(to_json(build_passgraph(brooch_scene())))
    rows = []
    for p in graph["passes"]:
        inputs = ", ".join(f"{i['role']}: `{i['resource']}`" for i in p["inputs"])
        rows.append(f"| `{p['id']}` | `{p['kind']}` | `{p['shader']}` | {inputs} | `{p['output']}` |")
    assert [line for line in table.splitlines() if line.startswith("| `")] == rows


def test_every_input_role_the_writer_uses_is_specified():
    from jewel_mirror.domain.decomposition import brooch_scene, pave_band_scene
    from jewel_mirror.domain.passgraph import build_passgraph

    doc = (ROOT / "docs" / "passgraph.md").read_text()
    roles = {
        i.role.split(":")[0] + (":FACE" if ":" in i.role else "")
        for scene in (brooch_scene(), pave_band_scene(30))
        for p in build_passgraph(scene).passes
        for i in p.inputs
    }
    source = (ROOT / "domain" / "passgraph.py").read_text() + (ROOT / "turntable" / "export.py").read_text()
    roles |= set(re.findall(r'PassInput\([^()]*(?:\([^()]*\))?[^()]*, "(\w+)"', source))
    assert {"environment", "background", "coverage", "views"} <= roles
    missing = sorted(r for r in roles if f"`{r}`" not in doc)
    assert not missing, f"passgraph.md does not specify the input roles {missing}"


def test_the_architecture_page_names_every_layer_and_folder():
    from test_imports import LAYERS

    doc = (ROOT / "docs" / "architecture.md").read_text()
    folders = sorted(p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file())
    assert {"domain", "addon", "tracking", "turntable"} <= set(folders)
    missing = [f for f in folders if f"`{f}/`" not in doc]
    assert not missing, f"architecture.md does not place {missing}"
    for title, prefixes in LAYERS.items():
        assert title in doc, title
        for prefix in prefixes:
            if prefix and "." not in prefix:
                assert prefix in doc, prefix
