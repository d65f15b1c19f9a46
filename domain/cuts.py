# SPDX-License-Identifier: GPL-3.0-or-later
"""Parametric gemstone cuts, generated (never stored) as closed faceted solids.

A faceted stone is an intersection of half-spaces, exactly as a cutter defines each facet by an
angle and an index. Every builder here computes its facet planes from construction points
(girdle junctions, table corners, star and lower-half points, step-cut rings) so that facets meet
at their meetpoints, and the planes are intersected into a closed convex mesh with a facet id per
triangle: a fast path (known interior point, each facet built as the polygon of the vertices on
its plane) with :func:`mesh.polytope` as the general fallback. The heart, the one concave cut,
is the convex stone over its outline's hull with the V cleft subtracted by manifold3d (imported
lazily; face ids carry the facet ids through the boolean).

After the intersection the builder checks that the requested facet structure exists: every
construction point must lie on the solid, every designed facet must be present and of measurable
size. If not, a :class:`JewelError` names the proportion at fault (the requested value whose
reset to its default alone makes the stone exist) instead of returning a wrong stone.

Frame: millimetres, girdle centred on z = 0, table up (+Z), width along X, length along Y,
bounding box centred on the origin in XY. Every stone is built at width 1 and scaled, so the
volume goes with width^3 at fixed proportions.

Families
--------
*Brilliant* (round, oval, cushion, pear, marquise, heart, princess, radiant, flanders, trillion,
trilliant): n mains (8, or 6 for the triangles) on an outline with 2n junctions G_i; crown =
table + n stars + n bezels + 2n upper-girdle halves, pavilion = n mains + 2n lower-girdle halves
(+ culet), girdle = 8n vertical tangent planes (not counted). The bezel plane k passes through
G_2k at the girdle top, the table corner T_k = table * G_2k and the outline tangent at G_2k; mains
pass through G_2k at the girdle bottom, the culet point (apex of the mains, on the axis) and the
tangent. Star and lower-half lengths are the trade's (GIA) horizontal projections: the star point
lies on the edge bezel k ∩ bezel k+1, ``star`` of the way along that edge's horizontal
projection from where it crosses the table edge T_k T_k+1 to where it crosses the girdle outline
(star 0.5: halfway from table edge to girdle); the lower-half point lies on the edge
main k ∩ main k+1, ``lower_half`` of the way along its projection (a ray from the culet point)
from where it crosses the girdle outline to the culet point (lower half 0.77: the lower girdle
facets reach 77 % of the way from girdle to culet). The edges are straight, so the fraction is
the same along the edge itself between those two crossings.
Crown and pavilion angles hold across the nearest main junction (the half width of the round,
oval, cushion, marquise; the inradius of the triangles), so a round at the defaults (table 56 %,
crown 34.5 deg, pavilion 40.8 deg, girdle 3 %, star 50 %, lower half 77 %) is 61.3 % deep.
Straight-sided outlines (princess, radiant, flanders, trillion) bow their sides by ``bulge`` so
the tangent at a junction differs from the chord to the next one (else the upper halves would
fall into the bezel planes).
Pavilion tiers (radiant, flanders; :func:`_pavilion_tiers`): below the lower-half points the
pavilion breaks into further rows of shallower facets, each facet through the break points of
its column's two edges and a meeting point on the axis. Radiant (70, the default has a 1 %
culet): brilliant crown 33 + 8 mains + 16 lower halves + a full row of 8 + the 4 corners
again = 69, + culet.
Flanders (61): the 57 brilliant facets on the cut-corner square + its 4 corner mains broken
into a shallower row meeting in a 4-fold culet point. (With the outline's mirror symmetry,
facets other than table and culet come in pairs and quartets, so the 70 needs a culet.)

*Step* (baguette, square, emerald, asscher, octagon, triangle): lofted rings of the outline
polygon with fixed edge directions (cut corners scale with the ring so they never vanish), one
facet per ring edge and row through that edge and the parallel one of the next ring; crown rows
share the inset from girdle to table equally, angle ``crown_angle`` at the girdle falling by
``crown_step`` per row; pavilion rows share the inset to the keel (or point) equally, falling by
``pavilion_step``. Emerald: table + 3 crown rows + 4 pavilion rows of 8 = 57 (58 with culet).
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import mesh as _mesh
from .errors import JewelError, require_range
from .mesh import Mesh
from .params import Param, validate_params

GRAMS_PER_CARAT = 0.2
WIDTH_RANGE = (0.5, 30.0)
"""Stone width in mm, melee to large centre stones."""

_DATA = Path(__file__).resolve().parent.parent / "data" / "cuts.json"
_catalogue: dict | None = None


def _catalogue_data() -> dict:
    global _catalogue
    if _catalogue is None:
        with open(_DATA, encoding="utf-8") as fh:
            _catalogue = json.load(fh)
    return _catalogue


def catalogue() -> dict:
    """The cut catalogue of data/cuts.json (trade facet counts, weight formulas, sources);
    a copy, so callers cannot alter the shared one."""
    return copy.deepcopy(_catalogue_data())


# --- parameters -----------------------------------------------------------------------------
def _p(name, default, lo, hi, unit, text):
    return Param(name, float(default), float(lo), float(hi), unit, text)


def _brilliant_params(table=0.56, crown=34.5, pavilion=40.8, girdle=0.03, star=0.5, lower=0.77, culet=0.0):
    return [
        _p("table", table, 0.20, 0.85, "fraction", "table size across its corners / width"),
        _p("crown_angle", crown, 10.0, 55.0, "deg", "bezel angle, measured across the width"),
        _p("pavilion_angle", pavilion, 30.0, 60.0, "deg", "main angle, measured across the width"),
        _p("girdle", girdle, 0.0, 0.15, "fraction", "girdle thickness at the mains / width"),
        _p(
            "star",
            star,
            0.10,
            0.90,
            "fraction",
            "star length (GIA): how far the star points reach from the table edge toward the "
            "girdle, as a fraction of that distance along the horizontal projection of the "
            "bezel-bezel edge",
        ),
        _p(
            "lower_half",
            lower,
            0.30,
            0.95,
            "fraction",
            "lower-half length (GIA): how far the lower girdle facets reach from the girdle "
            "toward the culet, as a fraction of that distance along the horizontal projection "
            "of the main-main edge (a ray from the culet point)",
        ),
        _p("culet", culet, 0.0, 0.10, "fraction", "culet size / width (0 = pointed)"),
    ]


def _step_params(table, crown, crown_step, pavilion, pavilion_step, girdle=0.02, culet=0.0):
    return [
        _p("table", table, 0.30, 0.90, "fraction", "table width / width"),
        _p("crown_angle", crown, 15.0, 60.0, "deg", "angle of the crown row at the girdle"),
        _p("crown_step", crown_step, 1.0, 20.0, "deg", "angle decrease per crown row inward"),
        _p("pavilion_angle", pavilion, 35.0, 70.0, "deg", "pavilion row angle at the girdle"),
        _p("pavilion_step", pavilion_step, 1.0, 15.0, "deg", "angle decrease per pavilion row"),
        _p("girdle", girdle, 0.0, 0.15, "fraction", "girdle thickness / width"),
        _p("culet", culet, 0.0, 0.10, "fraction", "culet (or keel) width / width (0 = sharp)"),
    ]


def _ratio(default, lo, hi):
    return _p("ratio", default, lo, hi, "", "length / width")


# name -> (family, outline, mains or rows, parameter list)
_SPECS: dict[str, tuple[str, dict, list[Param]]] = {
    "round": ("brilliant", {"outline": "round", "mains": 8}, _brilliant_params()),
    "oval": (
        "brilliant",
        {"outline": "oval", "mains": 8},
        _brilliant_params(table=0.58, crown=34.0, pavilion=41.0) + [_ratio(1.35, 1.0, 2.5)],
    ),
    "cushion": (
        "brilliant",
        {"outline": "cushion", "mains": 8},
        _brilliant_params(table=0.60, crown=34.0, pavilion=41.0)
        + [_ratio(1.0, 1.0, 1.5), _p("squareness", 3.0, 2.2, 6.0, "", "superellipse exponent of the outline")],
    ),
    "pear": (
        "brilliant",
        {"outline": "pear", "mains": 8},
        _brilliant_params(table=0.58, crown=34.0, pavilion=41.0) + [_ratio(1.6, 1.2, 2.5)],
    ),
    "marquise": (
        "brilliant",
        {"outline": "marquise", "mains": 8},
        _brilliant_params(table=0.58, crown=34.0, pavilion=41.0) + [_ratio(2.0, 1.4, 3.0)],
    ),
    "heart": (
        "brilliant",
        {"outline": "heart", "mains": 8},
        _brilliant_params(table=0.58, crown=34.0, pavilion=41.0)
        + [
            _ratio(1.0, 0.85, 1.25),
            _p("cleft_depth", 0.15, 0.05, 0.30, "fraction", "cleft depth / length"),
            _p("cleft_angle", 110.0, 70.0, 150.0, "deg", "opening angle of the cleft"),
        ],
    ),
    "princess": (
        "brilliant",
        {"outline": "princess", "mains": 8},
        _brilliant_params(table=0.68, crown=34.0, pavilion=41.0)
        + [_p("bulge", 0.01, 0.005, 0.2, "fraction", "side bow: sagitta / side")],
    ),
    "radiant": (
        "brilliant",
        {"outline": "radiant", "mains": 8, "tiers": ((0, 1, 2, 3, 4, 5, 6, 7), (1, 3, 5, 7))},
        # a small culet by default: 70 facets, the trade count (69 when pointed)
        _brilliant_params(table=0.64, crown=34.0, pavilion=41.0, culet=0.01)
        + [
            _ratio(1.2, 1.0, 2.0),
            _p("corner", 0.15, 0.04, 0.30, "fraction", "corner cut leg / width"),
            _p("bulge", 0.01, 0.005, 0.2, "fraction", "side bow: sagitta / side"),
        ],
    ),
    "flanders": (
        "brilliant",
        {"outline": "flanders", "mains": 8, "tiers": ((1, 3, 5, 7),)},
        _brilliant_params(table=0.62, crown=34.0, pavilion=41.0)
        + [
            _p("corner", 0.20, 0.04, 0.30, "fraction", "corner cut leg / width"),
            _p("bulge", 0.01, 0.005, 0.2, "fraction", "side bow: sagitta / side"),
        ],
    ),
    "trillion": (
        "brilliant",
        {"outline": "triangle", "mains": 6},
        _brilliant_params(table=0.60, crown=34.0, pavilion=42.0)
        + [_p("bulge", 0.01, 0.005, 0.2, "fraction", "side bow: sagitta / side")],
    ),
    "trilliant": (
        "brilliant",
        {"outline": "triangle", "mains": 6},
        _brilliant_params(table=0.60, crown=34.0, pavilion=42.0)
        + [_p("bulge", 0.06, 0.005, 0.2, "fraction", "side bow: sagitta / side")],
    ),
    "baguette": (
        "step",
        {"outline": "rectangle", "crown_rows": 1, "pavilion_rows": 1},
        _step_params(0.70, 40.0, 5.0, 45.0, 10.0, culet=0.04) + [_ratio(2.5, 1.5, 5.0)],
    ),
    "square": (
        "step",
        {"outline": "rectangle", "crown_rows": 2, "pavilion_rows": 3},
        _step_params(0.64, 42.0, 10.0, 55.0, 8.0),
    ),
    "emerald": (
        "step",
        {"outline": "octagon", "crown_rows": 3, "pavilion_rows": 4},
        _step_params(0.62, 50.0, 8.0, 56.0, 5.0)
        + [_ratio(1.4, 1.0, 2.5), _p("corner", 0.14, 0.03, 0.40, "fraction", "corner cut leg / width")],
    ),
    "asscher": (
        "step",
        {"outline": "octagon", "crown_rows": 3, "pavilion_rows": 4},
        _step_params(0.60, 50.0, 8.0, 56.0, 5.0, culet=0.02)
        + [_p("corner", 0.25, 0.03, 0.40, "fraction", "corner cut leg / width")],
    ),
    "octagon": (
        "step",
        {"outline": "octagon", "crown_rows": 3, "pavilion_rows": 3},
        _step_params(0.62, 48.0, 8.0, 54.0, 6.0)
        + [_p("corner", 0.2929, 0.03, 0.40, "fraction", "corner cut leg / width")],
    ),
    "triangle": (
        "step",
        {"outline": "triangle", "crown_rows": 2, "pavilion_rows": 3},
        _step_params(0.60, 45.0, 10.0, 55.0, 8.0) + [_p("corner", 0.08, 0.02, 0.25, "fraction", "corner cut / side")],
    ),
}

CUT_NAMES: tuple[str, ...] = tuple(_SPECS)


def _spec(cut: str, field_name: str = "cut"):
    try:
        return _SPECS[cut]
    except (KeyError, TypeError):
        raise JewelError(field_name, cut, f"one of {', '.join(CUT_NAMES)}") from None


def cut_params(cut: str) -> dict[str, Param]:
    """Every proportion of ``cut`` with its default and hard valid range."""
    return {p.name: p for p in _spec(cut)[2]}


def default_proportions(cut: str) -> dict[str, float]:
    return {p.name: p.default for p in _spec(cut)[2]}


def _proportions(cut: str, proportions: dict | None, field_name: str) -> dict[str, float]:
    return validate_params(proportions, cut_params(cut), f"{field_name}.proportions")


# --- the stone ------------------------------------------------------------------------------
@dataclass
class Stone:
    mesh: Mesh
    cut: str
    width: float
    length: float
    outline: np.ndarray
    """(k, 2) girdle outline at z = 0, counter-clockwise."""
    girdle_top: float
    girdle_bottom: float
    table_z: float
    culet_z: float
    depth: float
    """Total height, table to culet."""
    proportions: dict = field(default_factory=dict)

    def volume(self) -> float:
        return self.mesh.volume()

    def carat(self, density: float) -> float:
        return self.volume() / 1000.0 * float(density) / GRAMS_PER_CARAT


class _Refused(Exception):
    """A facet structure that cannot exist; carries the proportion to blame."""

    def __init__(self, name: str, expected: str):
        super().__init__(name)
        self.name = name
        self.expected = expected


def build_stone(cut: str, width: float, proportions: dict | None = None, *, field: str = "stone") -> Stone:
    """The stone of ``cut`` with girdle width ``width`` mm and the given proportions."""
    family, layout, _ = _spec(cut, f"{field}.cut")
    width = require_range(f"{field}.width", width, *WIDTH_RANGE, "mm")
    props = _proportions(cut, proportions, field)
    try:
        stone_mesh, info = _geometry(family, layout, props, f"{field}.proportions")
    except _Refused as refusal:
        name, expected = _blame(cut, props, refusal, f"{field}.proportions")
        raise JewelError(f"{field}.proportions.{name}", props.get(name), expected) from None
    # Everything above is built at (about) width 1: scale so the girdle is exactly `width` wide
    # (proportions are scale-free, so this changes no angle).
    scale = width / float(np.ptp(stone_mesh.vertices[:, 0]))
    vertices = stone_mesh.vertices * scale
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    vertices[:, :2] -= (low[:2] + high[:2]) / 2  # centre the bounding box (the heart's cleft)
    stone_mesh = Mesh(vertices, stone_mesh.faces, stone_mesh.facets, stone_mesh.facet_kinds)
    bounds = stone_mesh.bounds()
    return Stone(
        mesh=stone_mesh,
        cut=cut,
        width=width,
        length=float(bounds[1, 1] - bounds[0, 1]),
        outline=_section(stone_mesh),
        girdle_top=info["girdle_top"] * scale,
        girdle_bottom=-info["girdle_top"] * scale,
        table_z=float(bounds[1, 2]),
        culet_z=float(bounds[0, 2]),
        depth=float(bounds[1, 2] - bounds[0, 2]),
        proportions=props,
    )


def _geometry(family, layout, props, where):
    """The unit-width stone (mesh, info) or :class:`_Refused`."""
    if family == "brilliant":
        planes, kinds, points, expected, info = _brilliant(layout, props)
    else:
        planes, kinds, points, expected, info = _step(layout, props)
    interior = np.array([0.0, 0.0, (info["table_z"] + info["culet_z"]) / 2])
    stone_mesh = _solid(planes, kinds, points, expected, where, interior)
    if layout["outline"] == "heart":
        stone_mesh = _cut_cleft(stone_mesh, props, info)
    return stone_mesh, info


def _blame(cut, props, refusal, where):
    """The proportion to name for a refused combination: the requested value (farthest from
    its default first) whose reset to the default alone makes the stone exist; else the
    builder's own guess."""
    family, layout, _ = _SPECS[cut]
    params = cut_params(cut)
    changed = [k for k, v in props.items() if v != params[k].default]
    changed.sort(key=lambda k: -abs(props[k] - params[k].default) / (params[k].maximum - params[k].minimum))
    name = refusal.name
    for candidate in changed:
        try:
            _geometry(family, layout, dict(props, **{candidate: params[candidate].default}), where)
        except _Refused:
            continue
        name = candidate
        break
    p = params[name]
    return name, (
        f"{refusal.expected}, given the other proportions " f"(hard range [{p.minimum:g}, {p.maximum:g}] {p.unit})"
    )


def _solid(planes, kinds, points, expected, where, interior) -> Mesh:
    normals, offsets = planes[:, :3], planes[:, 3]
    scale = np.linalg.norm(normals, axis=1)
    normals, offsets = normals / scale[:, None], offsets / scale
    # Every construction point must satisfy every half-space: otherwise some other facet cuts
    # through a meetpoint and the stone would not have the designed structure.
    for blame, pts in points:
        excess = pts @ normals.T - offsets[None, :]
        if not np.isfinite(excess).all() or excess.max() > 1e-9:
            raise _Refused(
                blame, "a value at which every facet still meets its neighbours " "at the designed meetpoints"
            )
    result = _fast_polytope(normals, offsets, kinds, interior)
    if result is None:  # degenerate input for the fast path: the general (slower) construction
        try:
            result = _mesh.polytope(normals, offsets, kinds, where)
        except JewelError:
            raise _Refused(next(iter(expected.values()))[1], "proportions that enclose a solid") from None
    present = _kind_counts(result)
    for kind, (count, blame) in expected.items():
        if present.get(kind, 0) != count:
            raise _Refused(blame, f"a value for which all {count} {kind} facets exist")
    _require_sizeable(result)
    return result


_BLAME_BY_KIND = {
    "table": "table",
    "star": "star",
    "bezel": "crown_angle",
    "upper_girdle": "star",
    "pavilion_main": "pavilion_angle",
    "lower_girdle": "lower_half",
    "culet": "culet",
    "girdle": "girdle",
    "pavilion_tier_1": "lower_half",
    "pavilion_tier_2": "lower_half",
    "cleft": "cleft_depth",
}


def _require_sizeable(m: Mesh) -> None:
    """Refuse facets so small they are numerically degenerate (a facet about to vanish)."""
    tri = m.vertices[m.faces]
    doubled = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    size = float(np.ptp(m.vertices, axis=0).max())
    small = np.flatnonzero(doubled <= 1e-10 * size * size)
    if len(small):
        kind = m.facet_kinds[m.facets[small[0]]]
        blame = _BLAME_BY_KIND.get(kind) or ("crown_step" if kind.startswith("crown") else "pavilion_step")
        raise _Refused(blame, f"a value that leaves every {kind} facet a measurable size")


def _fast_polytope(normals, offsets, kinds, interior, tolerance=1e-9) -> Mesh | None:
    """:func:`mesh.polytope` for a known interior point, with each facet built directly as the
    polygon of the vertices on its plane (no linear program, no second hull). Returns None
    when the input is too degenerate for it (the caller then uses :func:`mesh.polytope`)."""
    from scipy.spatial import HalfspaceIntersection, QhullError

    slack = offsets - normals @ interior
    if not np.isfinite(slack).all() or slack.min() <= 1e-6:
        return None
    try:
        hs = HalfspaceIntersection(np.hstack([normals, -offsets[:, None]]), interior)
    except (QhullError, ValueError):
        return None
    points = hs.intersections
    if not np.isfinite(points).all():
        return None
    size = float(np.ptp(points, axis=0).max())
    keys = np.round(points / (1e-7 * size)).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    v = points[first]
    # incidence: which planes each vertex lies on
    residual = np.abs(v @ normals.T - offsets[None, :])
    vi, pi = np.nonzero(residual <= tolerance * size)
    order = np.argsort(pi, kind="stable")
    vi, pi = vi[order], pi[order]
    counts = np.bincount(pi, minlength=len(normals))
    centroid = np.zeros((len(normals), 3))
    np.add.at(centroid, pi, v[vi])
    centroid /= np.maximum(counts, 1)[:, None]
    # in-plane basis (u, w) with u x w = n, so increasing angle is counter-clockwise outside
    n = normals
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(helper, n)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(n, u)
    rel = v[vi] - centroid[pi]
    x = np.einsum("ij,ij->i", rel, u[pi])
    y = np.einsum("ij,ij->i", rel, w[pi])
    order = np.lexsort((np.arctan2(y, x), pi))
    vi, pi, x, y = vi[order], pi[order], x[order], y[order]
    # drop vertices in the middle of a straight side (they would make zero-area triangles)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])[pi]
    pos = np.arange(len(vi)) - start
    k = counts[pi]
    prev = start + (pos - 1) % k
    nxt = start + (pos + 1) % k
    cross = (x - x[prev]) * (y[nxt] - y) - (y - y[prev]) * (x[nxt] - x)
    keep = cross > 1e-12 * size * size
    vi, pi = vi[keep], pi[keep]
    counts = np.bincount(pi, minlength=len(normals))
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pos = np.arange(len(vi)) - start[pi]
    fan = (pos >= 1) & (pos <= counts[pi] - 2)
    idx = np.flatnonzero(fan)
    faces = np.stack([vi[start[pi[idx]]], vi[idx], vi[idx + 1]], 1)
    facets = pi[idx]
    if not len(faces) or not _closed(faces, len(v)):
        return None
    present = np.unique(facets)
    remap = np.full(len(normals), -1)
    remap[present] = np.arange(len(present))
    used = np.unique(faces)
    vmap = np.full(len(v), -1)
    vmap[used] = np.arange(len(used))
    return Mesh(v[used], vmap[faces], remap[facets], tuple(kinds[i] for i in present))


def _closed(faces: np.ndarray, n_vertices: int) -> bool:
    """Every directed edge has exactly one opposite twin, and Euler's V - E + F = 2."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    code = np.sort(directed[:, 0] * n_vertices + directed[:, 1])
    twin = np.sort(directed[:, 1] * n_vertices + directed[:, 0])
    if (np.diff(code) == 0).any() or not np.array_equal(code, twin):
        return False
    return len(np.unique(faces)) - len(directed) // 2 + len(faces) == 2


def _kind_counts(m: Mesh) -> dict[str, int]:
    out: dict[str, int] = {}
    for i in np.unique(m.facets):
        kind = m.facet_kinds[i]
        out[kind] = out.get(kind, 0) + 1
    return out


def facet_counts(stone: Stone) -> dict[str, int]:
    """Facets per kind (girdle included as its own kind) and ``total`` excluding the girdle."""
    counts = _kind_counts(stone.mesh)
    counts["total"] = sum(v for k, v in counts.items() if k != "girdle")
    return counts


def _section(m: Mesh) -> np.ndarray:
    """Counter-clockwise outline of the mesh cut at z = 0 (girdle plane)."""
    v, f = m.vertices, m.faces
    z = v[:, 2]
    segments = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        za, zb = z[f[:, a]], z[f[:, b]]
        cross = (za > 0) != (zb > 0)
        t = (0 - za[cross]) / (zb[cross] - za[cross])
        pa, pb = v[f[cross, a]], v[f[cross, b]]
        segments.append(pa + (pb - pa) * t[:, None])
    pts = np.concatenate(segments)[:, :2]
    pts = np.unique(np.round(pts, 12), axis=0)
    centre = pts.mean(axis=0)
    order = np.argsort(np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0]))
    return pts[order]


# --- outlines (width 1) ---------------------------------------------------------------------
def _outline(kind: str, props: dict):
    """The girdle outline at width 1 as a function t -> points (t in [0, 1), counter-clockwise,
    t = 0 on +X; the 2n main and half junctions sit at t = i / 2n)."""
    ratio = props.get("ratio", 1.0)
    a, b = 0.5, 0.5 * ratio
    if kind == "round":
        return lambda t: np.stack([a * np.cos(2 * np.pi * t), a * np.sin(2 * np.pi * t)], -1)
    if kind == "oval":
        return lambda t: np.stack([a * np.cos(2 * np.pi * t), b * np.sin(2 * np.pi * t)], -1)
    if kind == "cushion":
        e = 2.0 / props["squareness"]

        def cushion(t):
            c, s = np.cos(2 * np.pi * t), np.sin(2 * np.pi * t)
            return np.stack([a * np.sign(c) * np.abs(c) ** e, b * np.sign(s) * np.abs(s) ** e], -1)

        return cushion
    if kind == "marquise":
        return _bowed([(0.0, -b), (0.0, b)], [a, a], start=0.25)
    if kind in ("pear", "heart"):
        return _pear(ratio, heart=kind == "heart")
    if kind == "princess":
        s = props["bulge"]
        return _bowed([(a, -a), (a, a), (-a, a), (-a, -a)], [s] * 4, start=0.125)
    if kind in ("radiant", "flanders"):
        c = props["corner"]
        s = props["bulge"]
        verts = _octagon(a, b, c)
        lengths = np.linalg.norm(np.roll(verts, -1, axis=0) - verts, axis=1)
        return _bowed(verts, list(s * lengths), start=1.0 / 16.0)
    if kind == "triangle":
        s = props["bulge"]
        r = 1.0 / math.sqrt(3.0)  # circumradius of the unit-side triangle
        verts = [(r * math.cos(q), r * math.sin(q)) for q in np.radians([-30.0, 90.0, 210.0])]
        return _bowed(verts, [s] * 3, start=0.0)
    raise AssertionError(kind)


def _octagon(a, b, c):
    """Rectangle of half sizes a, b with 45-degree corner legs c, counter-clockwise, (8, 2)."""
    return np.array(
        [(a, -b + c), (a, b - c), (a - c, b), (-a + c, b), (-a, b - c), (-a, -b + c), (-a + c, -b), (a - c, -b)]
    )


def _bowed(vertices, sagittas, start=0.0):
    """Convex polygon whose edge i is a circular arc bulging outward by ``sagittas[i]``.

    Edge i covers t in [i/m, (i+1)/m), shifted by ``start`` (in the same unit as t)."""
    verts = np.asarray(vertices, float)
    m = len(verts)
    chords = np.roll(verts, -1, axis=0) - verts
    length = np.linalg.norm(chords, axis=1)
    s = np.maximum(np.asarray(sagittas, float), 1e-12)
    outward = np.stack([chords[:, 1], -chords[:, 0]], -1) / length[:, None]
    radius = (length**2 / 4 + s**2) / (2 * s)
    centre = (verts + np.roll(verts, -1, axis=0)) / 2 - outward * (radius - s)[:, None]
    half = np.arcsin(np.clip(length / (2 * radius), -1.0, 1.0))
    base = np.arctan2(outward[:, 1], outward[:, 0])

    def curve(t):
        u = (np.asarray(t, float) + start) % 1.0 * m
        i = np.minimum(u.astype(np.int64), m - 1)
        ang = base[i] + half[i] * (2 * (u - i) - 1)
        return centre[i] + radius[i][..., None] * np.stack([np.cos(ang), np.sin(ang)], -1)

    return curve


def _pear(ratio, heart=False):
    """Pear: point at +Y, round end at -Y (t = 0 at +X, counter-clockwise).

    The heart's hull is the pear flipped (point at -Y) with flattened lobes."""
    w = 0.5
    cap = 0.34 if heart else w  # half-height of the round (lobe) half-ellipse
    h = ratio - cap  # equator to point
    radius = (w * w + h * h) / (2 * w)  # side arcs through the point, tangent at the equator
    yc = (cap - h) / 2  # equator height that centres the bounding box
    tip_angle = math.atan2(h, radius - w)

    def pear(t):
        t = np.asarray(t, float) % 1.0
        ang = np.where(t < 0.25, t * 4, (0.5 - t) * 4) * tip_angle
        side = np.where(t < 0.25, 1.0, -1.0)
        px = side * ((w - radius) + radius * np.cos(ang))
        py = yc + radius * np.sin(ang)
        phi = np.pi + (t - 0.5) * 2 * np.pi
        rx, ry = w * np.cos(phi), yc + cap * np.sin(phi)
        pointed = t < 0.5
        return np.stack([np.where(pointed, px, rx), np.where(pointed, py, ry)], -1)

    if heart:
        return lambda t: pear(-np.asarray(t, float)) * np.array([1.0, -1.0])
    return pear


def _tangents(curve, t, h=1e-6):
    d = curve(t + h) - curve(t - h)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


# --- brilliant family -----------------------------------------------------------------------
def _plane(p, q, r, up: bool):
    """(k, 4) planes n.x <= d through three (k, 3) point arrays, facing up or down."""
    n = np.cross(q - p, r - p)
    n = np.where((n[:, 2:3] > 0) == up, n, -n)
    return np.concatenate([n, np.einsum("ij,ij->i", n, p)[:, None]], 1)


def _plane_dir(p, q, direction, up: bool):
    n = np.cross(direction, q - p)
    n = np.where((n[:, 2:3] > 0) == up, n, -n)
    return np.concatenate([n, np.einsum("ij,ij->i", n, p)[:, None]], 1)


def _meet(a, b, z):
    """Points on the intersection lines of planes a and b (k, 4) at heights z (k,)."""
    k = len(a)
    m = np.zeros((k, 3, 3))
    m[:, 0], m[:, 1] = a[:, :3], b[:, :3]
    m[:, 2, 2] = 1.0
    rhs = np.stack([a[:, 3], b[:, 3], z], 1)
    return np.linalg.solve(m, rhs[..., None])[..., 0]


def _edge_line(a, b):
    """Intersection lines of planes a and b (k, 4): points at z = 0 and xy slopes per unit z,
    so the line is (p + z s, z)."""
    d = np.cross(a[:, :3], b[:, :3])
    if not np.isfinite(d).all() or (np.abs(d[:, 2]) <= 1e-12 * np.linalg.norm(d, axis=1)).any():
        return None
    p = _meet(a, b, np.zeros(len(a)))
    return p[:, :2], d[:, :2] / d[:, 2:3]


def _edge_z_at_chord(a, b, p0, p1, blame):
    """Heights (k,) at which the lines a ∩ b cross, in horizontal projection, the lines p0 p1."""
    line = _edge_line(a, b)
    if line is None:
        raise _Refused(blame, "a value at which the facets meet at their meetpoints")
    p, s = line
    chord = p1[:, :2] - p0[:, :2]
    m = np.stack([s, -chord], -1)  # p + z s = p0 + u chord
    det = np.linalg.det(m)
    if not np.isfinite(det).all() or (np.abs(det) < 1e-12).any():
        raise _Refused(blame, "a value at which the facets meet at their meetpoints")
    return np.linalg.solve(m, (p0[:, :2] - p)[..., None])[:, 0, 0]


def _edge_z_at_outline(a, b, curve, n, blame, iterations=48):
    """Heights (k,) at which the lines a_k ∩ b_k cross, in horizontal projection, the girdle
    outline between the main junctions G_2k and G_2k+2 (by bisection on the outline
    parameter; every edge between neighbouring mains or bezels separates those two)."""
    line = _edge_line(a, b)
    if line is None:
        raise _Refused(blame, "a value at which the facets meet at their meetpoints")
    p, s = line

    def side(t):
        q = curve(t) - p
        return s[:, 0] * q[:, 1] - s[:, 1] * q[:, 0]

    lo = np.arange(n) / n
    hi = lo + 1.0 / n
    f_lo, f_hi = side(lo), side(hi)
    if not (np.isfinite(f_lo).all() and np.isfinite(f_hi).all()) or (f_lo * f_hi > 0).any():
        raise _Refused(blame, "a value at which the facets meet at their meetpoints")
    for _ in range(iterations):
        mid = (lo + hi) / 2
        f_mid = side(mid)
        left = (f_mid * f_lo) <= 0
        hi = np.where(left, mid, hi)
        lo = np.where(left, lo, mid)
        f_lo = np.where(left, f_lo, f_mid)
    q = curve((lo + hi) / 2) - p
    return np.einsum("ij,ij->i", q, s) / np.einsum("ij,ij->i", s, s)


def _brilliant(layout, props):
    n = layout["mains"]
    curve = _outline(layout["outline"], props)
    g = props["girdle"] / 2
    t_g = np.arange(2 * n) / (2 * n)
    g2 = curve(t_g)
    shift = 0.0
    if layout["outline"] == "triangle":  # built about the incentre; centre the bounding box
        dense = curve(np.linspace(0.0, 1.0, 241))
        shift = (dense.max(axis=0) + dense.min(axis=0)) / 2
    tangent = _tangents(curve, t_g)
    tan3 = np.concatenate([tangent, np.zeros((2 * n, 1))], 1)
    even, odd = slice(0, None, 2), slice(1, None, 2)
    top = np.concatenate([g2, np.full((2 * n, 1), g)], 1)
    bottom = np.concatenate([g2, np.full((2 * n, 1), -g)], 1)
    even, odd = slice(0, None, 2), slice(1, None, 2)
    # Angles are quoted across the nearest main junction (the half width for round, oval, ...;
    # the inradius for the triangles): crown height and pavilion depth follow from them there.
    ref = float(np.linalg.norm(g2[even], axis=1).min())
    table_z = g + math.tan(math.radians(props["crown_angle"])) * (1 - props["table"]) * ref
    apex_z = -g - math.tan(math.radians(props["pavilion_angle"])) * ref
    table_pts = np.concatenate([props["table"] * g2[even], np.full((n, 1), table_z)], 1)
    nxt = np.roll(np.arange(n), -1)

    bezel = _plane_dir(top[even], table_pts, tan3[even], up=True)
    # Star length (GIA): along the horizontal projection of the bezel-bezel edge, from where it
    # crosses the table edge (chord T_k T_k+1) to where it crosses the girdle outline.
    star_top = _edge_z_at_chord(bezel, bezel[nxt], table_pts, table_pts[nxt], "star")
    star_end = _edge_z_at_outline(bezel, bezel[nxt], curve, n, "star")
    star_pts = _meet(bezel, bezel[nxt], star_top + props["star"] * (star_end - star_top))
    star = _plane(table_pts, table_pts[nxt], star_pts, up=True)
    upper_a = _plane(star_pts, top[even], top[odd], up=True)
    upper_b = _plane(star_pts, top[odd], top[even][nxt], up=True)

    apex = np.tile([0.0, 0.0, apex_z], (n, 1))
    main = _plane_dir(bottom[even], apex, tan3[even], up=False)
    # Lower-half length (GIA): along the horizontal projection of the main-main edge (a ray
    # from the culet point), from where it crosses the girdle outline to the culet point.
    lower_end = _edge_z_at_outline(main, main[nxt], curve, n, "lower_half")
    lower_pts = _meet(main, main[nxt], lower_end + props["lower_half"] * (apex_z - lower_end))
    lower_a = _plane(lower_pts, bottom[even], bottom[odd], up=False)
    lower_b = _plane(lower_pts, bottom[odd], bottom[even][nxt], up=False)
    tier_groups, tier_pts, bottom_pt = _pavilion_tiers(layout.get("tiers", ()), lower_pts, apex[0], n)

    sub = 4
    t_girdle = np.arange(2 * n * sub) / (2 * n * sub)
    gp = curve(t_girdle)
    gt = _tangents(curve, t_girdle)
    gn = np.stack([gt[:, 1], -gt[:, 0], np.zeros(len(gt))], 1)
    girdle = np.concatenate([gn, np.einsum("ij,ij->i", gn[:, :2], gp)[:, None]], 1)

    groups = [
        ("table", np.array([[0.0, 0.0, 1.0, table_z]])),
        ("star", star),
        ("bezel", bezel),
        ("upper_girdle", np.concatenate([upper_a, upper_b])),
        ("pavilion_main", main),
        ("lower_girdle", np.concatenate([lower_a, lower_b])),
        *tier_groups,
        ("girdle", girdle),
    ]
    culet = props["culet"]
    bottom_z = float(bottom_pt[2])
    culet_z = bottom_z
    if culet > 0:  # as high above the (tiered) bottom as it is above the apex of plain mains
        culet_z = bottom_z + math.tan(math.radians(props["pavilion_angle"])) * culet * ref
        groups.append(("culet", np.array([[0.0, 0.0, -1.0, -culet_z]])))
    planes = np.concatenate([p for _, p in groups])
    kinds = [k for k, p in groups for _ in range(len(p))]
    if not isinstance(shift, float):  # centre the bounding box on the origin
        s3 = np.array([shift[0], shift[1], 0.0])
        planes[:, 3] -= planes[:, :3] @ s3
        star_pts, lower_pts, table_pts = star_pts - s3, lower_pts - s3, table_pts - s3
        tier_pts = [pts - s3 for pts in tier_pts]
        bottom_pt = bottom_pt - s3
        top, bottom = top - s3, bottom - s3
    # Star and lower-half points must fall between their neighbours (else facets turn over).
    points = [
        ("table", table_pts),
        ("star", star_pts),
        ("lower_half", lower_pts),
        ("girdle", np.concatenate([top, bottom])),
    ]
    points += [("lower_half", pts) for pts in tier_pts]
    if culet == 0:
        points.append(("pavilion_angle", bottom_pt[None, :]))
    expected = {
        "table": (1, "table"),
        "star": (n, "star"),
        "bezel": (n, "crown_angle"),
        "upper_girdle": (2 * n, "star"),
        "pavilion_main": (n, "pavilion_angle"),
        "lower_girdle": (2 * n, "lower_half"),
    }
    for kind, tier_planes in tier_groups:
        expected[kind] = (len(tier_planes), "lower_half")
    if culet > 0:
        expected["culet"] = (1, "culet")
    info = {"girdle_top": g, "table_z": table_z, "culet_z": culet_z, "curve": curve}
    return planes, kinds, points, expected, info


_TIER_BREAK = 0.5
"""A pavilion tier starts this fraction of the way down the facet edges it cuts (from the
lower-half points, or from the previous tier's break, towards the point they run to)."""
_TIER_RISE = 0.15
"""...and its facets meet on the axis this fraction of the way up from that point to the
break: each tier is shallower than the row above it (tan falls by about 15 %), as it must be
for a convex pavilion."""


def _pavilion_tiers(tiers, lower_pts, apex, n):
    """Extra pavilion rows below the mains ("pavilion breaks"), kinds ``pavilion_tier_<i>``.

    ``tiers`` lists, per row, the indices of the mains whose column gets a facet in that row;
    every row but the last must hold all n columns (so that all edges of the row above run
    to one point). Edge k (between columns k and k+1) runs from its top point E_k (the lower-half
    point L_k, then the previous row's break) down to the common point B (the apex, then the
    previous row's meeting point). Row facet k is the plane through the break points
    R_{k-1}, R_k = E + _TIER_BREAK (B - E) of its two edges and the new meeting point
    B' = B + _TIER_RISE (R_z - B_z) on the axis: it holds the edge line of the facet above, so
    facets meet at R, and all facets of a row meet at B'. Columns without a facet in the last
    row keep running to B, below B', so B' is the stone's bottom point (the culet point).

    Returns ([(kind, planes)], [break points per row], bottom point)."""
    groups, points = [], []
    top, bottom = lower_pts, np.asarray(apex, float)
    prv = np.roll(np.arange(n), 1)
    for i, columns in enumerate(tiers):
        columns = np.asarray(columns, dtype=np.int64)
        if i < len(tiers) - 1 and len(columns) != n:
            raise AssertionError("only the last pavilion tier may be partial")
        brk = top + _TIER_BREAK * (bottom - top)
        meet = bottom + np.array([0.0, 0.0, _TIER_RISE * (float(brk[0, 2]) - bottom[2])])
        planes = _plane(brk[prv[columns]], brk[columns], np.tile(meet, (len(columns), 1)), up=False)
        groups.append((f"pavilion_tier_{i + 1}", planes))
        points.append(brk)
        top, bottom = brk, meet
    return groups, points, bottom


# --- step family ----------------------------------------------------------------------------
def _step_ring_family(layout, props):
    """ring(d): the outline polygon inset by d (width 1), fixed edge directions; and the
    inset at which the pavilion closes (keel or point)."""
    kind = layout["outline"]
    ratio = props.get("ratio", 1.0)
    if kind == "rectangle":

        def ring(d):
            a, b = 0.5 - d, 0.5 * ratio - d
            return np.array([(a, -b), (a, b), (-a, b), (-a, -b)])

        return ring, 0.5
    if kind == "octagon":
        corner = props["corner"]

        def ring(d):
            a, b = 0.5 - d, 0.5 * ratio - d
            return _octagon(a, b, corner * 2 * a)

        return ring, 0.5
    if kind == "triangle":
        corner = props["corner"]
        r_in = 0.5 / math.sqrt(3.0)  # inradius of the unit-side triangle
        r = 2 * r_in
        tri = np.array([(r * math.cos(q), r * math.sin(q)) for q in np.radians([-30.0, 90.0, 210.0])])
        hexagon = []
        for i in range(3):
            p, q = tri[i], tri[(i + 1) % 3]
            hexagon += [p + (q - p) * corner, q + (p - q) * corner]
        hexagon = np.array(hexagon)

        def ring(d):
            return hexagon * max(1.0 - d / r_in, 0.0)

        return ring, r_in
    raise AssertionError(kind)


def _step(layout, props):
    ring, close = _step_ring_family(layout, props)
    g = props["girdle"] / 2
    nc, npv = layout["crown_rows"], layout["pavilion_rows"]
    outline = ring(0.0)
    shift = (outline.max(axis=0) + outline.min(axis=0)) / 2
    crown_inset = (1 - props["table"]) * close  # table ring = outline scaled to `table`
    rings, heights, rows = [], [], []
    z = g
    for i in range(nc + 1):
        d = crown_inset * i / nc
        rings.append(ring(d))
        heights.append(z)
        if i < nc:
            angle = props["crown_angle"] - i * props["crown_step"]
            if angle <= 1.0:
                raise _Refused("crown_step", "crown rows that all slope (every row above 1 deg)")
            z += math.tan(math.radians(angle)) * crown_inset / nc
    table_z = z
    groups = [("table", np.array([[0.0, 0.0, 1.0, table_z]]))]
    for i in range(nc):
        rows.append((f"crown_{i + 1}", rings[i], heights[i], rings[i + 1], heights[i + 1], True))
    prings, pheights = [ring(0.0)], [-g]
    z = -g
    for i in range(npv):
        d = close * (i + 1) / npv
        angle = props["pavilion_angle"] - i * props["pavilion_step"]
        if angle <= 5.0:
            raise _Refused("pavilion_step", "pavilion rows that all slope (every row above 5 deg)")
        z -= math.tan(math.radians(angle)) * close / npv
        prings.append(ring(d))
        pheights.append(z)
    for i in range(npv):
        rows.append((f"pavilion_{i + 1}", prings[i], pheights[i], prings[i + 1], pheights[i + 1], False))
    expected = {"table": (1, "table")}
    for name, r0, z0, r1, z1, up in rows:
        k = len(r0)
        p = np.concatenate([r0, np.full((k, 1), z0)], 1)
        q = np.roll(p, -1, axis=0)
        r = np.concatenate([r1, np.full((k, 1), z1)], 1)
        r_mid = (r + np.roll(r, -1, axis=0)) / 2
        groups.append((name, _plane(p, q, r_mid, up)))
        blame = "crown_step" if up else "pavilion_step"
        expected[name] = (k, blame)
    k = len(outline)
    edge = np.roll(outline, -1, axis=0) - outline
    gn = np.stack([edge[:, 1], -edge[:, 0], np.zeros(k)], 1)
    girdle_d = np.einsum("ij,ij->i", gn[:, :2], outline)[:, None]
    groups.append(("girdle", np.concatenate([gn, girdle_d], 1)))
    culet_z = pheights[-1]
    if props["culet"] > 0:
        # the culet cuts the last row where it is `culet` wide across the width
        last = props["pavilion_angle"] - (npv - 1) * props["pavilion_step"]
        culet_z += math.tan(math.radians(last)) * props["culet"] / 2
        if culet_z >= pheights[-2]:
            raise _Refused("culet", "a culet smaller than the last pavilion row")
        groups.append(("culet", np.array([[0.0, 0.0, -1.0, -culet_z]])))
        expected["culet"] = (1, "culet")
    planes = np.concatenate([p for _, p in groups])
    kinds = [kk for kk, p in groups for _ in range(len(p))]
    s3 = np.array([shift[0], shift[1], 0.0])
    planes[:, 3] -= planes[:, :3] @ s3
    crown_pts = (
        np.concatenate([np.concatenate([r, np.full((len(r), 1), z)], 1) for r, z in zip(rings, heights, strict=True)])
        - s3
    )
    pav_pts = (
        np.concatenate(
            [np.concatenate([r, np.full((len(r), 1), z)], 1) for r, z in zip(prings[:-1], pheights[:-1], strict=True)]
        )
        - s3
    )
    points = [("crown_step", crown_pts), ("pavilion_step", pav_pts)]
    if props["culet"] == 0:
        keel = np.concatenate([prings[-1], np.full((len(prings[-1]), 1), pheights[-1])], 1)
        points.append(("pavilion_step", keel - s3))
    info = {"girdle_top": g, "table_z": table_z, "culet_z": culet_z}
    return planes, kinds, points, expected, info


# --- heart cleft ----------------------------------------------------------------------------
def _cut_cleft(stone: Mesh, props, info) -> Mesh:
    """Subtract the V-shaped cleft (vertical walls, kind ``cleft``) at +Y from the hull stone."""
    import manifold3d as mf

    top = float(stone.vertices[:, 1].max())
    depth = props["cleft_depth"] * props["ratio"]
    half = math.radians(props["cleft_angle"]) / 2
    apex_y = top - depth
    reach = 2.0 * (depth + 0.5)
    wx = reach * math.tan(half)
    zlo, zhi = stone.vertices[:, 2].min() - 1.0, stone.vertices[:, 2].max() + 1.0
    tri = np.array([[0.0, apex_y], [wx, apex_y + reach], [-wx, apex_y + reach]])
    wedge = _mesh.prism(tri, zlo, zhi)
    kinds = list(stone.facet_kinds)
    n_kinds = len(kinds)
    # wedge faces: walls get cleft ids, caps a throwaway id (they lie outside the stone)
    normals = wedge.face_normals()
    ids = np.full(len(wedge.faces), n_kinds + 2, dtype=np.int64)
    ids[(np.abs(normals[:, 2]) < 0.5) & (normals[:, 0] < 0)] = n_kinds  # right wall
    ids[(np.abs(normals[:, 2]) < 0.5) & (normals[:, 0] > 0)] = n_kinds + 1  # left wall
    ids[(np.abs(normals[:, 2]) < 0.5) & (normals[:, 0] == 0)] = n_kinds + 2

    def to_manifold(m, face_ids):
        return mf.Manifold(
            mf.Mesh64(
                vert_properties=np.ascontiguousarray(m.vertices),
                tri_verts=np.ascontiguousarray(m.faces, dtype=np.uint64),
                face_id=np.ascontiguousarray(face_ids, dtype=np.uint64),
            )
        )

    try:
        result = to_manifold(stone, stone.facets) - to_manifold(wedge, ids)
        out = result.to_mesh64()
        verts = np.asarray(out.vert_properties)[:, :3]
        faces = np.asarray(out.tri_verts, dtype=np.int64)
        face_ids = np.asarray(out.face_id, dtype=np.int64)
    except Exception:  # manifold3d reports failures in several ways; all mean "no stone"
        raise _Refused("cleft_depth", "a cleft that leaves a closed solid") from None
    if not len(faces) or not _closed(faces, len(verts)):
        raise _Refused("cleft_depth", "a cleft that leaves a closed solid")
    kinds += ["cleft", "cleft", "cleft"]
    present = np.unique(face_ids)
    remap = np.full(len(kinds), -1)
    remap[present] = np.arange(len(present))
    if (present == n_kinds + 2).any() or not (present == n_kinds).any():
        raise _Refused("cleft_depth", "a cleft that cuts only the side walls")
    heart = Mesh(verts, faces, remap[face_ids], tuple(kinds[i] for i in present))
    before, after = _kind_counts(stone), _kind_counts(heart)
    for kind, count in before.items():
        if kind != "girdle" and after.get(kind, 0) != count:
            raise _Refused("cleft_depth", f"a cleft that keeps all {count} {kind} facets")
    _require_sizeable(heart)
    return heart


# --- weight ---------------------------------------------------------------------------------
def width_for_carat(
    cut: str, carat: float, density: float, proportions: dict | None = None, *, field: str = "stone"
) -> float:
    """Width (mm) at which ``cut`` with ``proportions`` weighs ``carat`` at ``density`` g/cm3.

    Volume scales with width^3 at fixed proportions, so one unit stone solves it exactly.
    """
    carat = require_range(f"{field}.carat", carat, 1e-4, 1e4, "ct")
    density = require_range(f"{field}.density", density, 0.5, 25.0, "g/cm3")
    unit = build_stone(cut, 1.0, proportions, field=field)
    width = (carat / unit.carat(density)) ** (1.0 / 3.0)
    if not WIDTH_RANGE[0] <= width <= WIDTH_RANGE[1]:
        lo = unit.carat(density) * WIDTH_RANGE[0] ** 3
        hi = unit.carat(density) * WIDTH_RANGE[1] ** 3
        raise JewelError(f"{field}.carat", carat, f"a weight in [{lo:.4g}, {hi:.4g}] ct")
    return float(width)


def trade_carat_estimate(cut: str, width: float, length: float, depth: float) -> float:
    """The diamond trade's weight estimate (mm in, ct out), e.g. round D^2 x depth x 0.0061.

    Factors (by length-to-width ratio where the trade tabulates them) are in data/cuts.json.
    """
    _spec(cut)
    entry = _catalogue_data()["cuts"][cut]["trade_formula"]
    ratio = length / width
    factors = entry["factors"]
    if len(factors) == 1:
        k = factors[0][1]
    else:
        xs = [f[0] for f in factors]
        ys = [f[1] for f in factors]
        k = float(np.interp(ratio, xs, ys))
    if entry["form"] == "mean_diameter_squared":
        d = (width + length) / 2
        return d * d * depth * k
    return length * width * depth * k
