# SPDX-License-Identifier: GPL-3.0-or-later
"""From a jewel configuration to built parts: meshes in local frames, world matrices, roles.

Geometry first (stones, then the settings around them, then mounts), placement second (top-down
through the part tree), so a part's mesh never depends on where it is. Identical stones are one
mesh with many instance matrices (a 1000-stone pave is one stone mesh and 1000 matrices).

A :class:`BuildCache` keeps each part's geometry with a signature of everything it was built
from (its kind and parameters, its stone, the held stone, the parent's signature where the kind
reads its parent): :func:`build` rebuilds a part exactly when its signature changed and says
which parts it rebuilt. This is what makes a single property edit in Blender cheap, and it
cannot go stale: nothing but the inputs decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config import JewelConfig, PartConfig
from .errors import JewelError
from .mesh import Mesh
from .parts import KINDS, Context, Geometry, translation

EMBED_MM = 0.3
"""How far a setting sinks into the part it sits on, so that the metal parts fuse."""


@dataclass
class BuiltPart:
    id: str
    """Unique: the config part id, or ``<id>.stones`` for the stones a row kind places."""
    source: str
    """Id of the config part it comes from."""
    kind: str
    role: str
    material: str
    mesh: Mesh
    matrix: np.ndarray
    """4x4 world matrix of the part's frame, millimetres."""
    parent: str | None = None
    instances: np.ndarray | None = None
    """(N, 4, 4) placements of ``mesh`` in the part's frame, or None for a single mesh."""
    stone: object | None = None
    """The :class:`~.cuts.Stone` of a stone part."""
    setting: str | None = None
    """Id of the setting holding this stone."""
    anchors: dict[str, np.ndarray] = field(default_factory=dict)

    def world_matrices(self) -> np.ndarray:
        if self.instances is None:
            return self.matrix[None]
        return self.matrix[None] @ self.instances


@dataclass
class BuiltJewel:
    config: JewelConfig
    parts: list[BuiltPart]
    min_gap: float = 0.1
    rebuilt: set[str] = field(default_factory=set)
    """Ids of the config parts whose geometry this build made anew (the rest came from the
    cache)."""

    def part(self, part_id: str) -> BuiltPart:
        for p in self.parts:
            if p.id == part_id:
                return p
        raise KeyError(part_id)


@dataclass
class BuildCache:
    """Geometry of parts by id with the signature of the inputs they were built from, and
    stones by (cut, width, proportions)."""

    geometry: dict[str, tuple[str, Geometry]] = field(default_factory=dict)
    stones: dict[tuple, object] = field(default_factory=dict)


def euler_matrix(degrees) -> np.ndarray:
    """4x4 rotation of XYZ Euler angles in degrees (Blender's default order)."""
    x, y, z = (math.radians(a) for a in degrees)
    cx, sx, cy, sy, cz, sz = math.cos(x), math.sin(x), math.cos(y), math.sin(y), math.cos(z), math.sin(z)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx
    return m


# --- geometry -----------------------------------------------------------------------------
def stone_for(part: PartConfig, where: str, cache: BuildCache | None = None):
    """The :class:`~.cuts.Stone` a stone or row part describes (sized by width or carat)."""
    from . import catalogue, cuts

    s = part.stone
    width = s["width"]
    if s["size_by"] == "carat":
        density = catalogue.stone(s["gem"]).density
        width = cuts.width_for_carat(s["cut"], s["carat"], density, part.proportions, field=f"{where}.stone")
    key = (s["cut"], round(width, 9), tuple(sorted(part.proportions.items())))
    if cache is not None and key in cache.stones:
        return cache.stones[key]
    stone = cuts.build_stone(s["cut"], width, part.proportions, field=f"{where}.stone")
    if cache is not None:
        cache.stones[key] = stone
    return stone


def seat_of(stone):
    """The :class:`~.mounts.Seat` a setting needs from a stone."""
    from .mounts import Seat

    return Seat(stone.outline, stone.girdle_top, stone.girdle_bottom, stone.table_z, stone.culet_z)


def _part_geometry(
    cfg: JewelConfig, part: PartConfig, where: str, stones: dict, geometry: dict, cache: BuildCache
) -> Geometry:
    """Geometry of one part in its own frame (parents' geometry already built)."""
    if part.kind == "stone":
        stone = stones[part.id]
        return Geometry(stone.mesh, {}, None, stone)
    kind = KINDS[part.kind]
    ctx = Context()
    if kind.holds:
        ctx.stone = stones[part.holds]
        ctx.seat = seat_of(ctx.stone)
    elif kind.row:
        ctx.stone = stone_for(part, where, cache)
        ctx.seat = seat_of(ctx.stone)
    if part.parent is not None:
        parent = cfg.part(part.parent)
        ctx.parent_kind, ctx.parent_params = parent.kind, parent.params
        ctx.parent_geometry = geometry.get(part.parent)
    try:
        return kind.build(part.params, ctx)
    except JewelError as err:
        if err.field.startswith("parts["):
            raise
        top = err.field.split(".")[0].split("[")[0]
        prefix = where if top in ("parent", "stone", "proportions") else f"{where}.params"
        raise err.under(prefix) from None


def _stone_key(part: PartConfig, where: str, cache: BuildCache) -> tuple:
    stone = stone_for(part, where, cache)
    return (stone.cut, round(stone.width, 9), tuple(sorted(part.proportions.items())))


def _signature(cfg: JewelConfig, p: PartConfig, where: str, cache: BuildCache, signatures: dict[str, str]) -> str:
    """Everything the geometry of ``p`` is made from (placement excluded)."""
    kind = KINDS[p.kind]
    inputs: list = [p.kind, sorted(p.params.items())]
    if p.kind == "stone" or kind.row:
        inputs.append(_stone_key(p, where, cache))
    if kind.holds:
        inputs.append(_stone_key(cfg.part(p.holds), where, cache))
    if kind.reads_parent and p.parent is not None:
        inputs.append(signatures[p.parent])
    return repr(inputs)


def build(cfg: JewelConfig, cache: BuildCache | None = None, progress=None) -> BuiltJewel:
    """Build every part of ``cfg``, taking from ``cache`` the geometry whose inputs have not
    changed. ``progress(i, n, part_id)`` is called before each part."""
    cache = cache if cache is not None else BuildCache()
    index = {p.id: i for i, p in enumerate(cfg.parts)}
    where = {p.id: f"parts[{index[p.id]}]" for p in cfg.parts}
    stones = {p.id: stone_for(p, where[p.id], cache) for p in cfg.parts if p.kind == "stone"}

    # Geometry in each part's own frame, parents first (a pave reads its band, a halo its stone).
    order = _topological(cfg)
    signatures: dict[str, str] = {}
    geometry: dict[str, Geometry] = {}
    rebuilt: set[str] = set()
    for n, p in enumerate(order):
        if progress:
            progress(n, len(order), p.id)
        signature = _signature(cfg, p, where[p.id], cache, signatures)
        signatures[p.id] = signature
        cached = cache.geometry.get(p.id)
        if cached is not None and cached[0] == signature:
            geometry[p.id] = cached[1]
            continue
        geometry[p.id] = _part_geometry(cfg, p, where[p.id], stones, geometry, cache)
        cache.geometry[p.id] = (signature, geometry[p.id])
        rebuilt.add(p.id)
    for stale in set(cache.geometry) - set(index):
        del cache.geometry[stale]

    # Placement, top-down.
    matrices: dict[str, np.ndarray] = {}
    built: list[BuiltPart] = []
    holder = {p.holds: p.id for p in cfg.parts if p.holds}
    for p in order:
        geo = geometry[p.id]
        parent_id = p.parent if p.parent is not None else holder.get(p.id)
        base = np.eye(4)
        if parent_id is not None:
            anchors = {"origin": np.eye(4), "default": np.eye(4), **geometry[parent_id].anchors}
            name = p.at or (KINDS[p.kind].attach if p.parent is not None else "origin")
            if name not in anchors:
                raise JewelError(f"{where[p.id]}.at", p.at, "an anchor of the parent: " + ", ".join(sorted(anchors)))
            base = matrices[parent_id] @ anchors[name]
        local = translation(p.location) @ euler_matrix(p.rotation)
        if p.parent is not None and KINDS[p.kind].holds:
            # A setting stands on its parent: lift it so its lowest point sinks EMBED_MM in.
            local = local @ translation((0.0, 0.0, -float(geo.mesh.vertices[:, 2].min()) - EMBED_MM))
        elif p.parent is not None and p.kind == "stone" and p.id not in holder:
            # A loose stone rests on its parent's anchor, culet down.
            local = local @ translation((0.0, 0.0, -float(geo.stone.culet_z)))
        matrices[p.id] = base @ local
        if p.kind == "stone":
            built.append(
                BuiltPart(
                    p.id,
                    p.id,
                    p.kind,
                    "stone",
                    p.stone["gem"],
                    geo.mesh,
                    matrices[p.id],
                    parent_id,
                    stone=geo.stone,
                    setting=holder.get(p.id),
                )
            )
            continue
        role = KINDS[p.kind].role
        built.append(
            BuiltPart(
                p.id, p.id, p.kind, role, cfg.metal_of(p), geo.mesh, matrices[p.id], parent_id, anchors=geo.anchors
            )
        )
        if geo.placements is not None:
            built.append(
                BuiltPart(
                    f"{p.id}.stones",
                    p.id,
                    "stone",
                    "stone",
                    p.stone["gem"],
                    geo.stone.mesh,
                    matrices[p.id],
                    p.id,
                    instances=geo.placements,
                    stone=geo.stone,
                    setting=p.id,
                )
            )
    if progress:
        progress(len(order), len(order), "done")
    return BuiltJewel(cfg, built, float(cfg.options.get("min_gap", 0.1)), rebuilt)


def _topological(cfg: JewelConfig) -> list[PartConfig]:
    """Parts with every parent (and every holder) before its children."""
    holder = {p.holds: p.id for p in cfg.parts if p.holds}
    done: set[str] = set()
    out: list[PartConfig] = []
    by_id = {p.id: p for p in cfg.parts}

    def visit(p: PartConfig):
        if p.id in done:
            return
        done.add(p.id)
        for dep in (p.parent, holder.get(p.id)):
            if dep is not None:
                visit(by_id[dep])
        out.append(p)

    for p in cfg.parts:
        visit(p)
    return out
