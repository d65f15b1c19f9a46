# SPDX-License-Identifier: GPL-3.0-or-later
"""Sweeps: a jewel file's configurator axes, every combination of their values one product.

A jewel file may declare ``sweep``, a list of axes::

    "sweep": [
      {"axis": "metal", "values": ["gold_18k_yellow", "gold_18k_rose", "platinum_950"]},
      {"axis": "gem", "part": "centre", "values": ["diamond", "ruby"]},
      {"axis": "ring_size", "part": "band", "values": [6, 7, 8]}
    ]

Axes (``part`` names the part the axis changes):

- ``metal``: a metal key; without ``part`` every metal part that has no metal of its own (the
  jewel's metal), with it that part's metal;
- ``gem``: a gem key for the stone of ``part`` (a stone, or the stones a pavé, channel, halo or
  scatter places);
- ``size``: the stone's size in its ``size_by`` unit (carat or width in mm);
- ``cut``: the stone's cut (its proportions start from the new cut's ideal ones);
- ``ring_size``: a shank's size in the system of its ``ring_size`` (``system`` may give
  another; default ``us``).

Each combination is one *product*, named after the jewel and its values in the order of the
axes: ``solitaire_ring--gold_18k_rose--ruby--us7``. ``metal`` and ``gem`` change materials
only: the products that differ only in them are one *file* (named after the geometry values
alone, ``solitaire_ring--us7``), each of them one of its ``KHR_materials_variants`` (named
after its material values, ``gold_18k_rose--ruby``). ``size``, ``cut`` and ``ring_size``
change the geometry: their combinations are separate files. Every derived design is validated
as a jewel file of its own, so a value out of a field's range is refused naming the axis.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, field
from typing import Any

from . import config
from .errors import JewelError

MATERIAL_AXES = ("metal", "gem")
GEOMETRY_AXES = ("size", "cut", "ring_size")
AXES = MATERIAL_AXES + GEOMETRY_AXES
MAX_PRODUCTS = 1000
"""The most products one batch exports without being told ``--yes``."""
NAME_LENGTH = 63
"""The longest product or file name (Blender's limit on an object's name)."""
_AXIS_FIELDS = {"axis", "part", "values", "system"}


@dataclass
class Product:
    name: str
    """``JEWEL--VALUE--VALUE...`` (axes in their order)."""
    file: str
    """The name of the file that holds it (the jewel and its geometry values)."""
    variant: str
    """Its material variant in that file (its material values), ``""`` when there is none."""
    values: dict[str, Any]
    """Axis label (``metal``, ``gem:centre``, ...) -> value."""


@dataclass
class SweepFile:
    """One file of a sweep: a design (its geometry values applied) and its material variants."""

    name: str
    data: dict[str, Any]
    """The jewel file's document for this design (named ``name``, without ``sweep``)."""
    variants: dict[str, Any] | None
    """``options.variants`` for the export: the file's own and one per material combination."""
    products: list[Product] = field(default_factory=list)


def _slug(value: Any) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return "".join(c if c.isalnum() else "_" for c in text.lower())


def _label(axis: dict) -> str:
    return axis["axis"] + (f":{axis['part']}" if axis.get("part") else "")


def axes(cfg: config.JewelConfig) -> list[dict]:
    """The jewel's sweep axes, checked against the jewel and the catalogues (a
    :class:`JewelError` names the axis's field)."""
    from . import catalogue, cuts, ringsize

    raw = cfg.sweep
    if not raw:
        return []
    out, seen = [], {}
    ids = {p.id: p for p in cfg.parts}
    for i, axis in enumerate(raw):
        where = f"sweep[{i}]"
        config.check_fields(
            axis, _AXIS_FIELDS, where, 'an axis object {"axis": ..., ' '"values": [...]}', "axis fields"
        )
        kind = axis.get("axis")
        if kind not in AXES:
            raise JewelError(f"{where}.axis", kind, "one of " + ", ".join(AXES))
        values = axis.get("values")
        if not isinstance(values, list) or not values:
            raise JewelError(f"{where}.values", values, "a non-empty list of values")
        part_id = axis.get("part")
        part = None
        if part_id is not None or kind != "metal":
            if part_id not in ids:
                raise JewelError(f"{where}.part", part_id, f"the id of a part of {cfg.name}: " + ", ".join(ids))
            part = ids[part_id]
        if kind == "metal" and part is not None and part.role != "metal":
            raise JewelError(f"{where}.part", part_id, "the id of a metal part")
        if kind in ("gem", "size", "cut") and not part.stone:
            raise JewelError(
                f"{where}.part", part_id, "the id of a part with a stone " "(a stone, pave, channel, halo or scatter)"
            )
        if kind == "ring_size" and part.kind != "shank":
            raise JewelError(f"{where}.part", part_id, "the id of a shank")
        system = axis.get("system")
        if system is not None and kind != "ring_size":
            raise JewelError(f"{where}.system", system, "no system on a " + kind + " axis")
        if kind == "ring_size":
            system = system or (part.ring_size or {}).get("system", "us")
            try:
                system = ringsize.resolve_system(system)
            except JewelError as err:
                raise err.under(where) from None
        for k, v in enumerate(values):
            vwhere = f"{where}.values[{k}]"
            if kind == "metal":
                catalogue.metal(v, field=vwhere)
            elif kind == "gem":
                catalogue.stone(v, field=vwhere)
            elif kind == "cut" and v not in cuts.CUT_NAMES:
                raise JewelError(vwhere, v, "one of the cuts " + ", ".join(cuts.CUT_NAMES))
            elif kind == "size" and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise JewelError(vwhere, v, "a number (the stone's " + part.stone["size_by"] + ")")
            elif kind == "ring_size":
                try:
                    ringsize.inner_diameter(system, v)
                except JewelError as err:
                    raise JewelError(vwhere, v, err.expected) from None
        slugs = [_slug(_value_name(kind, v, part, system)) for v in values]
        if len(set(slugs)) != len(slugs):
            dup = next(v for v, s in zip(values, slugs) if slugs.count(s) > 1)
            raise JewelError(f"{where}.values", dup, "values that differ (each once)")
        label = _label({"axis": kind, "part": part_id})
        if label in seen:
            raise JewelError(
                f"{where}.axis",
                kind,
                f"an axis not declared before ({seen[label]} " f"sweeps the same {'part' if part_id else 'metal'})",
            )
        seen[label] = where
        out.append(
            {"axis": kind, "part": part_id, "values": list(values), "system": system, "slugs": slugs, "label": label}
        )
    return out


def _value_name(kind: str, value: Any, part, system: str | None) -> str:
    if kind == "size":
        return f"{value:g}ct" if part.stone["size_by"] == "carat" else f"{value:g}mm"
    if kind == "ring_size":
        return f"{system}{value:g}" if isinstance(value, (int, float)) else f"{system}{value}"
    return str(value)


def count(cfg: config.JewelConfig) -> int:
    """How many products the jewel's sweep makes (1 without a sweep)."""
    n = 1
    for axis in axes(cfg):
        n *= len(axis["values"])
    return n


def _apply(data: dict, axis: dict, value: Any) -> None:
    """Apply a geometry value to a jewel document in place."""
    part = next(p for p in data["parts"] if p["id"] == axis["part"])
    if axis["axis"] == "ring_size":
        part["ring_size"] = {"system": axis["system"], "size": value}
        part.get("params", {}).pop("inner_diameter", None)
    elif axis["axis"] == "cut":
        part["stone"] = {**part.get("stone", {}), "cut": value}
        part.pop("proportions", None)
    else:  # size, in the stone's own unit
        stone = part.setdefault("stone", {})
        stone[stone.get("size_by", "width")] = value


def files(cfg: config.JewelConfig, data: dict, source: str | None = None) -> list[SweepFile]:
    """The files of the jewel's sweep (one, named after the jewel, without a sweep), their
    products in the order of the combinations. ``data``: the jewel file's document."""
    ax = axes(cfg)
    base = {k: v for k, v in data.items() if k != "sweep"}
    if not ax:
        return [
            SweepFile(
                cfg.name,
                base or config.to_dict(cfg),
                cfg.options.get("variants"),
                [Product(cfg.name, cfg.name, "", {})],
            )
        ]
    geometry = [a for a in ax if a["axis"] in GEOMETRY_AXES]
    material = [a for a in ax if a["axis"] in MATERIAL_AXES]
    by_file: dict[str, SweepFile] = {}
    for combo in itertools.product(*(range(len(a["values"])) for a in ax)):
        chosen = dict(zip((a["label"] for a in ax), combo))
        name = "--".join([cfg.name, *(a["slugs"][chosen[a["label"]]] for a in ax)])
        file = "--".join([cfg.name, *(a["slugs"][chosen[a["label"]]] for a in geometry)])
        variant = "--".join(a["slugs"][chosen[a["label"]]] for a in material)
        for what, text in (("product", name), ("file", file)):
            if len(text) > NAME_LENGTH:
                raise JewelError(
                    "sweep",
                    text,
                    f"{what} names of at most {NAME_LENGTH} " "characters (a shorter jewel name or fewer axes)",
                    source,
                )
        if file not in by_file:
            doc = copy.deepcopy(base)
            doc["name"] = file
            for a in geometry:
                _apply(doc, a, a["values"][chosen[a["label"]]])
            try:
                derived = config.parse(doc)
            except JewelError as err:
                label = ", ".join(f"{a['label']}={a['values'][chosen[a['label']]]}" for a in geometry)
                raise JewelError(f"sweep ({label}): {err.field}", err.value, err.expected, source) from None
            own = dict(derived.options.get("variants") or {})
            by_file[file] = SweepFile(file, doc, own if own or material else None)
        sf = by_file[file]
        if variant and variant not in sf.variants:
            sf.variants[variant] = _variant(cfg, material, chosen)
        sf.products.append(Product(name, file, variant, {a["label"]: a["values"][chosen[a["label"]]] for a in ax}))
    return list(by_file.values())


def load(path) -> tuple[config.JewelConfig, list[SweepFile]]:
    """Read a jewel file and its sweep's files (:func:`files`), every error naming the file."""
    from pathlib import Path

    cfg = config.load(path)
    if not cfg.sweep:
        return cfg, files(cfg, {}, str(path))
    data = config.read_text(Path(path).read_text(encoding="utf-8"), Path(path).suffix, str(path))
    try:
        return cfg, files(cfg, data, str(path))
    except JewelError as err:
        raise err.in_file(str(path)) from None


def _variant(cfg: config.JewelConfig, material: list[dict], chosen: dict) -> dict:
    """A material combination as an ``options.variants`` entry (per part, so that the jewel's
    metal reaches only the parts that wear it)."""
    parts: dict[str, str] = {}
    for a in sorted(material, key=lambda a: a["part"] is not None):  # a part's own axis wins
        value = a["values"][chosen[a["label"]]]
        if a["part"]:
            parts[a["part"]] = value
        else:
            parts.update({p.id: value for p in cfg.parts if p.role == "metal" and p.metal is None})
    return {"parts": parts}
