# SPDX-License-Identifier: GPL-3.0-or-later
"""Visual hull: conservative voxel carving, marching cubes, pymeshlab cleanup, xatlas atlas.

**Carving** (``carving="subpixel"``, the default). A regular grid of nodes ``h`` apart covers
the volume; ``resolution`` is the number of voxels along the longest side of the box (default
64). At every node the *signed distance* of its projection to each view's silhouette outline
is sampled bilinearly from that view's distance transforms (sub-pixel; the outline
:data:`OUTLINE_PX` outside the outermost foreground pixel centres), scaled from pixels to mm at the node's
depth; the field ``phi`` is its maximum over the views and the hull is ``phi <= level``,
``level`` a guard of 0.25 px outside the outline (the outline is known to half a pixel).
Marching cubes on ``phi`` puts the surface between nodes to a fraction of a voxel, instead of
on voxel faces. Conservative by check: if the mesh does not cover every silhouette (coarse
grids round corners off), the surface moves out by quarter voxels, first only at the nodes
seen on the uncovered pixels, then (if that stops helping) everywhere. Parts thinner
than the node spacing (a wire between nodes, every node far from it) are kept by the
footprint test below: nodes it keeps with no node inside the level set within one voxel are
set inside, so carving never erases a wire. Nodes projecting outside an image are unknown
there and not cut by that view (a silhouette touching the border cannot cut the jewel).

``carving="footprint"`` (the former default) keeps a voxel unless its centre projects farther
than ``r + 0.75`` px from a silhouette, ``r`` the projected radius of its bounding sphere -
covering, but 1-2 px too fat everywhere (Cycles brooch, 128 px, 46 views, 64 voxels: IoU with
the true mesh 0.39 against 0.535 subpixel, with its exact visual hull 0.64 against 0.87);
meshed at iso ``level`` 0.3. ``carving="centre"``: the classic centre test, iso
0.5, tighter but not covering (comparison only).

What no carving can do: a ring of views about one axis never sees into concavities that no
view ray grazes (the brooch's plate beside its crystal, the seam of a gem's crown); the
*exact* visual hull of the true mesh from the same views
(:func:`jewel_mirror.turntable.evaluate.exact_visual_hull`) bounds the IoU with the true mesh
(measured: 0.56..0.62 for the upright crystal brooch over +-90 degrees at 0..45 degrees of
elevation, 0.62 at the default 20; 0.81..0.88 for the synthetic gem, 0.89 at 128 px and 20) -
``benchmarks/bench_turntable.py`` reports both.

**Cleanup** (pymeshlab): drop components smaller than ``min_component`` of the diagonal, close
holes, Taubin smoothing (no shrinking), quadric decimation to ``triangles``. Afterwards the
coverage of every silhouette by the mesh's projection is measured; if cleanup lost coverage
(e.g. removed a wire), it is redone without component removal and smoothing, then skipped -
and the result says so (``HullResult.notes``). An empty hull is an error, never passed on.

**Atlas**: xatlas charts packed at ``atlas_size`` texels with 2-texel padding.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..domain.errors import JewelError
from .camera import project


@dataclass
class Grid:
    occupancy: np.ndarray  # (nx, ny, nz) bool
    origin: np.ndarray  # centre of voxel (0, 0, 0), mm
    h: float  # voxel edge, mm

    def centres(self, idx=None) -> np.ndarray:
        if idx is None:
            idx = np.argwhere(self.occupancy)
        return self.origin + idx * self.h

    def nodes(self) -> np.ndarray:
        """Every node's centre (n, 3), in the order of ``occupancy.ravel()``."""
        return self.centres(np.indices(self.occupancy.shape).reshape(3, -1).T)


def make_grid(volume: dict, resolution: int) -> Grid:
    c = np.asarray(volume["center"], float)
    size = np.broadcast_to(np.asarray(volume["size"], float), (3,)).astype(float)
    h = float(size.max()) / resolution
    n = np.maximum(np.ceil(size / h).astype(int), 1)
    origin = c - (n - 1) * h / 2
    return Grid(np.ones(tuple(n), bool), origin, h)


def carve(
    sils,
    Ps,
    volume: dict,
    resolution: int = 64,
    margin: float = 0.75,
    grid: Grid | None = None,
    outside_keeps: bool = True,
    conservative: bool = True,
) -> Grid:
    """Conservative carving of ``grid`` (or a new one over ``volume``) by the silhouettes
    (``conservative=False``: the classic centre test, a voxel survives when its centre projects
    inside every silhouette - tighter, may lose thin parts; for comparison only)."""
    import cv2

    g = grid or make_grid(volume, resolution)
    occ = g.occupancy.copy()
    idx = np.argwhere(occ)
    X = g.origin + idx * g.h
    alive = np.ones(len(X), bool)
    for sil, P in zip(sils, Ps):
        if not alive.any():
            break
        h_img, w_img = sil.shape
        dist = cv2.distanceTransform((~sil).astype(np.uint8), cv2.DIST_L2, 5)
        uv, z = project(P, X[alive])
        r = _footprint(P, z, g.h) + margin if conservative else np.full(len(z), 0.0)
        col = np.round(uv[:, 0]).astype(np.int64)
        row = np.round(uv[:, 1]).astype(np.int64)
        inside = (z > 0) & (col >= 0) & (col < w_img) & (row >= 0) & (row < h_img)
        keep = np.full(len(uv), bool(outside_keeps))
        keep[inside] = dist[row[inside], col[inside]] <= r[inside]
        sub = np.nonzero(alive)[0]
        alive[sub[~keep]] = False
    occ[:] = False
    occ[tuple(idx[alive].T)] = True
    return Grid(occ, g.origin, g.h)


def _footprint(P, z, h):
    """Projected radius (px) of a voxel's bounding sphere at depth z, from the focal length in P."""
    # P = K [R | t]: the first row's norm over its direction is fx (square pixels, no skew)
    M = P[:, :3]
    f = float(np.linalg.norm(M[0] - M[2] * (M[2] @ M[0]) / (M[2] @ M[2]))) / float(np.linalg.norm(M[2]))
    return f * h * 0.8660254 / np.maximum(z, 1e-9)


OUTLINE_PX = 0.3
"""Where the outline of a segmented silhouette lies, px outside its outermost foreground pixel
centres. 0.5 for a mask of pixel centres (a rasterised mesh); a segmentation at a difference
threshold also takes in pixels the jewel covers only partly (at threshold 0.08 against a
contrast of ~0.6, from ~13 % coverage: ~0.37 px beyond the edge), so its outline is nearer.
Measured on the Cycles brooch, 128 px, 46 views, 64 voxels: IoU with the exact visual hull
0.858 / 0.891 / 0.913 at 0.5 / 0.3 / 0.1 px (guard 0.25 px), all covering; 0.3 keeps a margin."""


def signed_distance(sil: np.ndarray, outline_px: float = 0.5) -> np.ndarray:
    """Sub-pixel signed distance (px) to a silhouette's outline, negative inside, the outline
    ``outline_px`` outside the outermost foreground pixel centres (0.5: half way to the
    background centres); continuous across it (foreground centres at ``1 - outline_px - d``,
    background ones at ``d - outline_px``, ``d`` the distance to the nearest other pixel)."""
    import cv2

    s = sil.astype(np.uint8)
    out = cv2.distanceTransform(1 - s, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if s.all():  # no background pixel: deep inside everywhere
        ins = np.full(s.shape, float(sum(s.shape)), np.float32)
    else:
        ins = cv2.distanceTransform(s, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    o = float(outline_px)
    return np.where(s > 0, (1.0 - o) - ins, out - o).astype(np.float32)


def distance_field(sils, Ps, g: Grid, outside_keeps: bool = True, outline_px: float = OUTLINE_PX) -> np.ndarray:
    """phi (nx, ny, nz), mm: at every grid node the largest over the views of the signed
    distance of its projection to the silhouette outline (bilinear, sub-pixel), scaled from
    pixels to mm at the node's depth. The visual hull is ``phi <= 0``; marching cubes on
    phi places its surface between nodes to a fraction of a voxel. A node projecting outside
    an image is unknown there (``outside_keeps``: that view does not cut it)."""
    from .textures import sample

    X = g.nodes()
    phi = np.full(len(X), -np.inf)
    for sil, P in zip(sils, Ps):
        h_img, w_img = sil.shape
        sd = signed_distance(sil, outline_px)
        uv, z = project(P, X)
        f = _footprint(P, np.ones(1), 1.0)[0] / 0.8660254  # focal length, px
        inside = (
            (z > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= w_img - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h_img - 0.5)
        )
        d = np.full(len(X), -np.inf if outside_keeps else np.inf)
        if inside.any():
            v = sample(sd[:, :, None], uv[inside])[:, 0]
            d[inside] = v * z[inside] / f
        phi = np.maximum(phi, d)
    return phi.reshape(g.occupancy.shape)


def carve_subpixel(
    sils,
    Ps,
    volume: dict,
    resolution: int = 64,
    guard_px: float = 0.25,
    outside_keeps: bool = True,
    outline_px: float = OUTLINE_PX,
) -> tuple[Grid, np.ndarray, float]:
    """Sub-pixel conservative carving: (grid, field, level). The field is :func:`distance_field`
    and the surface its ``level`` set, ``level`` = ``guard_px`` pixels (in mm at the volume's
    depth) outside the outline: the outline itself is only known to half a pixel, and the
    guard keeps the mesh over every silhouette pixel. Parts thinner than the grid spacing
    (a wire between nodes: every node sees it farther than the level) are kept as in the
    footprint carving (:func:`carve`): nodes that the footprint test keeps and that have no
    node inside the level set within one voxel are set inside, so carving never erases a
    wire. ``grid.occupancy`` is the nodes inside."""
    from scipy import ndimage

    g = make_grid(volume, resolution)
    phi = distance_field(sils, Ps, g, outside_keeps, outline_px)
    c = np.asarray(volume["center"], float)
    zc = float(np.median([project(P, c[None])[1][0] for P in Ps]))
    f = _footprint(Ps[0], np.ones(1), 1.0)[0] / 0.8660254
    level = guard_px * zc / f
    tight = phi <= level
    foot = carve(sils, Ps, volume, resolution, grid=g, outside_keeps=outside_keeps).occupancy
    thin = foot & ~ndimage.binary_dilation(tight, np.ones((3, 3, 3), bool))
    field = np.where(thin, np.minimum(phi, level - 0.3 * g.h), phi)
    occ = field <= level
    return Grid(occ, g.origin, g.h), field, level


def project_occupancy(g: Grid, Ps, shape) -> list[np.ndarray]:
    """Approximate silhouettes of the occupied voxels (centres splatted, grown by the footprint)."""
    import cv2

    X = g.centres()
    out = []
    for P in Ps:
        m = np.zeros(shape, np.uint8)
        uv, z = project(P, X)
        ok = z > 0
        col = np.round(uv[ok, 0]).astype(int)
        row = np.round(uv[ok, 1]).astype(int)
        inb = (col >= 0) & (col < shape[1]) & (row >= 0) & (row < shape[0])
        m[row[inb], col[inb]] = 1
        r = int(np.ceil(np.median(_footprint(P, z[ok], g.h)))) if ok.any() else 0
        r = max(r - 1, 0)
        if r:
            m = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1,) * 2))
        out.append(m.astype(bool))
    return out


def auto_volume(sils, K, camera, angles) -> dict:
    """A carving box from a coarse carving of the whole field of view, grown by 2 voxels."""
    w = sils[0].shape[1]
    d = float(camera["distance"])
    size = 1.0 * w * d / K[0, 0]
    vol = {"center": [0.0, 0.0, 0.0], "size": size}
    from .camera import projections

    g = carve(sils, projections(K, camera, angles), vol, 48, outside_keeps=False)
    if not g.occupancy.any():
        raise JewelError(
            "silhouettes",
            "empty hull",
            "silhouettes that agree with the camera "
            "(carving removed everything: check the intrinsics, the camera rig and the background)",
        )
    idx = np.argwhere(g.occupancy)
    lo = g.origin + (idx.min(0) - 2) * g.h
    hi = g.origin + (idx.max(0) + 2) * g.h
    return {"center": ((lo + hi) / 2).tolist(), "size": (hi - lo).tolist()}


@dataclass
class HullResult:
    vertices: np.ndarray
    faces: np.ndarray
    grid: Grid
    coverage: np.ndarray  # per carving view: fraction of the silhouette covered
    notes: list[str] = field(default_factory=list)
    uv: np.ndarray | None = None  # per vertex (after the atlas split)


def marching(g: Grid, level: float = 0.3, field: np.ndarray | None = None):
    """Triangles of the occupancy's ``level`` iso surface, or of ``field``'s (inside below)."""
    from skimage import measure

    if field is None:
        occ = np.pad(g.occupancy, 1).astype(np.float32)
        v, f, _n, _ = measure.marching_cubes(occ, level=level)
        f = f[:, ::-1]  # outward winding
    else:
        big = float(level + 4 * g.h)
        fld = np.pad(np.minimum(field, big), 1, constant_values=big).astype(np.float32)
        # a node on the level puts the vertices of all its edges on the node (a node within a
        # float's step of it, within a float's step of the node): several vertices in one place
        # and zero-area triangles between them, a surface closed by index but not once they
        # are welded. Nodes within a thousandth of a voxel of the level count as that much
        # inside: the surface passes at least that far outside them (conservative).
        at = np.float32(level)
        step = np.float32(1e-3 * g.h)
        fld[np.abs(fld - at) < step] = at - step
        v, f, _n, _ = measure.marching_cubes(fld, level=float(at))
    v = g.origin + (v - 1) * g.h
    return v.astype(np.float64), f.astype(np.int64)


def _seen_on_uncovered(g: Grid, vertices, faces, sils, Ps, cov, min_coverage: float, reach_px: int = 2) -> np.ndarray:
    """Grid nodes that some view whose silhouette the mesh covers less than ``min_coverage``
    sees within ``reach_px`` pixels of a silhouette pixel the mesh leaves uncovered: where
    moving the surface out covers it."""
    import cv2

    from .raster import mesh_mask

    X = g.nodes()
    near = np.zeros(len(X), bool)
    kernel = np.ones((2 * reach_px + 1,) * 2, np.uint8)
    for s, P, c in zip(sils, Ps, cov):
        if c >= min_coverage:
            continue
        gap = s & ~mesh_mask(vertices, faces, P, s.shape)
        gap = cv2.dilate(gap.astype(np.uint8), kernel) > 0
        uv, z = project(P, X)
        col, row = np.round(uv[:, 0]), np.round(uv[:, 1])
        ok = (z > 0) & (col >= 0) & (col < s.shape[1]) & (row >= 0) & (row < s.shape[0])
        hit = np.zeros(len(X), bool)
        hit[ok] = gap[row[ok].astype(int), col[ok].astype(int)]
        near |= hit
    return near.reshape(g.occupancy.shape)


def coverage(vertices, faces, sils, Ps) -> np.ndarray:
    from .raster import mesh_mask

    out = []
    for s, P in zip(sils, Ps):
        m = mesh_mask(vertices, faces, P, s.shape)
        out.append(np.count_nonzero(s & m) / max(int(s.sum()), 1))
    return np.array(out)


def cleanup(vertices, faces, triangles=5000, min_component=0.02, smooth=True, hole_edges=30):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices, face_matrix=faces.astype(np.int32)))
    ms.meshing_remove_duplicate_vertices()
    if min_component > 0:
        ms.meshing_remove_connected_component_by_diameter(
            mincomponentdiag=pymeshlab.PercentageValue(100 * min_component)
        )
    try:
        ms.meshing_close_holes(maxholesize=hole_edges)
    except pymeshlab.PyMeshLabException:
        pass
    if smooth:
        ms.apply_coord_taubin_smoothing(stepsmoothnum=6)
    if ms.current_mesh().face_number() > triangles:
        ms.meshing_decimation_quadric_edge_collapse(
            targetfacenum=int(triangles), preservenormal=True, preservetopology=True, planarquadric=True
        )
    ms.meshing_remove_unreferenced_vertices()
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), float), np.asarray(m.face_matrix(), np.int64)


CARVINGS = ("subpixel", "footprint", "centre")


def reconstruct(
    sils,
    Ps,
    volume,
    resolution=64,
    triangles=5000,
    level=0.3,
    min_coverage=0.98,
    cleanup_mesh=True,
    carving="subpixel",
    guard_px=0.25,
) -> HullResult:
    """``carving``: ``subpixel`` (default: :func:`carve_subpixel`, the distance field's level
    set), ``footprint`` (voxels whose bounding sphere meets a silhouette, iso ``level``) or
    ``centre`` (the classic centre test, iso 0.5; not covering, for comparison)."""
    if carving not in CARVINGS:
        raise JewelError("carving", carving, " or ".join(CARVINGS))
    field = None
    if carving == "subpixel":
        g, field, level = carve_subpixel(sils, Ps, volume, resolution, guard_px)
    else:
        g = carve(sils, Ps, volume, resolution, conservative=carving == "footprint")
        if carving == "centre":
            level = 0.5
    n = int(g.occupancy.sum())
    if n == 0:
        raise JewelError(
            "silhouettes", "empty hull", "silhouettes consistent with the camera " "(carving removed every voxel)"
        )
    v, f = marching(g, level, field)
    notes = [f"{n} voxels of {g.h:.3f} mm kept ({resolution} along the longest side)"]
    raw_cov = coverage(v, f, sils, Ps)
    if field is not None:  # conservative by check: move the surface out until every silhouette is covered
        # first by a quarter voxel at a time only where a silhouette is left uncovered (the nodes
        # seen on those pixels), then, if that stops helping, everywhere (the level itself)
        local = 0
        for k in range(1, 5):
            if raw_cov.min() >= min_coverage:
                break
            near = _seen_on_uncovered(g, v, f, sils, Ps, raw_cov, min_coverage)
            grown = np.where(near, field - 0.25 * g.h, field)
            v2, f2 = marching(g, level, grown)
            cov2 = coverage(v2, f2, sils, Ps)
            if cov2.min() <= raw_cov.min():
                break
            v, f, raw_cov, field, local = v2, f2, cov2, grown, k
        if local:
            notes.append(
                f"surface moved out by up to {0.25 * local:.2f} voxel where silhouettes "
                f"were uncovered (coverage {100 * raw_cov.min():.1f}%)"
            )
        for k in range(1, 5):
            if raw_cov.min() >= min_coverage:
                break
            v2, f2 = marching(g, level + 0.25 * k * g.h, field)
            cov2 = coverage(v2, f2, sils, Ps)
            if cov2.min() > raw_cov.min():
                v, f, raw_cov = v2, f2, cov2
                notes.append(
                    f"surface moved out by {0.25 * k:.2f} voxel to cover the silhouettes "
                    f"(coverage {100 * cov2.min():.1f}%)"
                )
    if cleanup_mesh:
        for attempt, kwargs in enumerate(({}, {"min_component": 0.0, "smooth": False}, None)):
            if kwargs is None:
                v2, f2, cov = v, f, raw_cov
                notes.append("cleanup skipped: it lost silhouette coverage (thin parts)")
                break
            v2, f2 = cleanup(v, f, triangles, **kwargs)
            cov = coverage(v2, f2, sils, Ps) if len(f2) else np.zeros(len(sils))
            if len(f2) and cov.min() >= min(min_coverage, raw_cov.min() - 0.005):
                if attempt:
                    notes.append("cleanup redone without component removal and smoothing (thin parts)")
                break
        v, f = v2, f2
    else:
        cov = raw_cov
    if len(f) == 0:
        raise JewelError("hull", "empty mesh", "a non-empty visual hull")
    if cov.min() < min_coverage:
        worst = int(np.argmin(cov))
        notes.append(
            f"warning: the hull covers only {100 * cov[worst]:.1f}% of carving view "
            f"{worst}'s silhouette: raise the resolution"
        )
    if not np.isfinite(v).all():
        raise JewelError("hull", "NaN vertices", "finite vertex positions")
    return HullResult(v, f, g, cov, notes)


def atlas(vertices, faces, size=256, padding=2):
    """(vertices', faces', uv) with xatlas charts, uv in [0, 1] (v up)."""
    import xatlas

    at = xatlas.Atlas()
    at.add_mesh(vertices.astype(np.float32), faces.astype(np.uint32))
    po = xatlas.PackOptions()
    po.resolution = int(size)
    po.padding = int(padding)
    po.bilinear = True
    at.generate(pack_options=po)
    vmap, idx, uv = at[0]
    return vertices[vmap], idx.astype(np.int64), uv.astype(np.float64)
