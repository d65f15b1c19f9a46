# SPDX-License-Identifier: GPL-3.0-or-later
"""Metal weight, carat weight and spacing checks of a built jewel.

Metal weight is the volume of the *union* of the metal parts of each alloy, minus the stones
they hold (a seat is cut where a stone sits), times the alloy's density. Summing the volumes of
overlapping parts would count the overlap twice; the union is computed exactly with manifold3d.
Carat weight is each stone's volume times its density over 0.2 g.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import JewelError
from .mesh import Mesh
from .units import carats, grams

SPACING_TOLERANCE_MM = 0.005
"""Spacing below the minimum gap by less than this (5 micrometres, far below what a setter can
measure) is not reported: a faceted girdle's corners stand out of its nominal circle by that
much."""


@dataclass
class MetalWeight:
    metal: str
    name: str
    density: float
    volume_mm3: float
    summed_volume_mm3: float
    """Sum of the parts' own volumes, for comparison (overlaps counted twice)."""
    grams: float
    parts: list[str]


@dataclass
class StoneGroup:
    """Identical stones (same cut, size, proportions and gem) of one part."""

    part: str
    cut: str
    gem: str
    width_mm: float
    length_mm: float
    depth_mm: float
    quantity: int
    carat_each: float
    setting: str | None = None

    @property
    def carat_total(self) -> float:
        return self.carat_each * self.quantity


@dataclass
class Warning:
    kind: str
    parts: list[str]
    message: str
    distance_mm: float | None = None


@dataclass
class Weights:
    metals: list[MetalWeight]
    stones: list[StoneGroup]
    warnings: list[Warning] = field(default_factory=list)


def to_manifold(mesh: Mesh, matrix: np.ndarray | None = None):
    """A manifold3d solid from a closed mesh (optionally transformed by a 4x4 matrix)."""
    import manifold3d

    m = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint64),
        )
    )
    if m.status() != manifold3d.Error.NoError:
        raise JewelError("mesh", str(m.status()), "a closed manifold mesh for the boolean union")
    if matrix is not None:
        m = m.transform(np.asarray(matrix, dtype=np.float64)[:3, :4])
    return m


def union_volume(solids: list, subtract: list | None = None) -> float:
    """Volume of the union of ``solids`` minus the union of ``subtract`` (manifold3d solids).
    Solids of ``subtract`` whose bounding boxes miss the union's are left out (they cannot cut
    it), so each alloy pays only for the stones and metal it touches."""
    import manifold3d

    if not solids:
        return 0.0
    body = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)
    box = np.array(body.bounding_box())
    cutters = [c for c in subtract or () if _boxes_touch(box, np.array(c.bounding_box()))]
    if cutters:
        cutter = manifold3d.Manifold.batch_boolean(cutters, manifold3d.OpType.Add)
        body = manifold3d.Manifold.batch_boolean([body, cutter], manifold3d.OpType.Subtract)
    return float(body.volume())


def _boxes_touch(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two (min xyz, max xyz) boxes overlap or touch (an empty solid's box is NaN or
    inverted and touches nothing)."""
    return bool(np.all(a[:3] <= b[3:]) and np.all(b[:3] <= a[3:]))


def instance_solids(mesh: Mesh, matrices: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
    """One manifold3d solid per instance of ``mesh`` (the mesh is converted once and
    transformed), with each instance's bounding sphere: centres (N, 3) and radii (N,)."""
    base = to_manifold(mesh)
    mats = np.asarray(matrices, dtype=np.float64)
    solids = [base.transform(m[:3, :4]) for m in mats]
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(mesh.vertices - centre, axis=1).max())
    scale = np.linalg.norm(mats[:, :3, :3], ord=2, axis=(1, 2))  # the most any map stretches
    return solids, mats[:, :3, :3] @ centre + mats[:, :3, 3], radius * scale


def disjoint_groups(solids: list, centres: np.ndarray, radii: np.ndarray) -> list:
    """``solids`` inside the spheres (``centres``, ``radii``) joined into groups that cannot
    overlap one another: solids whose spheres touch are joined by a boolean union, group by
    group (connected components of the touching spheres, found with a k-d tree). A pave's
    stones, a gap apart, are mostly groups of one, and cost no boolean."""
    import manifold3d
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    if len(solids) < 2:
        return list(solids)
    c, r = np.asarray(centres, dtype=np.float64), np.asarray(radii, dtype=np.float64)
    pairs = cKDTree(c).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs):
        gap = np.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=1)
        pairs = pairs[gap <= r[pairs[:, 0]] + r[pairs[:, 1]]]
    n = len(solids)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    groups: list[list] = [[] for _ in range(count)]
    for solid, k in zip(solids, label):
        groups[k].append(solid)
    return [g[0] if len(g) == 1 else manifold3d.Manifold.batch_boolean(g, manifold3d.OpType.Add) for g in groups]


def jewel_weights(jewel, min_gap: float | None = None) -> Weights:
    """Weights and warnings of a :class:`~.build.BuiltJewel`."""
    from . import catalogue

    stone_solids, centres, radii = [], [], []
    groups: list[StoneGroup] = []
    for part in jewel.parts:
        if part.role != "stone":
            continue
        gem = catalogue.stone(part.material)
        stone = part.stone
        mats = part.world_matrices()
        solids, c, r = instance_solids(part.mesh, mats)
        stone_solids.extend(solids)
        centres.append(c)
        radii.append(r)
        groups.append(
            StoneGroup(
                part.id,
                stone.cut,
                part.material,
                stone.width,
                stone.length,
                stone.depth,
                len(mats),
                carats(stone.volume(), gem.density),
                part.setting,
            )
        )
    stones = disjoint_groups(stone_solids, np.concatenate(centres), np.concatenate(radii)) if stone_solids else []
    stone_boxes = np.array([g.bounding_box() for g in stones]).reshape(-1, 6)
    # Alloys in order of decreasing volume; each subtracts the stones and the alloys before it,
    # so where two alloys overlap (a platinum head sunk into a gold band) the overlap is
    # counted once, for the larger piece, and the total is the volume of the union of all metal.
    by_metal: dict[str, list] = {}
    for p in jewel.parts:
        if p.role == "metal":
            by_metal.setdefault(p.material, []).append(p)
    summed = {k: sum(p.mesh.volume() * len(p.world_matrices()) for p in ps) for k, ps in by_metal.items()}
    metals: list[MetalWeight] = []
    counted: list = []
    for key in sorted(by_metal, key=lambda k: (-summed[k], k)):
        metal = catalogue.metal(key)
        parts = by_metal[key]
        solids = [s for p in parts if len(p.mesh.faces) for s in instance_solids(p.mesh, p.world_matrices())[0]]
        volume = union_volume(solids, _composed_near(stones, stone_boxes, solids) + counted)
        counted.extend(solids)
        metals.append(
            MetalWeight(
                key, metal.name, metal.density, volume, summed[key], grams(volume, metal.density), [p.id for p in parts]
            )
        )
    gap = jewel.min_gap if min_gap is None else min_gap
    return Weights(metals, groups, spacing_warnings(jewel, gap))


def _composed_near(groups: list, boxes: np.ndarray, solids: list) -> list:
    """The stone groups whose boxes touch the box of ``solids``, composed into one solid (they
    cannot overlap one another), or nothing."""
    import manifold3d

    if not groups or not solids:
        return []
    own = np.array([s.bounding_box() for s in solids])
    box = np.concatenate([own[:, :3].min(axis=0), own[:, 3:].max(axis=0)])
    near = [g for g, b in zip(groups, boxes) if _boxes_touch(box, b)]
    return [manifold3d.Manifold.compose(near)] if near else []


def stone_discs(jewel):
    """Every stone's world girdle centre (N, 3), bounding girdle radius (N,), owning part id,
    and world girdle outline (N, k, 3)."""
    centres, radii, owners, outlines = [], [], [], []
    for part in jewel.parts:
        if part.role != "stone":
            continue
        outline = np.column_stack([part.stone.outline, np.zeros(len(part.stone.outline))])
        radius = float(np.linalg.norm(outline, axis=1).max())
        mats = part.world_matrices()
        centres.append(mats[:, :3, 3])
        radii.append(np.full(len(mats), radius))
        outlines.append(np.einsum("nij,kj->nki", mats[:, :3, :3], outline) + mats[:, None, :3, 3])
        owners.extend(f"{part.id}[{i}]" if len(mats) > 1 else part.id for i in range(len(mats)))
    if not centres:
        return np.zeros((0, 3)), np.zeros(0), [], np.zeros((0, 0, 3))
    k = max(o.shape[1] for o in outlines)
    outlines = [o if o.shape[1] == k else o[:, np.linspace(0, o.shape[1] - 1, k).astype(int)] for o in outlines]
    return np.concatenate(centres), np.concatenate(radii), owners, np.concatenate(outlines)


_PAIRS_PER_CHUNK = 256
"""Candidate stone pairs measured at once by :func:`_clearances` (memory: pairs x k x k x 3)."""


def _clearances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Girdle-to-girdle distances of pairs of world outlines ``a[p]``, ``b[p]`` (P, k, 3);
    negative where the two overlap (a girdle point near the other's plane inside its outline).
    All pairs at once, in chunks of :data:`_PAIRS_PER_CHUNK`."""
    out = np.empty(len(a))
    for lo in range(0, len(a), _PAIRS_PER_CHUNK):
        sl = slice(lo, lo + _PAIRS_PER_CHUNK)
        d = _nearest_distance(a[sl], b[sl])
        overlap = _reaches_into(a[sl], b[sl], d) | _reaches_into(b[sl], a[sl], d)
        out[sl] = np.where(overlap, -d, d)
    return out


def _nearest_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,): the least distance between a point of ``a[p]`` and one of ``b[p]`` (P, k, 3). The
    nearest pair is found from |a|^2 + |b|^2 - 2 a.b (one matrix product per pair), and its
    distance is then measured directly (no cancellation)."""
    sq = (
        np.einsum("pkj,pkj->pk", a, a)[:, :, None]
        + np.einsum("pkj,pkj->pk", b, b)[:, None, :]
        - 2.0 * a @ b.transpose(0, 2, 1)
    )
    flat = sq.reshape(len(a), -1).argmin(axis=1)
    i, j = np.divmod(flat, b.shape[1])
    rows = np.arange(len(a))
    return np.linalg.norm(a[rows, i] - b[rows, j], axis=1)


def _reaches_into(inner: np.ndarray, outer: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(P,): whether a point of ``inner[p]`` within ``d[p] / 2`` of the plane of ``outer[p]``
    lies inside that outline (the girdle reaches into the other's disc)."""
    origin = outer.mean(axis=1, keepdims=True)
    u = outer[:, 0] - origin[:, 0]
    v = outer[:, outer.shape[1] // 4] - origin[:, 0]
    normal = np.cross(u, v)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    e1 = u / np.linalg.norm(u, axis=1, keepdims=True)
    e2 = np.cross(normal, e1)
    rel = inner - origin
    near = np.abs(np.einsum("pkj,pj->pk", rel, normal)) < np.maximum(0.5 * d, 1e-6)[:, None]
    rim = outer - origin
    poly = np.stack([np.einsum("pkj,pj->pk", rim, e1), np.einsum("pkj,pj->pk", rim, e2)], -1)
    pts = np.stack([np.einsum("pkj,pj->pk", rel, e1), np.einsum("pkj,pj->pk", rel, e2)], -1)
    # only points within the outline's circumradius can lie inside it: side by side, a few
    pair, k = np.nonzero(near & ((pts**2).sum(-1) <= (poly**2).sum(-1).max(axis=1)[:, None]))
    hit = np.zeros(len(inner), dtype=bool)
    hit[pair[_inside(poly[pair], pts[pair, k][:, None, :])[:, 0]]] = True
    return hit


def _inside(poly: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Which of ``points`` (..., n, 2) lie inside the polygon ``poly`` (..., k, 2) (even-odd
    rule); leading axes are batches."""
    x, y = poly[..., None, :, 0], poly[..., None, :, 1]
    x2, y2 = np.roll(x, -1, axis=-1), np.roll(y, -1, axis=-1)
    px, py = points[..., :, None, 0], points[..., :, None, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        crosses = ((y > py) != (y2 > py)) & (px < (x2 - x) * (py - y) / (y2 - y) + x)
    return crosses.sum(axis=-1) % 2 == 1


def spacing_warnings(jewel, gap: float) -> list[Warning]:
    """Stones that overlap or sit closer than ``gap``. Candidate pairs come from a k-d tree
    over the girdles' bounding spheres (:func:`.scatter.spacing_violations`, not all pairs);
    each candidate is then measured exactly between the two girdle outlines, so an elongated
    stone does not raise false warnings."""
    from .scatter import spacing_violations

    centres, radii, owners, outlines = stone_discs(jewel)
    pairs = spacing_violations(centres, radii, gap)
    out = []
    for (a, b), clearance in zip(pairs, _clearances(outlines[pairs[:, 0]], outlines[pairs[:, 1]])):
        clearance = float(clearance)
        if clearance < 0 or clearance < 1e-9:
            out.append(
                Warning("overlap", [owners[a], owners[b]], f"stones {owners[a]} and {owners[b]} overlap", clearance)
            )
        elif clearance < gap - SPACING_TOLERANCE_MM:
            out.append(
                Warning(
                    "spacing",
                    [owners[a], owners[b]],
                    f"stones {owners[a]} and {owners[b]} are {clearance:.3f} mm apart " f"(minimum gap {gap:g} mm)",
                    clearance,
                )
            )
    return out
