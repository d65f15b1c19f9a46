# SPDX-License-Identifier: GPL-3.0-or-later
"""The export's mapping from a built jewel to what the decomposition and the files need, without
``bpy``: a built part's catalogue material (:func:`material_of`), the pass graph of a built jewel
as the mirror sees it (:func:`passgraph_of`, turned by :data:`WEAR`), and the jewel file's
``options.variants`` (:func:`parse_variants`; the format is in :mod:`.gltf`'s documentation and
``docs/export.md``). The Blender export (:mod:`.gltf`) and the mirror preview both use it."""

from __future__ import annotations

import math
import re

import numpy as np

from ..domain import catalogue
from ..domain.decomposition import Material, SceneOptions, scene_from_built
from ..domain.errors import JewelError
from ..domain.passgraph import PassGraph, build_passgraph

FORMATS = ("glb", "gltf")
EXPORT_FORMAT = "jewel_mirror.export"
EXPORT_VERSION = 1
VARIANT_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
DEFAULT_VARIANT = "default"
VARIANTS_PROPERTY = "jewel_variants"
METAL_ROUGHNESS = 0.08
_c, _s = math.cos(math.radians(-90.0)), math.sin(math.radians(-90.0))
WEAR = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, _c, -_s, 0.0], [0.0, _s, _c, 0.0], [0.0, 0.0, 0.0, 1.0]])
"""Model frame (front +Z) -> mirror frame (camera at +Y): Rx(-90 deg)."""


def material_of(built_part) -> Material:
    """What the decomposition needs of a built part's catalogue material."""
    if built_part.role == "stone":
        s = catalogue.stone(built_part.material)
        return Material(
            "gem",
            ior=s.ior,
            transmission=1.0,
            abbe=s.abbe,
            dispersion_bg=s.dispersion_bg,
            roughness=0.0,
            base_colour=tuple(map(float, s.colour)),
            name=s.key,
        )
    m = catalogue.metal(built_part.material)
    return Material(
        "metal",
        ior=1.5,
        metallic=1.0,
        roughness=METAL_ROUGHNESS,
        base_colour=tuple(map(float, m.base_colour)),
        name=m.key,
    )


def passgraph_of(built, options: SceneOptions | None = None) -> PassGraph:
    """Decompose a built jewel (as the mirror sees it, :data:`WEAR`) into its pass graph."""
    return build_passgraph(scene_from_built(built, material_of, options, to_mirror=WEAR))


def parse_variants(raw, cfg) -> list[tuple[str, dict[tuple[str, str], str]]]:
    """``options.variants`` (see the module doc) -> ``[(name, {(part id, role): catalogue
    key})]``, ``default`` first; role ``metal`` (the part's metal) or ``stone`` (a stone part's
    gem, or the gem of the stones a pave/channel/halo places). Every key is checked against
    the catalogue; a :class:`JewelError` names the field."""
    if raw is None or raw == {}:
        return []
    if not isinstance(raw, dict):
        raise JewelError("options.variants", raw, "an object of variant name -> variant")
    default: dict[tuple[str, str], str] = {}
    for p in cfg.parts:
        if p.role == "metal":
            default[(p.id, "metal")] = cfg.metal_of(p)
        gem = (p.stone or {}).get("gem")
        if gem:
            default[(p.id, "stone")] = gem
    out = [(DEFAULT_VARIANT, dict(default))]
    for name in sorted(raw):
        spec = raw[name]
        where = f"options.variants.{name}"
        if not isinstance(name, str) or not VARIANT_NAME.match(name) or name == DEFAULT_VARIANT:
            raise JewelError(
                "options.variants", name, f"variant names matching {VARIANT_NAME.pattern}, not {DEFAULT_VARIANT!r}"
            )
        if not isinstance(spec, dict) or not spec:
            raise JewelError(where, spec, "an object with metal, stone and/or parts")
        unknown = sorted(set(spec) - {"metal", "stone", "parts"})
        if unknown:
            raise JewelError(f"{where}.{unknown[0]}", spec[unknown[0]], "one of metal, stone, parts")
        chosen = dict(default)
        if "metal" in spec:
            catalogue.metal(spec["metal"], field=f"{where}.metal")
            chosen.update({k: spec["metal"] for k in default if k[1] == "metal"})
        if "stone" in spec:
            catalogue.stone(spec["stone"], field=f"{where}.stone")
            chosen.update({k: spec["stone"] for k in default if k[1] == "stone"})
        per_part = spec.get("parts", {})
        if not isinstance(per_part, dict):
            raise JewelError(f"{where}.parts", per_part, "an object of part id -> material key")
        for pid, key in sorted(per_part.items()):
            role = "metal" if key in catalogue.metals() else "stone" if key in catalogue.stones() else None
            if role is None:
                raise JewelError(f"{where}.parts.{pid}", key, "a catalogue metal or gem key")
            if (pid, role) not in default:
                raise JewelError(f"{where}.parts", pid, f"the id of a part with a {role}")
            chosen[(pid, role)] = key
        out.append((name, chosen))
    return out


def _stone_key(part) -> str | None:
    return (part.stone or {}).get("gem")
