# SPDX-License-Identifier: GPL-3.0-or-later
"""The generated part of docs/jewel-file.md: every part kind's parameters and every cut's
proportions, as the jewel schema (schemas/jewel.schema.json) holds them.

    .venv/bin/python tools/jewel_file_doc.py          # rewrite the generated section
    .venv/bin/python tools/jewel_file_doc.py --check  # exit 1 when it differs (tests/test_docs.py)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "schemas" / "jewel.schema.json"
PAGE = ROOT / "docs" / "jewel-file.md"
START, END = "<!-- generated:start (tools/jewel_file_doc.py) -->", "<!-- generated:end -->"


def _value(p: dict) -> str:
    if "enum" in p:
        return ", ".join(f"`{v}`" for v in p["enum"])
    lo, hi = p.get("minimum"), p.get("maximum")
    types = p.get("type", "")
    types = types if isinstance(types, list) else [types]
    kind = " or ".join({"boolean": "true / false"}.get(t, t) for t in types if t != "null")
    text = f"{kind} in [{lo:g}, {hi:g}]" if lo is not None and hi is not None else kind
    return text + (" or null" if "null" in types else "")


def _table(props: dict) -> list[str]:
    lines = ["| key | default | value | meaning |", "|---|---|---|---|"]
    for name, p in props.items():
        default = p.get("default")
        default = "" if default is None and "default" not in p else f"`{json.dumps(default)}`"
        text = p.get("description", "").replace("|", "/")
        lines.append(f"| `{name}` | {default} | {_value(p)} | {text} |")
    return lines


def render(schema: dict) -> str:
    """The generated section, from the schema alone."""
    part = schema["$defs"]["part"]
    lines = ["### Parameters of each part kind (`params`)", ""]
    cuts: dict[str, list[str]] = {}
    tables: dict[str, dict] = {}
    for rule in part["allOf"]:
        cond = rule["if"]["properties"]
        then = rule["then"].get("properties", {})
        if "kind" in cond:
            kind = cond["kind"]["const"]
            params = then.get("params", {})
            props = params.get("properties", {}) if isinstance(params, dict) else {}
            if not props:
                lines += [f"**`{kind}`**: no `params`.", ""]
                continue
            lines += [f"**`{kind}`**", "", *_table(props), ""]
        else:
            stone = cond["stone"]
            cut = stone["properties"]["cut"]["const"] if "properties" in stone else "(no cut given: round)"
            props = then["proportions"]["properties"]
            key = json.dumps(props, sort_keys=True)
            tables[key] = props
            cuts.setdefault(key, []).append(cut)
    lines += ["### Sweep axes (`sweep`)", "", "| `axis` | `part` | `values` (each) | changes |", "|---|---|---|---|"]
    for rule in schema["$defs"]["axis"]["allOf"]:
        then = rule["then"]
        items = then["properties"]["values"]["items"]
        value = (
            f"a key of {len(items['enum'])}: " + ", ".join(f"`{v}`" for v in items["enum"])
            if "enum" in items
            else _value(items)
        )
        part = then["properties"]["part"]["description"] + ("" if "part" in then["required"] else " (optional)")
        lines.append(
            f"| `{rule['if']['properties']['axis']['const']}` | {part} | {value} " f"| {then['description']} |"
        )
    lines += ["", "### Proportions of each cut (`proportions`)", ""]
    for key, names in cuts.items():
        lines += [
            f"**{', '.join(f'`{c}`' if not c.startswith('(') else c for c in names)}**",
            "",
            *_table(tables[key]),
            "",
        ]
    return "\n".join(lines).rstrip() + "\n"


def generated(text: str) -> str:
    return text[text.index(START) + len(START) : text.index(END)].strip("\n") + "\n"


def main(argv: list[str]) -> int:
    want = render(json.loads(SCHEMA.read_text(encoding="utf-8")))
    text = PAGE.read_text(encoding="utf-8")
    if "--check" in argv:
        return 0 if generated(text) == want else 1
    a, b = text.index(START) + len(START), text.index(END)
    PAGE.write_text(text[:a] + "\n" + want + text[b:], encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
