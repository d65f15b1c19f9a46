# SPDX-License-Identifier: GPL-3.0-or-later
"""Triangle meshes as plain numpy data, with the checks every generated part must pass.

A :class:`Mesh` is what every builder in the domain returns: vertices in millimetres, triangles
wound counter-clockwise seen from outside, and optionally a facet id per triangle (the planar
facet of a cut stone that the triangle belongs to) with a name for each facet's kind.

The construction helpers here (sweeps, prisms, convex polytopes from half-spaces) produce closed,
manifold, outward-oriented meshes by construction; :func:`check` verifies it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import JewelError


@dataclass
class Mesh:
    vertices: np.ndarray
    """(n, 3) float64, millimetres."""
    faces: np.ndarray
    """(m, 3) int64 vertex indices, counter-clockwise seen from outside."""
    facets: np.ndarray | None = None
    """(m,) int64: id of the planar facet each triangle belongs to, or None."""
    facet_kinds: tuple[str, ...] = field(default_factory=tuple)
    """Kind of each facet id (``"table"``, ``"bezel"``, ``"girdle"``, ...)."""

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if self.facets is not None:
            self.facets = np.ascontiguousarray(self.facets, dtype=np.int64).reshape(-1)

    # --- measures -------------------------------------------------------------------------
    def volume(self) -> float:
        """Signed volume in mm^3 (positive for an outward-oriented closed mesh)."""
        a, b, c = (self.vertices[self.faces[:, i]] for i in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def area(self) -> float:
        a, b, c = (self.vertices[self.faces[:, i]] for i in range(3))
        return float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum() / 2.0)

    def bounds(self) -> np.ndarray:
        """(2, 3): minimum and maximum corner."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    def face_normals(self) -> np.ndarray:
        a, b, c = (self.vertices[self.faces[:, i]] for i in range(3))
        n = np.cross(b - a, c - a)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(length > 0, length, 1.0)

    def facet_count(self, kinds: set[str] | None = None) -> int:
        """Number of distinct facets present (optionally only those of the given kinds)."""
        if self.facets is None:
            return 0
        ids = np.unique(self.facets)
        if kinds is None:
            return int(ids.size)
        return int(sum(1 for i in ids if self.facet_kinds[i] in kinds))

    # --- transforms -----------------------------------------------------------------------
    def transformed(self, matrix: np.ndarray) -> Mesh:
        """This mesh under a 4x4 affine ``matrix`` (orientation kept if it mirrors)."""
        matrix = np.asarray(matrix, dtype=np.float64)
        v = self.vertices @ matrix[:3, :3].T + matrix[:3, 3]
        faces = self.faces if np.linalg.det(matrix[:3, :3]) > 0 else self.faces[:, ::-1]
        return Mesh(v, faces.copy(), self.facets, self.facet_kinds)

    def translated(self, offset) -> Mesh:
        return Mesh(self.vertices + np.asarray(offset, float), self.faces, self.facets, self.facet_kinds)


def concatenate(meshes: list[Mesh]) -> Mesh:
    """One mesh holding all of ``meshes`` as separate shells (facet ids renumbered)."""
    meshes = [m for m in meshes if len(m.faces)]
    if not meshes:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets)])
    vertices = np.concatenate([m.vertices for m in meshes])
    if all(m.facets is not None for m in meshes):
        facet_offsets = np.cumsum([0] + [len(m.facet_kinds) for m in meshes[:-1]])
        facets = np.concatenate([m.facets + o for m, o in zip(meshes, facet_offsets)])
        kinds = tuple(k for m in meshes for k in m.facet_kinds)
        return Mesh(vertices, faces, facets, kinds)
    return Mesh(vertices, faces)


def weld(mesh: Mesh, tolerance: float = 1e-9) -> Mesh:
    """Merge vertices closer than ``tolerance`` (relative to the mesh size) and drop the
    triangles that collapse."""
    if not len(mesh.vertices):
        return mesh
    size = float(np.ptp(mesh.vertices, axis=0).max()) or 1.0
    keys = np.round(mesh.vertices / (tolerance * size)).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    faces = inverse[mesh.faces]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    facets = mesh.facets[keep] if mesh.facets is not None else None
    return Mesh(mesh.vertices[first], faces[keep], facets, mesh.facet_kinds)


# --- checks -------------------------------------------------------------------------------
@dataclass
class MeshReport:
    finite: bool
    closed: bool
    """Every directed edge has exactly one opposite twin: watertight and consistently wound."""
    vertex_manifold: bool
    """The triangles around every vertex form a single fan."""
    degenerate_faces: int
    volume: float
    shells: int

    @property
    def ok(self) -> bool:
        return self.finite and self.closed and self.vertex_manifold and self.degenerate_faces == 0 and self.volume > 0

    def problems(self) -> list[str]:
        out = []
        if not self.finite:
            out.append("non-finite vertex")
        if not self.closed:
            out.append("not watertight or inconsistently wound")
        if not self.vertex_manifold:
            out.append("non-manifold vertex")
        if self.degenerate_faces:
            out.append(f"{self.degenerate_faces} degenerate triangles")
        if not self.volume > 0:
            out.append(f"volume {self.volume:g} is not positive (normals inward?)")
        return out


def check(mesh: Mesh, area_tolerance: float = 1e-12) -> MeshReport:
    """Topological and numerical health of a mesh that is meant to be a closed solid."""
    v, f = mesh.vertices, mesh.faces
    finite = bool(np.isfinite(v).all()) and len(f) > 0
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = max(len(v), 1)
    code = directed[:, 0] * n + directed[:, 1]
    twin = directed[:, 1] * n + directed[:, 0]
    unique, counts = np.unique(code, return_counts=True)
    closed = bool(len(f)) and bool((counts == 1).all()) and bool(np.isin(twin, unique).all())
    manifold, shells = _vertex_fans(f, len(v)) if closed else (False, 0)
    a, b, c = (v[f[:, i]] for i in range(3)) if len(f) else (np.zeros((0, 3)),) * 3
    doubled_area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    scale = float(np.ptp(v, axis=0).max()) ** 2 if len(v) else 1.0
    degenerate = int((doubled_area <= area_tolerance * scale).sum())
    volume = mesh.volume() if finite else float("nan")
    return MeshReport(finite, closed, manifold, degenerate, volume, shells)


def _vertex_fans(faces: np.ndarray, n_vertices: int) -> tuple[bool, int]:
    """Whether each used vertex has a single fan of triangles, and the number of shells."""
    # Around vertex p, triangle (p, q, r) links q -> r. In a closed manifold the links of p form
    # exactly one cycle; several cycles mean a pinched (non-manifold) vertex.
    corners = np.concatenate([faces, faces[:, [1, 2, 0]], faces[:, [2, 0, 1]]])
    order = np.lexsort((corners[:, 1], corners[:, 0]))
    corners = corners[order]
    p, q, r = corners[:, 0], corners[:, 1], corners[:, 2]
    # successor of link (p, q->r) is the link (p, r->s): find it by searching (p, r) among (p, q).
    keys = p * n_vertices + q
    nxt = np.searchsorted(keys, p * n_vertices + r)
    nxt = np.clip(nxt, 0, len(keys) - 1)
    if not (keys[nxt] == p * n_vertices + r).all():
        return False, 0
    # Count cycles of the permutation `nxt`, per vertex.
    seen = np.zeros(len(nxt), dtype=bool)
    cycles_per_vertex = np.zeros(n_vertices, dtype=np.int64)
    for start in range(len(nxt)):
        if seen[start]:
            continue
        cycles_per_vertex[p[start]] += 1
        i = start
        while not seen[i]:
            seen[i] = True
            i = nxt[i]
    used = np.unique(faces)
    manifold = bool((cycles_per_vertex[used] == 1).all())
    return manifold, _shell_count(faces, n_vertices)


def _shell_count(faces: np.ndarray, n_vertices: int) -> int:
    parent = np.arange(n_vertices)

    def find(x):
        root = x
        while parent[root] != root:
            root = parent[root]
        while parent[x] != root:
            parent[x], x = root, parent[x]
        return root

    for a, b, c in faces:
        ra, rb, rc = find(a), find(b), find(c)
        parent[rb] = ra
        parent[find(rc)] = ra
    return len({find(x) for x in np.unique(faces)})


def require_solid(mesh: Mesh, what: str) -> Mesh:
    """Return ``mesh`` if it is a healthy closed solid, else raise :class:`JewelError`."""
    report = check(mesh)
    if not report.ok:
        raise JewelError(what, "; ".join(report.problems()), "a closed, manifold solid")
    return mesh


# --- construction -------------------------------------------------------------------------
def triangulate_polygon(polygon: np.ndarray) -> np.ndarray:
    """Ear-clipping triangulation of a simple polygon given counter-clockwise, (k, 2): the
    best-shaped ear (largest smallest angle) first and, should a flat triangle remain at the end
    (collinear vertices), other ear orders until none is flat.

    Returns (k - 2, 3) indices into ``polygon``, counter-clockwise.
    """
    pts = np.asarray(polygon, dtype=np.float64)
    if signed_area(pts) < 0:
        raise ValueError("polygon must be counter-clockwise")
    scale = float(np.ptp(pts, axis=0).max()) or 1.0
    rng = np.random.default_rng(0)
    best = None
    for attempt in range(40):
        tris = _ear_clip(pts, rng if attempt else None)
        a, b, c = pts[tris[:, 0]], pts[tris[:, 1]], pts[tris[:, 2]]
        area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        worst = float(area.min())
        if best is None or worst > best[0]:
            best = (worst, tris)
        if worst > 1e-9 * scale * scale:
            break
    return best[1]


def _ear_clip(pts: np.ndarray, rng) -> np.ndarray:
    index = list(range(len(pts)))
    tris = []
    scale = float(np.ptp(pts, axis=0).max()) or 1.0
    while len(index) > 3:
        k = len(index)
        best, best_q = None, -1.0
        for j in range(k):
            i0, i1, i2 = index[j - 1], index[j], index[(j + 1) % k]
            a, b, c = pts[i0], pts[i1], pts[i2]
            cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
            if cross <= 1e-12 * scale * scale:
                continue  # reflex or flat corner
            others = [i for i in index if i not in (i0, i1, i2)]
            if others and _points_in_triangle(pts[others], a, b, c).any():
                continue
            quality = min(_angle(a, b, c), _angle(b, c, a), _angle(c, a, b))
            if rng is not None:
                quality = rng.random()
            if quality > best_q:
                best, best_q = j, quality
        if best is None:  # numerically flat leftovers
            best = 1
        j = best
        tris.append((index[j - 1], index[j], index[(j + 1) % len(index)]))
        del index[j]
    tris.append(tuple(index))
    return np.array(tris, dtype=np.int64)


def _angle(a, b, c) -> float:
    u, v = b - a, c - a
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    if nu < 1e-300 or nv < 1e-300:
        return 0.0
    return float(np.arccos(np.clip(np.dot(u, v) / (nu * nv), -1.0, 1.0)))


def star_centre(polygon: np.ndarray):
    """A point from which the CCW ``polygon`` is strictly star-shaped (every vertex seen at a
    strictly increasing angle), trying the origin and the centroid; None if neither works."""
    polygon = np.asarray(polygon, dtype=np.float64)
    size = float(np.ptp(polygon, axis=0).max()) or 1.0
    for c in (np.zeros(2), polygon.mean(axis=0)):
        d = polygon - c
        nxt = np.roll(d, -1, axis=0)
        cross = d[:, 0] * nxt[:, 1] - d[:, 1] * nxt[:, 0]
        dot = np.einsum("ij,ij->i", d, nxt)
        turn = np.arctan2(cross, dot)
        if (cross > 1e-10 * size * size).all() and abs(turn.sum() - 2 * np.pi) < 1e-6:
            return c
    return None


def _cross2(a, b):
    return a[0] * b[1] - a[1] * b[0]


def signed_area(pts: np.ndarray) -> float:
    """Area of a 2D polygon (k, 2), positive when counter-clockwise."""
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _points_in_triangle(p, a, b, c):
    def side(u, v):
        return (v[0] - u[0]) * (p[:, 1] - u[1]) - (v[1] - u[1]) * (p[:, 0] - u[0])

    return (side(a, b) >= 0) & (side(b, c) >= 0) & (side(c, a) >= 0)


def sweep(
    profile: np.ndarray,
    origins: np.ndarray,
    u_axes: np.ndarray,
    v_axes: np.ndarray,
    closed: bool,
    scales: np.ndarray | None = None,
    fan_caps: bool = False,
) -> Mesh:
    """Sweep a closed 2D ``profile`` (k, 2) along a path of frames.

    Profile point (s, t) at path station i sits at ``origins[i] + s*u_axes[i] + t*v_axes[i]``
    (times ``scales[i]`` if given). A closed path makes a torus-like tube; an open path is capped
    at both ends, by an ear-clipped polygon or, with ``fan_caps`` and a star-shaped profile
    (:func:`star_centre`: convex, or sampled along rays), by a fan from an added centre vertex
    (no thin triangles). The result is oriented outward whatever the winding of the inputs.
    """
    profile = np.asarray(profile, dtype=np.float64)
    if signed_area(profile) < 0:
        profile = profile[::-1]
    origins = np.asarray(origins, dtype=np.float64)
    u_axes, v_axes = np.asarray(u_axes, dtype=np.float64), np.asarray(v_axes, dtype=np.float64)
    k, stations = len(profile), len(origins)
    s = profile[:, 0][None, :, None]
    t = profile[:, 1][None, :, None]
    scale = 1.0 if scales is None else np.asarray(scales, float)[:, None, None]
    rings = origins[:, None, :] + scale * (s * u_axes[:, None, :] + t * v_axes[:, None, :])
    vertices = rings.reshape(-1, 3)
    faces = []
    segments = stations if closed else stations - 1
    j = np.arange(k)
    for i in range(segments):
        a = i * k + j
        b = i * k + (j + 1) % k
        c = ((i + 1) % stations) * k + (j + 1) % k
        d = ((i + 1) % stations) * k + j
        faces.append(np.stack([a, b, c], axis=1))
        faces.append(np.stack([a, c, d], axis=1))
    centre = star_centre(profile) if fan_caps and not closed else None
    if centre is not None:
        n = len(vertices)
        s0 = 1.0 if scales is None else float(np.asarray(scales, float)[0])
        s1 = 1.0 if scales is None else float(np.asarray(scales, float)[-1])
        caps = [
            origins[0] + s0 * (centre[0] * u_axes[0] + centre[1] * v_axes[0]),
            origins[-1] + s1 * (centre[0] * u_axes[-1] + centre[1] * v_axes[-1]),
        ]
        vertices = np.vstack([vertices, caps])
        last = (stations - 1) * k
        faces += [
            np.stack([np.full(k, n), (j + 1) % k, j], axis=1),
            np.stack([np.full(k, n + 1), last + j, last + (j + 1) % k], axis=1),
        ]
    elif not closed:
        cap = triangulate_polygon(profile)
        faces.append(cap[:, ::-1])  # start cap
        faces.append(cap + (stations - 1) * k)  # end cap
    mesh = Mesh(vertices, np.concatenate(faces))
    if mesh.volume() < 0:
        mesh.faces = mesh.faces[:, ::-1].copy()
    return mesh


def prism(polygon: np.ndarray, z0: float, z1: float, fan_caps: bool = False) -> Mesh:
    """Extrude a simple 2D polygon (k, 2) from height ``z0`` to ``z1`` (``fan_caps``: see
    :func:`sweep`)."""
    origins = np.array([[0.0, 0.0, z0], [0.0, 0.0, z1]])
    ex = np.tile([1.0, 0.0, 0.0], (2, 1))
    ey = np.tile([0.0, 1.0, 0.0], (2, 1))
    return sweep(polygon, origins, ex, ey, closed=False, fan_caps=fan_caps)


def circle(radius: float, segments: int, phase: float = 0.0) -> np.ndarray:
    """(segments, 2) points of a counter-clockwise circle."""
    a = phase + np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    return np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)


def cylinder(radius: float, z0: float, z1: float, segments: int = 24) -> Mesh:
    return prism(circle(radius, segments), z0, z1)


def convex_hull(points: np.ndarray) -> Mesh:
    """Closed convex hull of ``points`` (uses scipy's Qhull)."""
    from scipy.spatial import ConvexHull

    points = np.asarray(points, dtype=np.float64)
    hull = ConvexHull(points)
    used, faces = np.unique(hull.simplices, return_inverse=True)
    mesh = Mesh(points[used], faces.reshape(-1, 3))
    centre = mesh.vertices.mean(axis=0)
    # Orient each triangle outward individually (Qhull does not guarantee winding).
    a, b, c = (mesh.vertices[mesh.faces[:, i]] for i in range(3))
    outward = np.einsum("ij,ij->i", np.cross(b - a, c - a), a - centre) >= 0
    mesh.faces[~outward] = mesh.faces[~outward][:, ::-1]
    return mesh


def polytope(
    normals: np.ndarray, offsets: np.ndarray, kinds: list[str], what: str = "stone", tolerance: float = 1e-7
) -> Mesh:
    """The convex solid ``{x : normals[i] . x <= offsets[i]}`` with one facet id per plane.

    Every face of the result lies on one of the planes; ``kinds[i]`` names plane i. Planes that
    end up not touching the solid simply contribute no facet. Raises :class:`JewelError` (field
    ``what``) if the half-spaces enclose no volume or an unbounded one.
    """
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection, QhullError

    normals = np.asarray(normals, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    length = np.linalg.norm(normals, axis=1)
    normals, offsets = normals / length[:, None], offsets / length
    # Chebyshev centre: the interior point farthest from every plane.
    c = np.zeros(4)
    c[3] = -1.0
    a_ub = np.hstack([normals, np.ones((len(normals), 1))])
    res = linprog(c, A_ub=a_ub, b_ub=offsets, bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if res.status != 0 or res.x[3] <= 0:
        raise JewelError(what, "proportions", "proportions that enclose a solid")
    centre, radius = res.x[:3], res.x[3]
    try:
        hs = HalfspaceIntersection(np.hstack([normals, -offsets[:, None]]), centre)
    except QhullError:
        raise JewelError(what, "proportions", "proportions that enclose a solid") from None
    mesh = weld(convex_hull(hs.intersections), tolerance)
    # Facet of each triangle: the plane its centroid lies on (smallest distance).
    tri = mesh.vertices[mesh.faces]
    centroids = tri.mean(axis=1)
    distance = np.abs(centroids @ normals.T - offsets[None, :])
    normals_f = mesh.face_normals()
    distance += (1.0 - normals_f @ normals.T) * radius  # break ties between touching planes
    facets = distance.argmin(axis=1)
    # Compact facet ids to the planes actually present, keeping the plane order.
    present = np.unique(facets)
    remap = np.full(len(normals), -1)
    remap[present] = np.arange(len(present))
    return Mesh(mesh.vertices, mesh.faces, remap[facets], tuple(kinds[i] for i in present))


def facet_polygons(mesh: Mesh) -> list[np.ndarray]:
    """Faces of ``mesh`` as polygons: one vertex loop per planar facet where the facet's
    triangles have a single boundary loop, otherwise its triangles one by one.

    The loops keep the triangles' winding (counter-clockwise seen from outside).
    """
    if mesh.facets is None:
        return list(mesh.faces)
    polygons: list[np.ndarray] = []
    order = np.argsort(mesh.facets, kind="stable")
    bounds = np.flatnonzero(np.diff(mesh.facets[order])) + 1
    for group in np.split(order, bounds):
        tris = mesh.faces[group]
        if len(tris) == 1:
            polygons.append(tris[0])
            continue
        edges = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
        inner = {(a, b) for a, b in edges} & {(b, a) for a, b in edges}
        boundary = [(a, b) for a, b in edges if (a, b) not in inner]
        nxt = dict(boundary)
        if len(nxt) != len(boundary):
            polygons.extend(tris)
            continue
        start = boundary[0][0]
        loop, v = [start], nxt[start]
        while v != start and len(loop) <= len(boundary):
            loop.append(v)
            v = nxt.get(v, start)
        if len(loop) != len(boundary):
            polygons.extend(tris)  # holes or several loops: keep triangles
            continue
        polygons.append(np.array(loop))
    return polygons


def convex_planes(vertices, polygons, tolerance: float = 1e-6) -> tuple[np.ndarray | None, str]:
    """The planes ``n . x <= d`` (``(k, 4)``: unit outward normal and offset, one per distinct
    plane) of a closed convex polyhedron given by its planar polygons (vertex index loops,
    counter-clockwise seen from outside), and ``""``; or ``(None, why)`` when it is not one: a
    polygon that is not planar or has no area, a vertex outside some facet's plane (not convex),
    fewer than four planes (no volume). ``tolerance`` is relative to the polyhedron's size.

    A cut stone is such a polyhedron (an intersection of facet half-spaces): a ray inside it
    leaves through the nearest plane it heads towards."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if not len(v):
        return None, "no vertices"
    size = float(np.ptp(v, axis=0).max())
    if not np.isfinite(size) or size <= 0:
        return None, "no extent"
    tol = tolerance * size
    loops = [np.asarray(loop, dtype=np.int64) for loop in polygons]
    count = len(loops)
    normals, offsets, spread = np.empty((count, 3)), np.empty(count), np.empty(count)
    lengths = np.array([len(loop) for loop in loops])
    for n_sides in np.unique(lengths):  # the polygons of one size at once
        which = np.flatnonzero(lengths == n_sides)
        p = v[np.stack([loops[k] for k in which])]
        normals[which] = np.cross(p, np.roll(p, -1, axis=1)).sum(axis=1)  # Newell: the area vectors
    area = np.linalg.norm(normals, axis=1)
    flat = ~(area > tol * tol)
    normals /= np.where(flat, 1.0, area)[:, None]
    for n_sides in np.unique(lengths):
        which = np.flatnonzero(lengths == n_sides)
        d = np.einsum("pli,pi->pl", v[np.stack([loops[k] for k in which])], normals[which])
        offsets[which], spread[which] = d.mean(axis=1), np.ptp(d, axis=1)
    bad = np.flatnonzero(flat | (spread > 2 * tol))
    if len(bad):
        k = int(bad[0])
        if flat[k]:
            return None, f"polygon {k} has no area"
        return None, f"polygon {k} is not planar ({float(spread[k]) / size:.2g} of the size)"
    # one plane per distinct plane, in the polygons' order: a polygon is kept unless an earlier
    # kept one lies in its plane
    same = (normals @ normals.T > 1 - 1e-9) & (np.abs(offsets[:, None] - offsets[None, :]) <= tol)
    kept = np.zeros(count, bool)
    for k in range(count):
        kept[k] = not np.any(same[k, :k] & kept[:k])
    if kept.sum() < 4:
        return None, f"{int(kept.sum())} planes bound no volume"
    table = np.column_stack([normals[kept], offsets[kept]])
    outside = float((v @ table[:, :3].T - table[:, 3]).max())
    if outside > tol:
        return None, f"not convex (a vertex {outside / size:.2g} of the size outside a facet's plane)"
    return table, ""
