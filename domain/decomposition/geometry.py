# SPDX-License-Identifier: GPL-3.0-or-later
"""Geometry over the range of viewing directions: the sampled directions, every part's projections
(8-DOPs and depth intervals) on them, and the conservative pairwise tests (overlap, order,
containment) the ordering is built from."""

from __future__ import annotations

import functools
import math

import numpy as np

from .model import LogEntry, Part, ViewRange


@functools.lru_cache(maxsize=16)
def view_directions(view: ViewRange) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Sampled directions ``d`` (k, 3), screen axes ``u`` (right) and ``v`` (up), and ``alpha``:
    the largest angle (radians, L1 over yaw and pitch, an upper bound of the frame's rotation)
    from any direction in the range to its nearest sample. Remembered per range (the arrays
    are read-only)."""

    def grid(half: float) -> tuple[np.ndarray, float]:
        if half <= 0:
            return np.zeros(1), 0.0
        n = int(math.ceil(2 * half / view.step_deg)) + 1
        n += 1 - n % 2  # odd: the view axis itself is a sample
        values = np.linspace(-half, half, n)
        return np.radians(values), math.radians(values[1] - values[0]) / 2

    yaws, gap_y = grid(view.yaw_deg)
    pitches, gap_p = grid(view.pitch_deg)
    psi, theta = (a.ravel() for a in np.meshgrid(yaws, pitches, indexing="ij"))
    d = np.stack([np.cos(theta) * np.sin(psi), -np.cos(theta) * np.cos(psi), -np.sin(theta)], 1)
    u = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], 1)
    v = np.cross(u, d)
    for a in (d, u, v):
        a.flags.writeable = False
    return d, u, v, gap_y + gap_p


# --------------------------------------------------------------------------------------------
# Geometry over the range of directions
# --------------------------------------------------------------------------------------------
_SQRT_HALF = math.sqrt(0.5)
_PROJECT_CHUNK = 1 << 16
"""Values (float64) of one block of projections in :class:`_Projected`: 512 KB."""


class _Projected:
    """Per part and per direction: a 2D 8-DOP (extents along u, v, u+v, u-v) and the depth
    interval along d; plus centres and radii."""

    def __init__(self, parts: list[Part], d, u, v):
        counts = np.array([len(p.geometry.points) for p in parts])
        self.offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.counts = counts
        self.points = np.concatenate([p.geometry.points for p in parts])  # exact: containment
        bounds = np.stack([p.geometry.bounds for p in parts])  # (n, 2, 3)
        self.bounds = bounds
        self.centre = bounds.mean(axis=1)
        # extents from the outer approximations where given (fewer points, larger)
        ext = [p.geometry.points if p.geometry.outer is None else p.geometry.outer for p in parts]
        ext_counts = np.array([len(e) for e in ext])
        ext_offsets = np.concatenate([[0], np.cumsum(ext_counts)[:-1]]).astype(np.int64)
        ext_points = np.concatenate(ext)
        owner = np.repeat(np.arange(len(parts)), ext_counts)
        rel = ext_points - self.centre[owner]
        self.radius = np.sqrt(np.maximum.reduceat(np.einsum("ij,ij->i", rel, rel), ext_offsets))
        k = len(d)
        n = len(parts)
        axes = np.stack([u, v, (u + v) * _SQRT_HALF, (u - v) * _SQRT_HALF, d], axis=1)  # k,5,3
        self.axes = axes
        self.lo = np.empty((n, 5, k), dtype=np.float32)  # axis-major: contiguous per axis
        self.hi = np.empty((n, 5, k), dtype=np.float32)
        cols = np.ascontiguousarray(axes.transpose(1, 0, 2).reshape(5 * k, 3).T)  # (3, 5k)
        # Instances of one mesh (Geometry.frame): p . a = local . (R^T a) + shift . a, the
        # local points projected once per distinct rotation.
        framed: dict[tuple[int, int], list[int]] = {}
        for i, p in enumerate(parts):
            f = p.geometry.frame
            if f is not None:
                framed.setdefault((id(f[0]), id(f[1])), []).append(i)
        loose = np.ones(n, dtype=bool)
        for members in framed.values():
            if len(members) > 1 and self._project_instances(parts, members, cols, k):
                loose[members] = False
        # All 5 k axes in one product, the parts grouped by point count (a pave's stones all
        # have the same): (parts, points, 5, k) reduced over the points, in chunks of about
        # _PROJECT_CHUNK values (a per-direction loop with reduceat cost 30 ms for 1000 stones).
        for c in np.unique(ext_counts[loose]):
            idx = np.flatnonzero((ext_counts == c) & loose)
            step = max(1, _PROJECT_CHUNK // (int(c) * 5 * k))
            for s in range(0, len(idx), step):
                sel = idx[s : s + step]
                rows = (ext_offsets[sel][:, None] + np.arange(c)).ravel()
                proj = (ext_points[rows] @ cols).reshape(len(sel), int(c), 5, k)
                self.lo[sel] = proj.min(axis=1)
                self.hi[sel] = proj.max(axis=1)

    def _project_instances(self, parts, members: list[int], cols: np.ndarray, k: int) -> bool:
        """Project instances of one mesh per distinct rotation; False (nothing done) when
        more than half of them have a rotation of their own (no gain)."""
        local, rotations, shifts, _ = parts[members[0]].geometry.frame
        ks = np.fromiter((parts[i].geometry.frame[3] for i in members), dtype=np.int64, count=len(members))
        distinct, which = np.unique(rotations.reshape(-1, 9)[ks], axis=0, return_inverse=True)
        if 2 * len(distinct) > len(members):
            return False
        local_lo = np.empty((len(distinct), 5 * k))
        local_hi = np.empty((len(distinct), 5 * k))
        step = max(1, _PROJECT_CHUNK // (len(local) * 5 * k))
        for s in range(0, len(distinct), step):
            r = distinct[s : s + step].reshape(-1, 3, 3)
            proj = local @ (r.transpose(0, 2, 1) @ cols)  # (rotations, points, 5k)
            local_lo[s : s + step] = proj.min(axis=1)
            local_hi[s : s + step] = proj.max(axis=1)
        moved = shifts[ks] @ cols  # (m, 5k)
        which = which.reshape(-1)
        self.lo[members] = (local_lo[which] + moved).reshape(-1, 5, k)
        self.hi[members] = (local_hi[which] + moved).reshape(-1, 5, k)
        return True


def _candidate_pairs(
    proj: _Projected,
    members: np.ndarray,
    view: ViewRange,
    group_of: np.ndarray | None = None,
    deferred: dict | None = None,
) -> np.ndarray:
    """(m, 2) pairs i < j among ``members`` that may overlap on screen for some direction.

    Continuous and conservative: projecting along ``d`` onto the plane ``y = 0`` (an oblique
    projection, which overlaps exactly when the orthographic one does) moves a point by
    ``y * (tan yaw, -tan pitch / cos yaw)``, so two boxes may overlap for some direction in the
    range iff ``|dx| <= Tx |dy| + wx_a + wx_b`` and ``|dz| <= Tz |dy| + wz_a + wz_b``, with
    ``w`` the half sizes of their oblique footprints. Small parts are found with a uniform 2D
    search (cKDTree, L-infinity) over scaled ``(x, z)``; the few big parts are tested against all.

    ``group_of`` (part -> instance group or -1, see :func:`_tested_pairs`): inside a group only
    the *neighbour* pairs are returned, and ``deferred[group]`` gets a function that returns
    the group's other candidate pairs, should they be needed.
    """
    from scipy.spatial import cKDTree

    if len(members) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    tx = math.tan(math.radians(view.yaw_deg))
    tz = math.tan(math.radians(view.pitch_deg)) / math.cos(math.radians(view.yaw_deg))
    half = (proj.bounds[:, 1] - proj.bounds[:, 0]) / 2
    wx = half[:, 0] + tx * half[:, 1] + 1e-9
    wz = half[:, 2] + tz * half[:, 1] + 1e-9
    size = np.maximum(wx, wz)[members]
    big = size > 4.0 * max(float(np.median(size)), 1e-9)
    small_idx, big_idx = members[~big], members[big]
    c = proj.centre
    depth_span = float(c[members, 1].max() - c[members, 1].min())
    n_total = len(proj.radius)

    def finish(keys) -> np.ndarray:
        keys = np.concatenate(keys) if keys else np.zeros(0, dtype=np.int64)  # unique
        a, b = keys // n_total, keys % n_total
        delta = c[b] - c[a]
        dy = np.abs(delta[:, 1])
        keep = (np.abs(delta[:, 0]) <= tx * dy + wx[a] + wx[b]) & (np.abs(delta[:, 2]) <= tz * dy + wz[a] + wz[b])
        keys = np.sort(keys[keep])  # a canonical order, whatever the search returned
        return np.stack([keys // n_total, keys % n_total], axis=1)

    def key_of(a, b):
        return np.minimum(a, b) * n_total + np.maximum(a, b)

    keys = []
    if len(small_idx) > 1:
        hx = tx * depth_span + 2 * float(wx[small_idx].max())
        hz = tz * depth_span + 2 * float(wz[small_idx].max())
        scaled = np.stack([c[small_idx, 0] / hx, c[small_idx, 2] / hz], 1)
        labels = np.full(len(small_idx), -1) if group_of is None else group_of[small_idx]
        trees = {int(g): (cKDTree(scaled[labels == g]), small_idx[labels == g]) for g in np.unique(labels)}
        order = sorted(trees)
        for i, g in enumerate(order):
            tree_g, idx_g = trees[g]
            if g < 0:
                pairs = tree_g.query_pairs(1.0, p=np.inf, output_type="ndarray")
            else:  # neighbours only (3D distance), the rest on demand
                reach = NEIGHBOUR_FACTOR * 2 * float(proj.radius[idx_g].max())
                pairs = cKDTree(c[idx_g]).query_pairs(reach, output_type="ndarray")

                def rest(tree_g=tree_g, idx_g=idx_g):
                    found = tree_g.query_pairs(1.0, p=np.inf, output_type="ndarray")
                    if not len(found):
                        return np.zeros((0, 2), dtype=np.int64)
                    return finish([key_of(idx_g[found[:, 0]], idx_g[found[:, 1]])])

                if deferred is not None:
                    deferred[g] = rest
            if len(pairs):
                keys.append(key_of(idx_g[pairs[:, 0]], idx_g[pairs[:, 1]]))
            for h in order[i + 1 :]:  # across groups (and the ungrouped)
                tree_h, idx_h = trees[h]
                hits = tree_g.query_ball_tree(tree_h, 1.0, p=np.inf)
                counts = np.fromiter(map(len, hits), dtype=np.int64, count=len(hits))
                if counts.sum():
                    other = idx_h[
                        np.fromiter((j for hit in hits for j in hit), dtype=np.int64, count=int(counts.sum()))
                    ]
                    keys.append(key_of(np.repeat(idx_g, counts), other))
    is_big = np.zeros(n_total, dtype=bool)
    is_big[big_idx] = True
    for b in big_idx:  # few parts (the metal of a pave): test against all, each pair once
        others = members[(members != b) & (~is_big[members] | (members > b))]
        keys.append(np.minimum(others, b) * n_total + np.maximum(others, b))
    if not keys:
        return np.zeros((0, 2), dtype=np.int64)
    return finish(keys)


_CHUNK = 8192


def _separation(proj: _Projected, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A separating plane normal per pair (a on its n- side, b on its n+ side) and whether one
    was found: the world axes (bounds apart), else the centre axis (bounding spheres apart).
    For disjoint convex sets, a ray along d that meets both meets a first iff n . d > 0."""
    a, b = pairs[:, 0], pairs[:, 1]
    delta = proj.centre[b] - proj.centre[a]
    dist = np.linalg.norm(delta, axis=1)
    tol = 1e-7
    sep_n = np.zeros_like(delta)
    found = np.zeros(len(pairs), dtype=bool)
    ba, bb = proj.bounds[a], proj.bounds[b]
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = 1.0
        plus = ~found & (ba[:, 1, axis] <= bb[:, 0, axis] + tol)
        minus = ~found & ~plus & (bb[:, 1, axis] <= ba[:, 0, axis] + tol)
        sep_n[plus], found[plus] = e, True
        sep_n[minus], found[minus] = -e, True
    ok = ~found & (dist >= proj.radius[a] + proj.radius[b] - tol) & (dist > 1e-12)
    sep_n[ok] = delta[ok] / dist[ok, None]
    found |= ok
    return sep_n, found


def _order_pairs(proj: _Projected, pairs: np.ndarray, d: np.ndarray, alpha: float, dirs: np.ndarray | None = None):
    """For each pair (a, b): whether b lies behind a (a in front, overlapping on screen) for
    some sampled direction, whether a lies behind b, and whether one may contain the other's
    silhouette for every direction (8-DOP test; confirmed on hulls by :func:`_contained`).
    Returns boolean arrays and the per-pair padding (worst over directions).

    ``dirs``: test only these of the sampled directions (indices into ``d``), with the same
    padding: the relations found are then a subset of those of the full test, and no
    containment is concluded (it must hold for every direction). See :func:`_tested_pairs`.

    Shortcut: a pair whose separating plane keeps the same side towards the camera for every
    direction (e.g. a stone in front of a stone on the far side of a band) has a fixed order,
    and where neither can contain the other (checked on the view axis) its broad-phase overlap
    (continuous, conservative) is kept without the per-direction test."""
    m = len(pairs)
    out_ba = np.zeros(m, dtype=bool)
    out_ab = np.zeros(m, dtype=bool)
    in_ab = np.zeros(m, dtype=bool)  # a inside b
    in_ba = np.zeros(m, dtype=bool)
    pad_out = np.zeros(m)
    if m == 0:
        return out_ba, out_ab, in_ab, in_ba, pad_out
    sep_n, found = _separation(proj, pairs)
    nd = sep_n @ d.T
    slack = math.sin(alpha) + 1e-9
    front = found & np.all(nd > slack, axis=1)
    back = found & np.all(nd < -slack, axis=1)
    j0 = int(np.argmax(d @ np.array([0.0, -1.0, 0.0])))
    a, b = pairs[:, 0], pairs[:, 1]
    wa = proj.hi[a, :4, j0] - proj.lo[a, :4, j0]
    wb = proj.hi[b, :4, j0] - proj.lo[b, :4, j0]
    nested = np.all(wa <= wb, axis=1) | np.all(wb <= wa, axis=1)
    fixed = (front | back) & ~nested
    out_ba[fixed], out_ab[fixed] = front[fixed], back[fixed]
    rest = np.flatnonzero(~fixed)
    if dirs is None:
        lo, hi, d_test = proj.lo, proj.hi, d
    else:
        lo, hi, d_test = proj.lo[:, :, dirs], proj.hi[:, :, dirs], d[dirs]
    for s in range(0, len(rest), _CHUNK):
        idx = rest[s : s + _CHUNK]
        r = _order_chunk(proj, pairs[idx], d_test, alpha, sep_n[idx], found[idx], lo, hi, contain=dirs is None)
        out_ba[idx], out_ab[idx], in_ab[idx], in_ba[idx], pad_out[idx] = r
    return out_ba, out_ab, in_ab, in_ba, pad_out


def _order_chunk(
    proj: _Projected,
    pairs: np.ndarray,
    d: np.ndarray,
    alpha: float,
    sep_n: np.ndarray,
    found: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    contain: bool = True,
):
    """:func:`_order_pairs` on pairs without a fixed order, per direction of ``d``, whose
    projections are ``lo`` and ``hi`` (:class:`_Projected`'s, or those directions' of them);
    no containment unless ``contain``."""
    a, b = pairs[:, 0], pairs[:, 1]
    delta = proj.centre[b] - proj.centre[a]
    dist = np.linalg.norm(delta, axis=1)
    # Between samples the screen offset of the centres moves by at most
    # alpha * (|delta . d| + alpha |delta|) + alpha^2 / 2 |delta|, each part's extents by alpha r.
    along = np.abs(delta @ d.T)  # (m, k)
    pad = (
        alpha * (proj.radius[a][:, None] + proj.radius[b][:, None] + along + alpha * dist[:, None])
        + 0.5 * alpha * alpha * dist[:, None]
        + 1e-6
    ).astype(np.float32)
    lo_a, hi_a = lo[a, :4], hi[a, :4]  # (m, 4, k): the 2D 8-DOP
    lo_b, hi_b = lo[b, :4], hi[b, :4]
    overlap = np.ones(pad.shape, dtype=bool)
    for ax in range(4):
        overlap &= lo_a[:, ax] < hi_b[:, ax] + pad
        overlap &= lo_b[:, ax] < hi_a[:, ax] + pad
    nd = sep_n @ d.T  # (m, k)
    slack = math.sin(alpha) + 1e-9
    b_behind = nd > -slack
    a_behind = nd < slack
    rest = np.flatnonzero(~found)  # no separating plane: compare depth intervals
    if len(rest):
        da_lo, da_hi = lo[a[rest], 4], hi[a[rest], 4]
        db_lo, db_hi = lo[b[rest], 4], hi[b[rest], 4]
        b_behind[rest] = db_hi > da_lo - pad[rest]
        a_behind[rest] = da_hi > db_lo - pad[rest]
    # Containment is only possible where they overlap for every direction.
    a_in_b = overlap.all(axis=1) if contain else np.zeros(len(pairs), dtype=bool)
    b_in_a = a_in_b.copy()
    rows = np.flatnonzero(a_in_b)
    if len(rows):
        # necessary on the first direction: only the pairs that pass it are tested on all
        # (the same result; a pave's equal stones never pass, and skip the big test)
        p0 = pad[rows, 0][:, None]
        la, ha, lb, hb = lo_a[rows, :, 0], hi_a[rows, :, 0], lo_b[rows, :, 0], hi_b[rows, :, 0]
        a_in_b[rows] = np.all((la >= lb + p0) & (ha <= hb - p0), axis=1)
        b_in_a[rows] = np.all((lb >= la + p0) & (hb <= ha - p0), axis=1)
        for inside, lo_i, hi_i, lo_o, hi_o in ((a_in_b, lo_a, hi_a, lo_b, hi_b), (b_in_a, lo_b, hi_b, lo_a, hi_a)):
            sel = np.flatnonzero(inside)
            if len(sel):
                p = pad[sel][:, None, :]
                inside[sel] = np.all((lo_i[sel] >= lo_o[sel] + p) & (hi_i[sel] <= hi_o[sel] - p), axis=(1, 2))
    return (
        np.any(overlap & b_behind, axis=1),
        np.any(overlap & a_behind, axis=1),
        a_in_b,
        b_in_a,
        pad.max(axis=1).astype(np.float64),
    )


def _contained(proj: _Projected, inner: int, outer: int, pad: float) -> bool:
    """True if part ``inner``'s silhouette lies inside convex part ``outer``'s for every
    sampled direction, with margin ``pad``. The outer hulls are cached per direction."""
    pts_in = proj.points[proj.offsets[inner] : proj.offsets[inner] + proj.counts[inner]]
    for j in range(proj.axes.shape[0]):
        eq = _hull_2d(proj, outer, j)
        if eq is None:
            return False
        basis = proj.axes[j, :2].T  # (3, 2)
        if np.any((pts_in @ basis) @ eq[:, :2].T + eq[:, 2] > -pad):  # n . x + c <= 0 inside
            return False
    return True


def _hull_2d(proj: _Projected, part: int, j: int) -> np.ndarray | None:
    from scipy.spatial import ConvexHull, QhullError

    cache = proj.__dict__.setdefault("hulls", {})
    key = (part, j)
    if key not in cache:
        pts = proj.points[proj.offsets[part] : proj.offsets[part] + proj.counts[part]]
        try:
            cache[key] = ConvexHull(pts @ proj.axes[j, :2].T).equations
        except (QhullError, ValueError):
            cache[key] = None
    return cache[key]


NEIGHBOUR_FACTOR = 1.5
"""Pairs of instances whose centres are closer than this times the sum of their radii are
*neighbours* (tested first, see :func:`_tested_pairs`)."""


def _instance_groups(parts: list[Part], refr: np.ndarray, cycle_rule: str) -> np.ndarray:
    """Part -> index of its group of identical refractive instances, or -1 (merge rule only)."""
    group_of = np.full(len(parts), -1, dtype=np.int64)
    if cycle_rule != "merge":
        return group_of
    sizes: dict[str, int] = {}
    for i, p in enumerate(parts):
        if refr[i] and p.instance_of:
            sizes[p.instance_of] = sizes.get(p.instance_of, 0) + 1
    gid = {g: k for k, g in enumerate(sorted(g for g, m in sizes.items() if m > 1))}
    for i, p in enumerate(parts):
        if refr[i] and p.instance_of in gid:
            group_of[i] = gid[p.instance_of]
    return group_of


def _tested_pairs(
    proj: _Projected,
    parts: list[Part],
    pairs: np.ndarray,
    d: np.ndarray,
    alpha: float,
    refr: np.ndarray,
    group_of: np.ndarray,
    deferred: dict,
    log: list,
):
    """The narrow phase (:func:`_order_pairs`) on the candidate pairs, with one shortcut for
    identical instances (:attr:`Part.instance_of`: a pave's stones) under the ``merge`` rule.

    Inside such a group only *neighbour* pairs (:data:`NEIGHBOUR_FACTOR`) come from the broad
    phase (:func:`_candidate_pairs`), and they are first tested on a few of the sampled
    directions only (:func:`_coarse_directions`): what that finds is a subset of what all of
    them would. If those dependencies already join every stone of the group into one strongly
    connected component, the group is one merged unit whatever the full test and the other
    pairs inside it would add (a dependency between two parts of one component changes neither
    the component nor what it reads from outside): they are neither searched nor tested, and
    this is logged. What the full test of such a pair could still have shown is that one
    stone's silhouette lies inside the other's for every direction (no edge against the video,
    so no mask blur): skipping it only keeps a blur that might have been left out
    (conservative), and two stones of one size that are neighbours or not practically never
    qualify. Otherwise the group's neighbour pairs are tested on every direction, and its other
    candidate pairs are searched and tested too.
    Pairs with a part outside the group are always tested on every direction. Returns the
    tested pairs and :func:`_order_pairs`' arrays for them (canonical order)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(parts)
    if not deferred:
        return pairs, _order_pairs(proj, pairs, d, alpha)
    a, b = pairs[:, 0], pairs[:, 1]
    inner = (group_of[a] >= 0) & (group_of[a] == group_of[b])
    result = (*(np.zeros(len(pairs), dtype=bool) for _ in range(4)), np.zeros(len(pairs)))
    for mask, dirs in ((~inner, None), (inner, _coarse_directions(d))):
        idx = np.flatnonzero(mask)
        for x, y in zip(result, _order_pairs(proj, pairs[idx], d, alpha, dirs)):
            x[idx] = y
    src = np.concatenate([a[result[0]], b[result[1]]])
    dst = np.concatenate([b[result[0]], a[result[1]]])
    dep = refr[src]
    graph = coo_matrix((np.ones(int(dep.sum())), (src[dep], dst[dep])), shape=(n, n)).tocsr()
    _, comp = connected_components(graph, directed=True, connection="strong")
    extra = []
    redo = np.zeros(len(pairs), dtype=bool)
    for g in sorted(deferred):
        members = np.flatnonzero(group_of == g)
        if len(np.unique(comp[members])) == 1:
            log.append(
                LogEntry(
                    "instances_one_cycle",
                    (parts[members[0]].instance_of,),
                    f"{len(members)} identical instances seen through each other "
                    "already among neighbours: one merged unit, the other pairs "
                    "inside it neither searched nor tested",
                )
            )
            continue
        redo |= inner & (group_of[a] == g)
        more = deferred[g]()
        if len(more):
            more = more[~np.isin(more[:, 0] * n + more[:, 1], a * n + b)]
        if len(more):
            extra.append(more)
    idx = np.flatnonzero(redo)
    if len(idx):
        for x, y in zip(result, _order_pairs(proj, pairs[idx], d, alpha)):
            x[idx] = y
    if not extra:
        return pairs, result
    more = np.concatenate(extra)
    r2 = _order_pairs(proj, more, d, alpha)
    allp = np.concatenate([pairs, more])
    order = np.lexsort((allp[:, 1], allp[:, 0]))
    return allp[order], tuple(np.concatenate([x, y])[order] for x, y in zip(result, r2))


def _coarse_directions(d: np.ndarray) -> np.ndarray:
    """Indices of the sampled directions at the smallest, middle and largest yaw (every pitch
    of each): the corners and edges of the range, where neighbours overlap most."""
    yaw = np.round(np.degrees(np.arctan2(d[:, 0], -d[:, 1])), 6)
    levels = np.unique(yaw)
    keep = levels[[0, len(levels) // 2, len(levels) - 1]]
    return np.flatnonzero(np.isin(yaw, keep))


def outer_points(points: np.ndarray, count: int = 32) -> np.ndarray | None:
    """At most ``count`` points whose convex hull contains ``points``' (a subset by farthest
    point sampling, scaled about its centroid just enough), or None when ``points`` has no more
    than ``count`` points or is degenerate: a cheaper, slightly larger stand-in for the 8-DOP
    extents of a many-faceted stone (:attr:`Geometry.outer`)."""
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= count:
        return None
    c = points.mean(axis=0)
    chosen = [int(np.argmax(np.linalg.norm(points - c, axis=1)))]
    gap = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < count:
        k = int(np.argmax(gap))
        chosen.append(k)
        gap = np.minimum(gap, np.linalg.norm(points - points[k], axis=1))
    subset = points[np.sort(chosen)]
    try:
        eq = ConvexHull(subset).equations  # n . x + offset <= 0 inside
    except (QhullError, ValueError):
        return None
    centre = subset.mean(axis=0)
    depth = -(eq[:, :3] @ centre + eq[:, 3])  # distance of the facets from the centre
    if np.any(depth <= 1e-12):
        return None
    ratio = ((points - centre) @ eq[:, :3].T) / depth
    scale = max(1.0, float(ratio.max())) * (1.0 + 1e-9)
    return centre + scale * (subset - centre)
