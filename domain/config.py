# SPDX-License-Identifier: GPL-3.0-or-later
"""Jewel configurations: the file format, its validation and its JSON Schema.

A jewel is a tree of parts. Each part has a stable ``id``, a ``kind`` (stone, prong_head, shank,
pave, ...), an optional ``parent`` and placement, a material from the catalogues and the
parameters of its kind. The same configuration lives in a .blend (as properties on the jewel's
objects) and in a text file (JSON, or TOML for reading); ``parse`` and ``to_dict`` convert.

Validation is driven by the :class:`~.params.Param` tables of the cuts and mounts, and so is
:func:`json_schema`: one description of each field, one range, one message. Nothing is clamped:
a value out of range is refused with the file, the field and the accepted range named.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import JewelError
from .params import Param, validate_params
from .parts import KINDS

FORMAT = "jewel_mirror.jewel"
VERSION = 1
SCHEMA_ID = "https://jewel-mirror.invalid/schemas/jewel-1.schema.json"
ID_PATTERN = r"^[a-z][a-z0-9_]{0,47}$"
_ID = re.compile(ID_PATTERN)
NAME_PATTERN = r"^[a-z][a-z0-9_]{0,47}(--[a-z0-9_]+)*$"
"""A jewel's name: an id, or a sweep's product (``solitaire_ring--ruby--us7``)."""
_NAME = re.compile(NAME_PATTERN)

STONE_KINDS = ("stone",)
ROLE_OF_KIND = {name: k.role for name, k in KINDS.items()}
"""Role of each part kind's own mesh; row kinds also place stones, as instanced sub-parts."""
HOLDS_STONE = tuple(name for name, k in KINDS.items() if k.holds)
"""Settings built around one stone given by ``holds``."""
ROW_KINDS = tuple(name for name, k in KINDS.items() if k.row)
"""Kinds that place their own row or field of stones (``stone`` holds their cut and gem)."""
PLACEMENT = {
    "location": Param("location", 0.0, -200.0, 200.0, "mm", "offset from the parent's anchor"),
    "rotation": Param("rotation", 0.0, -360.0, 360.0, "deg", "XYZ Euler rotation"),
}


def kinds() -> tuple[str, ...]:
    return tuple(ROLE_OF_KIND)


def stone_params(cut: str | None = None) -> dict[str, Param]:
    """Size and material fields of a stone (``proportions`` is separate, per cut)."""
    from . import catalogue, cuts

    return {
        "cut": Param("cut", "round", choices=tuple(cuts.CUT_NAMES), description="cut of the stone"),
        "gem": Param(
            "gem",
            "diamond",
            choices=tuple(sorted(catalogue.stones())),
            description="stone material from the stone catalogue",
        ),
        "size_by": Param(
            "size_by",
            "width",
            choices=("width", "carat"),
            description="size the stone by its width or by a target carat weight",
        ),
        "width": Param(
            "width", 6.5, 0.5, 30.0, "mm", "girdle width (diameter of a round stone; length = width x ratio)"
        ),
        "carat": Param("carat", 1.0, 0.001, 500.0, "ct", "target carat weight when size_by is carat"),
    }


def kind_params(kind: str) -> dict[str, Param]:
    """Parameters of a part kind other than a stone (stones use :func:`stone_params`)."""
    return KINDS[kind].params()


@dataclass
class PartConfig:
    id: str
    kind: str
    parent: str | None = None
    at: str | None = None
    """Anchor of the parent to attach to (default: the parent's main anchor)."""
    location: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    metal: str | None = None
    """Metal of a metal part (default: the jewel's metal)."""
    holds: str | None = None
    """Id of the stone a setting is built around."""
    stone: dict[str, Any] = field(default_factory=dict)
    """Stone fields (cut, gem, size) of a stone part, or of the stones a row kind places."""
    proportions: dict[str, float] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    ring_size: dict[str, Any] | None = None
    """A shank's size as ``{"system": "us", "size": 6.5}``; sets ``params.inner_diameter``."""

    @property
    def role(self) -> str:
        return ROLE_OF_KIND[self.kind]


@dataclass
class JewelConfig:
    name: str
    metal: str
    parts: list[PartConfig]
    description: str = ""
    options: dict[str, Any] = field(default_factory=dict)
    sweep: list[Any] = field(default_factory=list)
    """Configurator axes (:mod:`.sweep`, which checks them), as read."""

    def part(self, part_id: str) -> PartConfig:
        for p in self.parts:
            if p.id == part_id:
                return p
        raise KeyError(part_id)

    def children(self, part_id: str) -> list[PartConfig]:
        return [p for p in self.parts if p.parent == part_id]

    def metal_of(self, part: PartConfig) -> str:
        return part.metal or self.metal


# --- reading ------------------------------------------------------------------------------
_TOP_FIELDS = {"$schema", "format", "version", "name", "metal", "description", "parts", "options", "sweep"}
_PART_FIELDS = {
    "id",
    "kind",
    "parent",
    "at",
    "location",
    "rotation",
    "metal",
    "holds",
    "stone",
    "proportions",
    "params",
    "ring_size",
    "label",
}


def parse(data: Any, file: str | None = None) -> JewelConfig:
    """Validate a configuration (as loaded from JSON/TOML) and return it with defaults filled."""
    try:
        return _parse(data)
    except JewelError as err:
        raise (err.in_file(file) if file else err) from None


def check_fields(raw: Any, allowed: set[str], where: str, what: str, fields: str) -> None:
    """``raw`` is an object (``what``) whose keys are all ``allowed`` (its ``fields``)."""
    if not isinstance(raw, dict):
        raise JewelError(where, raw, what)
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise JewelError(f"{where}.{unknown[0]}", raw[unknown[0]], f"one of the {fields} " + ", ".join(sorted(allowed)))


def _require(obj: dict, key: str, field_name: str, expected: str):
    if key not in obj:
        raise JewelError(field_name, None, expected + " (missing)")
    return obj[key]


def _parse(data: Any) -> JewelConfig:
    from . import catalogue

    if not isinstance(data, dict):
        raise JewelError("(document)", type(data).__name__, "a JSON object")
    unknown = sorted(set(data) - _TOP_FIELDS)
    if unknown:
        raise JewelError(unknown[0], data[unknown[0]], "one of the fields " + ", ".join(sorted(_TOP_FIELDS)))
    if _require(data, "format", "format", f"{FORMAT!r}") != FORMAT:
        raise JewelError("format", data["format"], f"{FORMAT!r}")
    if _require(data, "version", "version", f"{VERSION}") != VERSION:
        raise JewelError("version", data["version"], f"{VERSION} (the version this extension reads)")
    name = _require(data, "name", "name", "a jewel name")
    if not isinstance(name, str) or not _NAME.match(name) or len(name) > 63:
        raise JewelError("name", name, f"a name matching {ID_PATTERN}")
    metal = _require(data, "metal", "metal", "a metal key")
    catalogue.metal(metal, field="metal")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise JewelError("description", description, "a string")
    options = data.get("options", {})
    if not isinstance(options, dict):
        raise JewelError("options", options, "an object")
    raw_parts = _require(data, "parts", "parts", "a list of parts")
    if not isinstance(raw_parts, list) or not raw_parts:
        raise JewelError("parts", raw_parts, "a non-empty list of parts")
    parts = [_parse_part(p, f"parts[{i}]") for i, p in enumerate(raw_parts)]
    sweep = data.get("sweep", [])
    if not isinstance(sweep, list):
        raise JewelError("sweep", sweep, "a list of axes")
    cfg = JewelConfig(name, metal, parts, description, options, list(sweep))
    _check_references(cfg)
    return cfg


def _vector(value: Any, field_name: str, param: Param) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise JewelError(field_name, value, f"a list of 3 numbers, each {param.expected()}")
    return tuple(param.validate(v, f"{field_name}[{i}]") for i, v in enumerate(value))


def _parse_part(raw: Any, where: str) -> PartConfig:
    from . import catalogue, cuts

    check_fields(raw, _PART_FIELDS, where, "a part object", "part fields")
    part_id = _require(raw, "id", f"{where}.id", "a part id")
    if not isinstance(part_id, str) or not _ID.match(part_id):
        raise JewelError(f"{where}.id", part_id, f"an id matching {ID_PATTERN}")
    kind = _require(raw, "kind", f"{where}.kind", "a part kind")
    if kind not in ROLE_OF_KIND:
        raise JewelError(f"{where}.kind", kind, "one of " + ", ".join(ROLE_OF_KIND))
    for key in ("parent", "at", "holds"):
        value = raw.get(key)
        if value is not None and not isinstance(value, str):
            raise JewelError(f"{where}.{key}", value, "a part id string")
    part = PartConfig(part_id, kind, raw.get("parent"), raw.get("at"))
    part.location = _vector(raw.get("location", [0, 0, 0]), f"{where}.location", PLACEMENT["location"])
    part.rotation = _vector(raw.get("rotation", [0, 0, 0]), f"{where}.rotation", PLACEMENT["rotation"])
    if raw.get("metal") is not None:
        if kind == "stone":
            raise JewelError(f"{where}.metal", raw["metal"], "no metal on a stone (use stone.gem)")
        catalogue.metal(raw["metal"], field=f"{where}.metal")
        part.metal = raw["metal"]
    has_stone = kind in STONE_KINDS or kind in ROW_KINDS
    if has_stone:
        part.stone = validate_params(raw.get("stone"), stone_params(), f"{where}.stone")
        cut = part.stone["cut"]
        part.proportions = validate_params(raw.get("proportions"), cuts.cut_params(cut), f"{where}.proportions")
    else:
        for key in ("stone", "proportions"):
            if key in raw:
                raise JewelError(f"{where}.{key}", raw[key], f"no {key} on a {kind} part")
    if kind in HOLDS_STONE:
        part.holds = raw.get("holds")
    elif raw.get("holds") is not None:
        raise JewelError(f"{where}.holds", raw["holds"], f"no holds on a {kind} part")
    params = raw.get("params")
    if raw.get("ring_size") is not None:
        if kind != "shank":
            raise JewelError(f"{where}.ring_size", raw["ring_size"], "no ring_size on a " + kind)
        part.ring_size, diameter = _ring_size(raw["ring_size"], f"{where}.ring_size")
        if isinstance(params, dict) and "inner_diameter" in params:
            raise JewelError(
                f"{where}.params.inner_diameter",
                params["inner_diameter"],
                "no inner_diameter when ring_size is given (one size, not two)",
            )
        params = {**(params or {}), "inner_diameter": diameter}
    if kind != "stone":
        part.params = validate_params(params, kind_params(kind), f"{where}.params")
    elif params:
        raise JewelError(f"{where}.params", params, "no params on a stone (use proportions)")
    return part


def _ring_size(raw: Any, where: str) -> tuple[dict, float]:
    from . import ringsize

    if not isinstance(raw, dict) or set(raw) != {"system", "size"}:
        raise JewelError(where, raw, 'an object {"system": ..., "size": ...}, e.g. ' '{"system": "us", "size": 6.5}')
    try:
        system = ringsize.resolve_system(raw["system"])
        return {"system": system, "size": raw["size"]}, ringsize.inner_diameter(system, raw["size"])
    except JewelError as err:
        raise err.under(where) from None


def _check_references(cfg: JewelConfig) -> None:
    ids: dict[str, int] = {}
    for i, p in enumerate(cfg.parts):
        if p.id in ids:
            raise JewelError(f"parts[{i}].id", p.id, f"an id not used before (parts[{ids[p.id]}])")
        ids[p.id] = i
    for i, p in enumerate(cfg.parts):
        if p.parent is not None and p.parent not in ids:
            raise JewelError(f"parts[{i}].parent", p.parent, "the id of another part: " + ", ".join(ids))
        if p.parent == p.id:
            raise JewelError(f"parts[{i}].parent", p.parent, "a part other than itself")
        if p.kind in HOLDS_STONE:
            if p.holds is None:
                raise JewelError(f"parts[{i}].holds", None, "the id of the stone this setting holds")
            if p.holds not in ids or cfg.parts[ids[p.holds]].kind != "stone":
                stones = [q.id for q in cfg.parts if q.kind == "stone"]
                raise JewelError(f"parts[{i}].holds", p.holds, "the id of a stone part: " + ", ".join(stones))
    for i, p in enumerate(cfg.parts):
        allowed = KINDS[p.kind].parent_kinds
        if allowed and (p.parent is None or cfg.parts[ids[p.parent]].kind not in allowed):
            raise JewelError(
                f"parts[{i}].parent", p.parent, f"the id of a {' or '.join(allowed)} part (a {p.kind} needs one)"
            )
    holders: dict[str, str] = {}
    for i, p in enumerate(cfg.parts):
        if p.holds is not None:
            if p.holds in holders:
                raise JewelError(
                    f"parts[{i}].holds", p.holds, f"a stone no other setting holds ({holders[p.holds]} does)"
                )
            holders[p.holds] = p.id
    for i, p in enumerate(cfg.parts):
        if p.id in holders and p.parent not in (None, holders[p.id]):
            raise JewelError(
                f"parts[{i}].parent",
                p.parent,
                f"no parent, or its setting {holders[p.id]!r}: a held stone sits in " "its setting",
            )
    for i, p in enumerate(cfg.parts):  # parent chains end at a root
        seen, q = {p.id}, p
        while q.parent is not None:
            q = cfg.parts[ids[q.parent]]
            if q.id in seen:
                raise JewelError(f"parts[{i}].parent", p.parent, "a parent chain without a cycle")
            seen.add(q.id)


def read_text(text: str, suffix: str, file: str | None = None) -> Any:
    """Decode JSON or TOML text to plain data, syntax errors as :class:`JewelError`."""
    if suffix.lower() == ".toml":
        import tomllib

        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise JewelError("(syntax)", str(err), "valid TOML", file) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise JewelError("(syntax)", f"line {err.lineno} column {err.colno}", f"valid JSON ({err.msg})", file) from None


def load(path: str | os.PathLike) -> JewelConfig:
    """Read and validate a jewel file (``.json`` or ``.toml``)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise JewelError("(file)", str(path), f"a readable UTF-8 jewel file ({err})", str(path)) from None
    return parse(read_text(text, path.suffix, str(path)), str(path))


# --- writing ------------------------------------------------------------------------------
def to_dict(cfg: JewelConfig) -> dict[str, Any]:
    """Canonical plain-data form (defaults written out, so a file says everything)."""
    parts = []
    for p in cfg.parts:
        d: dict[str, Any] = {"id": p.id, "kind": p.kind}
        if p.parent is not None:
            d["parent"] = p.parent
        if p.at is not None:
            d["at"] = p.at
        if any(p.location):
            d["location"] = list(p.location)
        if any(p.rotation):
            d["rotation"] = list(p.rotation)
        if p.metal is not None:
            d["metal"] = p.metal
        if p.holds is not None:
            d["holds"] = p.holds
        if p.stone:
            d["stone"] = dict(p.stone)
        if p.proportions:
            d["proportions"] = dict(p.proportions)
        if p.ring_size is not None:
            d["ring_size"] = dict(p.ring_size)
        if p.params:
            d["params"] = {k: v for k, v in p.params.items() if not (p.ring_size is not None and k == "inner_diameter")}
        parts.append(d)
    out: dict[str, Any] = {"format": FORMAT, "version": VERSION, "name": cfg.name, "metal": cfg.metal}
    if cfg.description:
        out["description"] = cfg.description
    if cfg.options:
        out["options"] = dict(cfg.options)
    out["parts"] = parts
    if cfg.sweep:
        out["sweep"] = list(cfg.sweep)
    return out


def dumps(cfg: JewelConfig) -> str:
    return json.dumps(to_dict(cfg), indent=2) + "\n"


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, so a failure
    never leaves a half-written file over a good one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as fh:
            fh.write(data)
        publish(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Move a finished temporary file (from ``tempfile.mkstemp``) over ``path`` in one step,
    with the permissions a newly created file would have: mkstemp's 0600 would surprise
    whoever reads the file."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


def save(cfg: JewelConfig, path: str | os.PathLike) -> None:
    write_atomic(path, dumps(cfg))


# --- schema -------------------------------------------------------------------------------
def _params_schema(params: dict[str, Param]) -> dict:
    return {
        "type": "object",
        "additionalProperties": False,
        "properties": {name: p.json_schema() for name, p in params.items()},
    }


def _axis_schema(metals: list[str]) -> dict:
    """A sweep axis (:mod:`.sweep`)."""
    from . import catalogue, cuts

    def axis(kind: str, values: dict, part: str, **more) -> dict:
        props = {
            "axis": {"const": kind},
            "part": {"type": "string", "pattern": ID_PATTERN, "description": part},
            "values": {"type": "array", "minItems": 1, "items": values},
            **more,
        }
        changes = (
            "materials: the products differing in it are variants of one file"
            if kind in ("metal", "gem")
            else "geometry: each value a file of its own"
        )
        return {
            "if": {"properties": {"axis": {"const": kind}}, "required": ["axis"]},
            "then": {
                "description": changes,
                "properties": props,
                "required": ["axis", "values"] + ([] if kind == "metal" else ["part"]),
            },
        }

    return {
        "type": "object",
        "additionalProperties": False,
        "required": ["axis", "values"],
        "properties": {
            "axis": {"enum": ["metal", "gem", "size", "cut", "ring_size"]},
            "part": {"type": "string", "pattern": ID_PATTERN, "description": "the part it changes"},
            "values": {"type": "array", "minItems": 1},
            "system": {"type": "string", "description": "ring_size: the sizes' system"},
        },
        "allOf": [
            axis(
                "metal", {"enum": metals}, "a metal part (default: every part wearing the jewel's metal)", system=False
            ),
            axis("gem", {"enum": sorted(catalogue.stones())}, "a part with a stone", system=False),
            axis("size", {"type": "number"}, "a part with a stone: its size_by unit (carat or mm)", system=False),
            axis("cut", {"enum": list(cuts.CUT_NAMES)}, "a part with a stone", system=False),
            axis("ring_size", {"type": ["number", "string"]}, "a shank"),
        ],
    }


def json_schema() -> dict:
    """The published JSON Schema (draft 2020-12) of jewel files, generated from the Params."""
    from . import catalogue, cuts

    vector = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
    loc = dict(vector, items=PLACEMENT["location"].json_schema() | {"type": "number"})
    rot = dict(vector, items=PLACEMENT["rotation"].json_schema() | {"type": "number"})
    metals = sorted(catalogue.metals())
    ref = {"type": "string", "pattern": ID_PATTERN}
    part_props = {
        "id": ref | {"description": "stable id of the part, unique in the jewel"},
        "kind": {"enum": list(ROLE_OF_KIND)},
        "parent": ref | {"description": "id of the part this one is attached to"},
        "at": {"type": "string", "description": "anchor of the parent to attach to"},
        "location": loc,
        "rotation": rot,
        "metal": {"enum": metals},
        "holds": ref | {"description": "id of the stone this setting holds"},
        "stone": _params_schema(stone_params()),
        "proportions": {"type": "object"},
        "params": {"type": "object"},
        "label": {"type": "string"},
        "ring_size": {
            "type": "object",
            "additionalProperties": False,
            "required": ["system", "size"],
            "properties": {"system": {"type": "string"}, "size": {"type": ["number", "string"]}},
            "description": "ring size in a national system (iso, us, uk, swiss, jp, hk)",
        },
    }
    rules: list[dict] = []
    for kind in ROLE_OF_KIND:
        then: dict[str, Any] = {"properties": {}}
        if kind in STONE_KINDS or kind in ROW_KINDS:
            then["required"] = ["stone"] if kind in STONE_KINDS else []
        else:
            then["properties"]["stone"] = False
            then["properties"]["proportions"] = False
        if kind == "stone":
            then["properties"]["params"] = {"maxProperties": 0}
            then["properties"]["metal"] = False
        else:
            then["properties"]["params"] = _params_schema(kind_params(kind))
        if kind != "shank":
            then["properties"]["ring_size"] = False
        if kind in HOLDS_STONE:
            then.setdefault("required", []).append("holds")
        else:
            then["properties"]["holds"] = False
        rules.append({"if": {"properties": {"kind": {"const": kind}}, "required": ["kind"]}, "then": then})
    for cut in cuts.CUT_NAMES:
        rules.append(
            {
                "if": {
                    "properties": {"stone": {"properties": {"cut": {"const": cut}}, "required": ["cut"]}},
                    "required": ["stone"],
                },
                "then": {"properties": {"proportions": _params_schema(cuts.cut_params(cut))}},
            }
        )
    rules.append(
        {  # a stone without an explicit cut is a round
            "if": {"properties": {"stone": {"not": {"required": ["cut"]}}}, "required": ["stone"]},
            "then": {"properties": {"proportions": _params_schema(cuts.cut_params("round"))}},
        }
    )
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "Jewel Mirror jewel",
        "description": "A configurable jewel: a tree of parts (stones, settings, mounts) with "
        "their materials and parameters. Lengths in millimetres, angles in degrees.",
        "type": "object",
        "additionalProperties": False,
        "required": ["format", "version", "name", "metal", "parts"],
        "properties": {
            "$schema": {"type": "string"},
            "format": {"const": FORMAT},
            "version": {"const": VERSION},
            "name": {"type": "string", "pattern": NAME_PATTERN, "maxLength": 63},
            "metal": {"enum": metals},
            "description": {"type": "string"},
            "options": {"type": "object"},
            "parts": {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/part"}},
            "sweep": {
                "type": "array",
                "items": {"$ref": "#/$defs/axis"},
                "description": "configurator axes: every combination of their values is "
                "one product of the batch export (docs/batch.md)",
            },
        },
        "$defs": {
            "axis": _axis_schema(metals),
            "part": {
                "type": "object",
                "additionalProperties": False,
                "required": ["id", "kind"],
                "properties": part_props,
                "allOf": rules,
            },
        },
    }


def schema_text() -> str:
    return json.dumps(json_schema(), indent=2, sort_keys=False) + "\n"
