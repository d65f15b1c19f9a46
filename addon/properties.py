# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender properties of jewels, parts and materials, generated from the domain's Params.

The same :class:`~jewel_mirror.domain.params.Param` tables that validate configuration files
define these properties (type, default, hard range, description), so the panel, the file format
and the error messages never disagree. A change to any part property regenerates that part and
the parts that depend on it (see :mod:`.scene`).
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from ..domain.params import Param
from .values import OPTIONAL_SENTINEL, UPDATES, suspended_updates


def _on_part_change(self, context):
    if UPDATES["suspended"]:
        return
    obj = self.id_data
    if isinstance(obj, bpy.types.Object):
        from . import scene

        scene.on_part_changed(obj)


def _on_cut_change(self, context):
    """A new cut starts from that cut's ideal proportions."""
    if UPDATES["suspended"]:
        return
    from ..domain import cuts

    obj = self.id_data
    with suspended_updates():
        props = obj.jewel_part.proportions
        for name, value in cuts.default_proportions(self.cut).items():
            setattr(props, name, value)
    _on_part_change(self, context)


def _title(text: str) -> str:
    return text.replace("_", " ").title()


def prop_from_param(p: Param, update=_on_part_change):
    """The bpy property for one Param (hard limits = the Param's valid range; an optional
    parameter also takes 0, meaning "not set")."""
    desc = p.description + (f" [{p.unit}]" if p.unit else "")
    if p.optional:
        desc += " (0: not set)"
        p = Param(p.name, OPTIONAL_SENTINEL, OPTIONAL_SENTINEL, p.maximum, p.unit, p.description, p.choices, p.type)
    if p.kind == "enum":
        items = [(c, _title(c), "") for c in p.choices]
        return EnumProperty(name=_title(p.name), items=items, default=p.default, description=desc, update=update)
    if p.kind == "bool":
        return BoolProperty(name=_title(p.name), default=p.default, description=desc, update=update)
    limits = {}
    if p.minimum is not None:
        limits["min"] = p.minimum
    if p.maximum is not None:
        limits["max"] = p.maximum
    if p.kind == "int":
        return IntProperty(
            name=_title(p.name),
            default=p.default,
            description=desc,
            update=update,
            **{k: int(v) for k, v in limits.items()},
        )
    return FloatProperty(
        name=_title(p.name), default=float(p.default), description=desc, update=update, precision=3, **limits
    )


def make_group(class_name: str, params: dict[str, Param], overrides=None) -> type:
    overrides = overrides or {}
    annotations = {name: overrides.get(name) or prop_from_param(p) for name, p in params.items()}
    return type(class_name, (PropertyGroup,), {"__annotations__": annotations})


def proportion_union() -> dict[str, Param]:
    """All cut proportions: for each name the widest range over the cuts (each cut's own range
    is enforced when the stone is built, and reported on the part)."""
    from ..domain import cuts

    union: dict[str, Param] = {}
    for cut in cuts.CUT_NAMES:
        for name, p in cuts.cut_params(cut).items():
            q = union.get(name)
            if q is None:
                union[name] = Param(
                    name,
                    cuts.cut_params("round").get(name, p).default,
                    p.minimum,
                    p.maximum,
                    p.unit,
                    p.description,
                    p.choices,
                )
            elif p.kind in ("int", "float"):
                union[name] = Param(
                    name, q.default, min(q.minimum, p.minimum), max(q.maximum, p.maximum), q.unit, q.description
                )
    return union


def _ring_systems() -> tuple[str, ...]:
    from ..domain import ringsize

    return ringsize.SYSTEMS


def _metal_items(include_default: bool):
    from ..domain import catalogue

    items = [(k, m.name, f"{m.name}, {m.density:g} g/cm3") for k, m in sorted(catalogue.metals().items())]
    if include_default:
        items.insert(0, ("JEWEL", "Jewel's metal", "Use the metal chosen for the whole jewel"))
    return items


def build_classes() -> list[type]:
    """Create the PropertyGroup classes (at register time, from the Param tables)."""
    from ..domain import config

    stone_params = config.stone_params()
    stone_group = make_group(
        "JEWEL_PG_stone", stone_params, {"cut": prop_from_param(stone_params["cut"], _on_cut_change)}
    )
    proportions = make_group("JEWEL_PG_proportions", proportion_union())
    mount_groups = {
        kind: make_group(f"JEWEL_PG_{kind}", config.kind_params(kind)) for kind in config.kinds() if kind != "stone"
    }

    part_annotations = {
        "is_part": BoolProperty(default=False, options={"HIDDEN"}),
        "part_id": StringProperty(name="Id", description="Stable id of the part in the jewel"),
        "kind": EnumProperty(name="Kind", items=[(k, _title(k), "") for k in config.kinds()]),
        "metal": EnumProperty(name="Metal", items=_metal_items(True), update=_on_part_change),
        "parent_id": StringProperty(
            name="Parent", description="Id of the part this one is attached to", update=_on_part_change
        ),
        "holds": StringProperty(name="Holds", description="Id of the stone this setting holds", update=_on_part_change),
        "at": StringProperty(
            name="Anchor", description="Anchor of the parent part (empty: default)", update=_on_part_change
        ),
        "location": FloatVectorProperty(
            name="Offset", size=3, update=_on_part_change, description="Offset from the parent's anchor [mm]"
        ),
        "rotation": FloatVectorProperty(
            name="Rotation", size=3, update=_on_part_change, description="XYZ Euler rotation [deg]"
        ),
        "stone": PointerProperty(type=stone_group),
        "proportions": PointerProperty(type=proportions),
        "error": StringProperty(name="Error", description="Why the last regeneration failed"),
        "ring_system": EnumProperty(
            name="Ring Size",
            update=_on_part_change,
            description="Size a shank by a ring-size system instead of its inner diameter",
            items=[("NONE", "Inner Diameter", "Size by inner diameter in mm")]
            + [(s, s.upper() if len(s) <= 3 else s.title(), f"{s} ring size") for s in _ring_systems()],
        ),
        "ring_size": StringProperty(
            name="Size", update=_on_part_change, description="Ring size in the chosen system (e.g. 6.5, N, N1/2)"
        ),
        "instance_of": StringProperty(options={"HIDDEN"}, description="Part id whose instanced stone this object is"),
    }
    for kind, group in mount_groups.items():
        part_annotations[f"params_{kind}"] = PointerProperty(type=group)
    part = type("JEWEL_PG_part", (PropertyGroup,), {"__annotations__": part_annotations})

    jewel = type(
        "JEWEL_PG_jewel",
        (PropertyGroup,),
        {
            "__annotations__": {
                "is_jewel": BoolProperty(default=False, options={"HIDDEN"}),
                "metal": EnumProperty(
                    name="Metal",
                    items=_metal_items(False),
                    update=_on_part_change,
                    description="Metal of every metal part that does not choose its own",
                ),
                "description": StringProperty(name="Description"),
                "min_gap": FloatProperty(
                    name="Minimum Gap",
                    default=0.1,
                    min=0.0,
                    max=5.0,
                    description="Smallest allowed distance between stones [mm]",
                ),
                "report_json": StringProperty(options={"HIDDEN"}),
                "source_file": StringProperty(
                    name="Source", subtype="FILE_PATH", description="Configuration file this jewel was built from"
                ),
            }
        },
    )

    material = type(
        "JEWEL_PG_material",
        (PropertyGroup,),
        {
            "__annotations__": {
                "kind": EnumProperty(items=[("NONE", "None", ""), ("gem", "Gem", ""), ("metal", "Metal", "")]),
                "key": StringProperty(name="Catalogue Key"),
                "ior": FloatProperty(name="IOR", min=1.0, max=4.0, default=1.5),
                "abbe": FloatProperty(
                    name="Abbe Number",
                    min=0.0,
                    default=0.0,
                    description="Dispersion as an Abbe number (0: none); kept for export",
                ),
                "dispersion_bg": FloatProperty(
                    name="Dispersion B-G", min=0.0, default=0.0, description="n(430.8 nm) - n(686.7 nm)"
                ),
                "density": FloatProperty(name="Density", min=0.0, default=0.0, description="g/cm3"),
                "base_colour": FloatVectorProperty(name="Base Colour", subtype="COLOR", size=3, min=0, max=1),
                "edge_tint": FloatVectorProperty(name="Edge Tint", subtype="COLOR", size=3, min=0, max=1),
            }
        },
    )
    return [stone_group, proportions, *mount_groups.values(), part, jewel, material]


def attach(classes: list[type]) -> None:
    by_name = {c.__name__: c for c in classes}
    bpy.types.Object.jewel_part = PointerProperty(type=by_name["JEWEL_PG_part"])
    bpy.types.Object.jewel = PointerProperty(type=by_name["JEWEL_PG_jewel"])
    bpy.types.Material.jewel_material = PointerProperty(type=by_name["JEWEL_PG_material"])


def detach() -> None:
    for owner, name in (
        (bpy.types.Object, "jewel_part"),
        (bpy.types.Object, "jewel"),
        (bpy.types.Material, "jewel_material"),
    ):
        if hasattr(owner, name):
            delattr(owner, name)
