# SPDX-License-Identifier: GPL-3.0-or-later
"""Pavé and scatter: placing many stones with a minimum girdle-to-girdle gap.

Placements are (N, 4, 4) matrices mapping the stone frame (girdle centred on the origin, table
up +Z) to the piece: column 3 is the girdle centre, column 2 (+Z) the surface normal, column 0
the curve tangent (or a surface tangent). Every layout guarantees, for round girdles of diameter
``diameter``, that the centres are at least ``diameter + gap`` apart, hence any two girdles are at
least ``gap`` apart whatever their tilt; :func:`spacing_violations` checks exactly that.

Layouts: :func:`along_curve` (polyline, open or closed, several rows), :func:`around_band`
(rows around a ring's outer surface, the band of :func:`.mounts.shank`), :func:`over_surface`
(Poisson-disk sampling of a mesh region). :func:`shared_prongs` models the beads between
neighbouring stones. Asking for more stones than fit raises ``JewelError("count", ...)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import JewelError
from .mesh import Mesh, circle, sweep
from .mounts import check_params
from .params import Param

PARAMS: dict[str, dict[str, Param]] = {
    "pave_curve": {
        p.name: p
        for p in (
            Param("diameter", 1.3, 0.5, 10.0, "mm", "Girdle diameter of the stones"),
            Param("gap", 0.1, 0.0, 2.0, "mm", "Minimum girdle-to-girdle gap"),
            Param("count", None, 1, 100000, "", "Number of stones; None = as many as fit", type="int", optional=True),
            Param("rows", 1, 1, 50, "", "Parallel rows (offset across the curve)", type="int"),
            Param(
                "row_pitch",
                None,
                0.5,
                20.0,
                "mm",
                "Distance between rows; None = the tightest " "that keeps the gap",
                optional=True,
            ),
            Param("stagger", True, None, None, "", "Offset alternate rows by half a stone", type="bool"),
            Param("lift", 0.0, -5.0, 5.0, "mm", "Girdle centre offset along the normal"),
        )
    },
    "pave_band": {
        p.name: p
        for p in (
            Param("outer_radius", 10.5, 4.0, 60.0, "mm", "Radius of the band's outer surface about Y"),
            Param("width", 4.0, 0.5, 40.0, "mm", "Band width along Y available for stones"),
            Param("diameter", 1.3, 0.5, 10.0, "mm", "Girdle diameter of the stones"),
            Param("gap", 0.1, 0.0, 2.0, "mm", "Minimum girdle-to-girdle gap"),
            Param("count", None, 1, 100000, "", "Number of stones; None = as many as fit", type="int", optional=True),
            Param("rows", None, 1, 50, "", "Rows across the band; None = as many as fit", type="int", optional=True),
            Param("start_angle", -180.0, -180.0, 180.0, "deg", "Start of the paved arc, from the top (+Z) toward +X"),
            Param(
                "end_angle", 180.0, -180.0, 180.0, "deg", "End of the paved arc (start -180 and end 180 = all around)"
            ),
            Param("margin", 0.0, 0.0, 5.0, "mm", "Metal left along each edge of the band"),
            Param("stagger", True, None, None, "", "Offset alternate rows by half a stone", type="bool"),
            Param("lift", 0.0, -5.0, 5.0, "mm", "Girdle centre height above the outer surface"),
        )
    },
    "pave_surface": {
        p.name: p
        for p in (
            Param("diameter", 1.3, 0.5, 10.0, "mm", "Girdle diameter of the stones"),
            Param("gap", 0.1, 0.0, 2.0, "mm", "Minimum girdle-to-girdle gap"),
            Param("count", None, 1, 100000, "", "Number of stones; None = fill the region", type="int", optional=True),
            Param("seed", 0, 0, 2**31 - 1, "", "Random seed of the sampling", type="int"),
            Param("lift", 0.0, -5.0, 5.0, "mm", "Girdle centre offset along the normal"),
            Param(
                "candidates",
                12,
                2,
                100,
                "",
                "Candidate points per stone-sized area (more = denser, slower)",
                type="int",
            ),
        )
    },
    "shared_prongs": {
        p.name: p
        for p in (
            Param("prong_diameter", 0.5, 0.2, 2.0, "mm", "Bead / shared prong diameter"),
            Param("height", 0.4, 0.05, 3.0, "mm", "Bead height above the girdle plane"),
            Param("depth", 0.6, 0.05, 5.0, "mm", "Bead length below the girdle plane"),
            Param("reach", 0.5, 0.0, 5.0, "mm", "Neighbours whose girdles are within gap + reach share a bead"),
            Param("segments", 8, 4, 32, "", "Sides of each bead cylinder", type="int"),
        )
    },
}


def cKDTree(points):  # noqa: N802 - scipy's name; imported when first needed, not at register time
    from scipy.spatial import cKDTree as tree

    return tree(points)


def _params(kind: str, values: dict[str, Any]) -> dict[str, Any]:
    return check_params(PARAMS[kind], values, kind)


# --- checks ---------------------------------------------------------------------------------
def spacing_violations(centres, radii, gap: float, tolerance: float = 1e-9) -> np.ndarray:
    """(P, 2) index pairs ``i < j`` whose girdle spheres overlap or are closer than ``gap``:
    ``|c_i - c_j| < r_i + r_j + gap - tolerance``. Uses a k-d tree, not all pairs."""
    c = np.asarray(centres, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] not in (2, 3):
        raise JewelError("centres", f"shape {c.shape}", "an (n, 3) or (n, 2) array")
    if len(c) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(c),))
    if not (np.isfinite(c).all() and np.isfinite(r).all()):
        raise JewelError("centres", "non-finite", "finite centres and radii")
    tree = cKDTree(c)
    pairs = tree.query_pairs(2.0 * float(r.max()) + float(gap), output_type="ndarray")
    if not len(pairs):
        return np.zeros((0, 2), dtype=np.int64)
    d = np.linalg.norm(c[pairs[:, 0]] - c[pairs[:, 1]], axis=1)
    bad = d < r[pairs[:, 0]] + r[pairs[:, 1]] + gap - tolerance
    out = np.sort(pairs[bad], axis=1)
    return out[np.lexsort((out[:, 1], out[:, 0]))].astype(np.int64)


def centres(placements: np.ndarray) -> np.ndarray:
    """(N, 3) girdle centres of (N, 4, 4) placements."""
    return np.asarray(placements)[:, :3, 3]


def _frames(points: np.ndarray, normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    z = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    x = tangents - np.einsum("ij,ij->i", tangents, z)[:, None] * z
    length = np.linalg.norm(x, axis=1)
    fallback = np.where(np.abs(z[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x = np.where(length[:, None] > 1e-9, x, fallback - np.einsum("ij,ij->i", fallback, z)[:, None] * z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    m = np.zeros((len(points), 4, 4))
    m[:, :3, 0], m[:, :3, 1], m[:, :3, 2], m[:, :3, 3] = x, y, z, points
    m[:, 3, 3] = 1.0
    return m


# --- along a curve --------------------------------------------------------------------------
class _Curve:
    """Arc-length parametrised polyline with per-point normals."""

    def __init__(self, points: np.ndarray, normals: np.ndarray, closed: bool):
        if closed:
            points = np.vstack([points, points[:1]])
            normals = np.vstack([normals, normals[:1]])
        seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
        keep = np.r_[True, seg > 1e-12]
        self.points, self.normals = points[keep], normals[keep]
        self.s = np.r_[0.0, np.cumsum(seg[seg > 1e-12])]
        self.length = float(self.s[-1])
        self.closed = closed

    def at(self, s: np.ndarray):
        s = np.asarray(s, float)
        if self.closed:
            s = np.mod(s, self.length)
        p = np.stack([np.interp(s, self.s, self.points[:, k]) for k in range(3)], axis=-1)
        n = np.stack([np.interp(s, self.s, self.normals[:, k]) for k in range(3)], axis=-1)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        t = self.points[i + 1] - self.points[i]
        t /= np.linalg.norm(t, axis=-1, keepdims=True)
        return p, n, t

    def pack(self, start: float, end: float, need: float, limit: int) -> np.ndarray:
        """Greedy arc-length positions from ``start`` while <= ``end``, each the first point
        along the curve whose chord to the previous one is at least ``need``."""
        if start > end + 1e-12:
            return np.zeros(0)
        h = max(need / 16.0, 1e-6)
        width = 48
        out = [start]
        s, p = start, self.at(start)[0]
        accept = need * (1.0 - 1e-12)
        while len(out) < limit:
            a = s + need  # chords are never longer than arcs
            if a > end + 1e-12:
                break
            s_new = None
            while a <= end + 1e-12:
                ss = np.minimum(a + h * np.arange(width), end)
                d = np.linalg.norm(self.at(ss)[0] - p, axis=1)
                hit = np.nonzero(d >= accept)[0]
                if len(hit):
                    k = int(hit[0])
                    if k == 0:
                        s_new = float(ss[0])
                    else:
                        lo, hi, dlo, dhi = float(ss[k - 1]), float(ss[k]), d[k - 1], d[k]
                        for _ in range(4):  # secant refinement, keeping the bracket
                            mid = lo + (hi - lo) * (need - dlo) / max(dhi - dlo, 1e-300)
                            mid = min(max(mid, lo), hi)
                            dm = float(np.linalg.norm(self.at(mid)[0] - p))
                            if dm >= accept:
                                hi, dhi = mid, dm
                            else:
                                lo, dlo = mid, dm
                            if hi - lo < 1e-9 * need:
                                break
                        s_new = hi
                    break
                if ss[-1] >= end:
                    break
                a = float(ss[-1]) + h
            if s_new is None or s_new > end + 1e-12:
                break
            out.append(s_new)
            s, p = s_new, self.at(s_new)[0]
        return np.array(out)


def _curve_normals(points: np.ndarray, normals, up) -> np.ndarray:
    if normals is not None:
        n = np.asarray(normals, float)
        if n.shape != points.shape or not np.isfinite(n).all():
            raise JewelError("normals", f"shape {n.shape}", f"an array of shape {points.shape}")
        return n
    return np.tile(np.asarray(up, float), (len(points), 1))


def along_curve(
    points,
    diameter: float = 1.3,
    gap: float = 0.1,
    count: int | None = None,
    closed: bool = False,
    normals=None,
    rows: int = 1,
    row_pitch: float | None = None,
    stagger: bool = True,
    lift: float = 0.0,
    up=(0.0, 0.0, 1.0),
) -> np.ndarray:
    """Stones of girdle ``diameter`` along a polyline (m, 3), centres ``diameter + gap`` apart
    (chord), in ``rows`` parallel rows offset across the curve (in the plane normal to the
    surface normal). ``normals`` (m, 3) gives the surface normal at each point (default ``up``).
    Open curves keep every girdle within the curve's ends and centre the stones along it; closed
    curves space them evenly. Returns (N, 4, 4)."""
    p = _params(
        "pave_curve",
        dict(diameter=diameter, gap=gap, count=count, rows=rows, row_pitch=row_pitch, stagger=stagger, lift=lift),
    )
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2 or not np.isfinite(pts).all():
        raise JewelError("points", f"shape {pts.shape}", "a finite (m, 3) polyline, m >= 2")
    nrm = _curve_normals(pts, normals, up)
    r = p["diameter"] / 2.0
    need = p["diameter"] + p["gap"]
    base = _Curve(pts, nrm, bool(closed))
    if base.length < 1e-9:
        raise JewelError("points", "zero length", "a curve of positive length")
    rows_n = p["rows"]
    pitch_y = p["row_pitch"]
    if pitch_y is None:
        pitch_y = need * (math.sqrt(3) / 2 if p["stagger"] and rows_n > 1 else 1.0)
    for _attempt in range(12):
        placements = _rows_on_curve(base, rows_n, pitch_y, need, r, p, bool(closed))
        bad = spacing_violations(centres(placements), r, p["gap"], 1e-7) if len(placements) else np.zeros((0, 2))
        if not len(bad):
            break
        if p["row_pitch"] is not None and rows_n > 1:
            raise JewelError("row_pitch", p["row_pitch"], "a larger pitch: rows collide here")
        pitch_y *= 1.06
    else:
        raise JewelError("points", "self-approaching curve", "a curve that keeps its stones apart")
    return placements


def _rows_on_curve(base: _Curve, rows: int, pitch_y: float, need: float, r: float, p: dict, closed: bool) -> np.ndarray:
    _, n, t = base.at(base.s)
    side = np.cross(n, t)
    side_len = np.linalg.norm(side, axis=1, keepdims=True)
    if (side_len < 1e-9).any():
        raise JewelError("normals", "parallel to the curve", "normals across the curve")
    side /= side_len
    curves = []
    for k in range(rows):
        off = (k - (rows - 1) / 2.0) * pitch_y
        pts = base.points + off * side + p["lift"] * n / np.linalg.norm(n, axis=1, keepdims=True)
        if closed:
            pts, nn = pts[:-1], base.normals[:-1]
        else:
            nn = base.normals
        curves.append(_Curve(pts, nn, closed))
    # capacity of every row
    layouts = []
    for k, c in enumerate(curves):
        shift = 0.5 * need if (p["stagger"] and k % 2 == 1) else 0.0
        if closed:
            s = c.pack(shift, shift + c.length, need, 10**6)
            # drop stones that come too close to the first one around the loop
            while len(s) > 1 and np.linalg.norm(c.at(s[-1])[0] - c.at(s[0])[0]) < need:
                s = s[:-1]
        else:
            s = c.pack(r + shift, c.length - r, need, 10**6)
        layouts.append(s)
    total = sum(len(s) for s in layouts)
    count = p["count"]
    if count is not None and count > total:
        where = "curve" if rows == 1 else f"curve in {rows} rows"
        raise JewelError("count", count, f"at most {total} for this {where}")
    if count is None:
        counts = [len(s) for s in layouts]
    else:
        counts = _share(count, [len(s) for s in layouts])
    frames = []
    for k, (c, s, m) in enumerate(zip(curves, layouts, counts)):
        if m == 0:
            continue
        shift = 0.5 * need if (p["stagger"] and k % 2 == 1) else 0.0
        if closed:
            even = shift + np.arange(m) * c.length / m
            pe = c.at(even)[0]
            if m > 1 and spacing_violations(pe, r, p["gap"], 1e-7).size:
                even = s[:m]
            s = even
        else:
            s = s[:m]
            used = s[-1] - s[0]
            start = 0.5 * (c.length - used)
            s2 = c.pack(start, c.length - r, need, m)
            if len(s2) == m and s2[0] >= r - 1e-9:
                s = s2
        pos, nrm, tan = c.at(s)
        frames.append(_frames(pos, nrm, tan))
    if not frames:
        return np.zeros((0, 4, 4))
    return np.concatenate(frames)


def _share(count: int, capacity: list[int]) -> list[int]:
    """Split ``count`` over rows as evenly as their capacities allow."""
    out = [0] * len(capacity)
    left = count
    open_rows = [i for i, c in enumerate(capacity) if c > 0]
    while left > 0 and open_rows:
        each = max(left // len(open_rows), 1)
        for i in list(open_rows):
            add = min(each, capacity[i] - out[i], left)
            out[i] += add
            left -= add
            if out[i] >= capacity[i]:
                open_rows.remove(i)
            if left == 0:
                break
    return out


# --- around a ring band ---------------------------------------------------------------------
def around_band(
    outer_radius: float = 10.5,
    width: float = 4.0,
    diameter: float = 1.3,
    gap: float = 0.1,
    count: int | None = None,
    rows: int | None = None,
    start_angle: float = -180.0,
    end_angle: float = 180.0,
    margin: float = 0.0,
    stagger: bool = True,
    lift: float = 0.0,
) -> np.ndarray:
    """Stones on the outer surface of a band about the Y axis (see :func:`.mounts.shank`):
    rows of circles of radius ``outer_radius + lift`` at heights y across ``width``, angles
    measured from the top (+Z) toward +X. A full circle when the arc spans 360 degrees.
    Returns (N, 4, 4) with +Z radial."""
    p = _params(
        "pave_band",
        dict(
            outer_radius=outer_radius,
            width=width,
            diameter=diameter,
            gap=gap,
            count=count,
            rows=rows,
            start_angle=start_angle,
            end_angle=end_angle,
            margin=margin,
            stagger=stagger,
            lift=lift,
        ),
    )
    if p["end_angle"] <= p["start_angle"]:
        raise JewelError("end_angle", p["end_angle"], f"more than start_angle " f"({p['start_angle']:g} deg)")
    big_r = p["outer_radius"] + p["lift"]
    if big_r <= p["diameter"]:
        raise JewelError("lift", p["lift"], f"more than {p['diameter'] - p['outer_radius']:g} mm")
    d, r = p["diameter"], p["diameter"] / 2.0
    need = d + p["gap"]
    if need >= 2 * big_r:
        raise JewelError("diameter", d, f"less than {2 * big_r - p['gap']:.3g} mm on this band")
    usable = p["width"] - 2 * p["margin"] - d
    if usable < -1e-9:
        raise JewelError("width", p["width"], f"at least {d + 2 * p['margin']:g} mm for " f"{d:g} mm stones")
    full = p["end_angle"] - p["start_angle"] >= 360.0 - 1e-9
    step = 2 * math.asin(need / (2 * big_r))
    a0, a1 = math.radians(p["start_angle"]), math.radians(p["end_angle"])
    half_r = 2 * math.asin(min(r / (2 * big_r), 1.0)) * 1.0  # angle the girdle's half takes
    if full:
        per_row = int(math.floor(2 * math.pi / step + 1e-9))
    else:
        span = (a1 - a0) - 2 * half_r
        per_row = int(math.floor(span / step + 1e-9)) + 1 if span >= 0 else 0

    # row pitch across the band that keeps staggered neighbours apart
    def row_dy(angle_step):
        if not p["stagger"]:
            return need
        chord = 2 * big_r * math.sin(angle_step / 4.0)
        return math.sqrt(max(need**2 - chord**2, 0.0))

    angle_step = 2 * math.pi / per_row if (full and per_row) else step
    dy = max(row_dy(angle_step), 1e-6)
    max_rows = int(math.floor(max(usable, 0.0) / dy + 1e-9)) + 1
    # staggered rows on a full circle need the same count on every row
    n_rows = max_rows if p["rows"] is None else p["rows"]
    if n_rows > max_rows:
        raise JewelError("rows", n_rows, f"at most {max_rows} on a {p['width']:g} mm band")
    if per_row < 1:
        total = 0
    else:
        odd_row = (
            per_row
            if full
            else (per_row - 1 if p["stagger"] and n_rows > 1 and (a1 - a0) - 2 * half_r < per_row * step else per_row)
        )
        total = sum(per_row if k % 2 == 0 else odd_row for k in range(n_rows))
    if p["count"] is not None and p["count"] > total:
        raise JewelError("count", p["count"], f"at most {total} for this band")
    capacity = [per_row if k % 2 == 0 else odd_row for k in range(n_rows)] if total else []
    counts = capacity if p["count"] is None else _share(p["count"], capacity)
    ys = (np.arange(n_rows) - (n_rows - 1) / 2.0) * dy
    # Every row takes its stones from one staggered lattice (the densest layout), so that rows
    # holding different counts never collide.
    most = max(counts) if counts else 0
    frames = []
    for k, (y, m) in enumerate(zip(ys, counts)):
        if m == 0:
            continue
        shifted = p["stagger"] and k % 2 == 1
        if full:
            a_step = 2 * math.pi / most
            idx = np.floor(np.arange(m) * most / m + 1e-9)
            angles = a0 + idx * a_step + (0.5 * a_step if shifted else 0.0)
        else:
            lattice = 0.5 * (a0 + a1) + (np.arange(per_row) - (per_row - 1) / 2.0) * step
            if shifted:
                lattice = (lattice + 0.5 * step)[: capacity[k]]
            start = (len(lattice) - m) // 2
            angles = lattice[start : start + m]
        normal = np.stack([np.sin(angles), np.zeros_like(angles), np.cos(angles)], axis=1)
        pos = big_r * normal + np.array([0.0, y, 0.0])
        tangent = np.stack([np.cos(angles), np.zeros_like(angles), -np.sin(angles)], axis=1)
        frames.append(_frames(pos, normal, tangent))
    out = np.concatenate(frames) if frames else np.zeros((0, 4, 4))
    if len(spacing_violations(centres(out), r, p["gap"], 1e-7)):  # a bug, never expected
        raise JewelError("count", p["count"], "a count that fits this band")
    return out


# --- over a surface -------------------------------------------------------------------------
def over_surface(
    mesh: Mesh,
    diameter: float = 1.3,
    gap: float = 0.1,
    count: int | None = None,
    faces=None,
    seed: int = 0,
    lift: float = 0.0,
    candidates: int = 12,
) -> np.ndarray:
    """Poisson-disk scatter of stones over ``mesh`` (or the triangles ``faces`` of it, an index
    array or boolean mask): random area-weighted candidates, accepted in random order when no
    accepted centre is within ``diameter + gap`` (k-d tree). +Z follows the interpolated
    vertex normals. ``count=None`` fills the region; a ``count`` up to what fits returns that
    many, spread over the region. Returns (N, 4, 4)."""
    p = _params(
        "pave_surface", dict(diameter=diameter, gap=gap, count=count, seed=seed, lift=lift, candidates=candidates)
    )
    if not isinstance(mesh, Mesh) or not len(mesh.faces):
        raise JewelError("mesh", type(mesh).__name__, "a Mesh with triangles")
    f = mesh.faces
    if faces is not None:
        sel = np.asarray(faces)
        if sel.dtype == bool:
            if sel.shape != (len(f),):
                raise JewelError("faces", f"mask of shape {sel.shape}", f"a mask of {len(f)}")
            sel = np.nonzero(sel)[0]
        if sel.size == 0 or sel.min() < 0 or sel.max() >= len(f):
            raise JewelError("faces", "indices", f"triangle indices in [0, {len(f) - 1}]")
        f = f[sel]
    v = mesh.vertices
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    total = float(areas.sum())
    if not total > 0 or not np.isfinite(total):
        raise JewelError("faces", "zero area", "a region of positive area")
    need = p["diameter"] + p["gap"]
    # vertex normals (area weighted over the whole mesh)
    all_cross = np.cross(v[mesh.faces[:, 1]] - v[mesh.faces[:, 0]], v[mesh.faces[:, 2]] - v[mesh.faces[:, 0]])
    vn = np.zeros_like(v)
    for k in range(3):
        np.add.at(vn, mesh.faces[:, k], all_cross)
    rng = np.random.default_rng(p["seed"])
    n_cand = int(min(max(p["candidates"] * total / (0.25 * math.pi * need**2), 64), 2_000_000))
    tri = rng.choice(len(f), size=n_cand, p=areas / total)
    u, w = rng.random(n_cand), rng.random(n_cand)
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    pa, pb, pc = a[tri], b[tri], c[tri]
    pts = pa + u[:, None] * (pb - pa) + w[:, None] * (pc - pa)
    nrm = (1 - u - w)[:, None] * vn[f[tri, 0]] + u[:, None] * vn[f[tri, 1]] + w[:, None] * vn[f[tri, 2]]
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    face_n = cross[tri] / np.maximum(np.linalg.norm(cross[tri], axis=1, keepdims=True), 1e-300)
    nrm = np.where(length > 1e-12, nrm / np.maximum(length, 1e-300), face_n)
    # The gap is kept between the girdle centres where the stones end up: lifted along the
    # normal (lifting over a concave region brings them closer together).
    pts = pts + p["lift"] * nrm
    tree = cKDTree(pts)
    radius = need * (1 - 1e-9)
    blocked = np.zeros(n_cand, dtype=bool)
    accepted = []
    stop = p["count"] if p["count"] is not None else n_cand
    for i in range(n_cand):  # candidates are already in random order
        if blocked[i]:
            continue
        accepted.append(i)
        if len(accepted) >= stop:
            break
        blocked[tree.query_ball_point(pts[i], radius)] = True
    accepted = np.array(accepted, dtype=np.int64)
    if p["count"] is not None and p["count"] > len(accepted):
        raise JewelError("count", p["count"], f"at most {len(accepted)} for this surface")
    pos = pts[accepted]
    ref = np.tile([1.0, 0.0, 0.0], (len(accepted), 1))
    return _frames(pos, nrm[accepted], ref)


# --- shared prongs / beads ------------------------------------------------------------------
def prong_points(
    placements: np.ndarray, diameter: float, gap: float, reach: float = 0.5, prong_diameter: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Bead positions (B, 3) and normals (B, 3): the middle of the gap between every pair of
    neighbouring girdles (gap + ``reach`` or closer), merged when beads would overlap."""
    pl = np.asarray(placements, float)
    if len(pl) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3))
    c = centres(pl)
    nz = pl[:, :3, 2]
    r = diameter / 2.0
    pairs = cKDTree(c).query_pairs(diameter + gap + reach, output_type="ndarray")
    if not len(pairs):
        return np.zeros((0, 3)), np.zeros((0, 3))
    pts = 0.5 * (c[pairs[:, 0]] + c[pairs[:, 1]])
    nrm = nz[pairs[:, 0]] + nz[pairs[:, 1]]
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    # merge beads closer than a bead diameter (greedy, in order)
    close = cKDTree(pts).query_pairs(prong_diameter, output_type="ndarray")
    keep = np.ones(len(pts), dtype=bool)
    if len(close):
        close = close[np.lexsort((close[:, 1], close[:, 0]))]
        for i, j in close:
            if keep[i] and keep[j]:
                keep[j] = False
    del r
    return pts[keep], nrm[keep]


def shared_prongs(
    placements: np.ndarray,
    diameter: float = 1.3,
    gap: float = 0.1,
    prong_diameter: float = 0.5,
    height: float = 0.4,
    depth: float = 0.6,
    reach: float = 0.5,
    segments: int = 8,
) -> Mesh:
    """Beads (small closed cylinders along the local normal, ``depth`` below to ``height`` above
    the girdle plane) at the gaps between neighbouring stones of ``placements``."""
    p = _params(
        "shared_prongs", dict(prong_diameter=prong_diameter, height=height, depth=depth, reach=reach, segments=segments)
    )
    pts, nrm = prong_points(placements, float(diameter), float(gap), p["reach"], p["prong_diameter"])
    if not len(pts):
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    prof = circle(p["prong_diameter"] / 2.0, p["segments"])
    k = p["segments"]
    helper = np.where(np.abs(nrm[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    ex = np.cross(nrm, helper)
    ex /= np.linalg.norm(ex, axis=1, keepdims=True)
    ey = np.cross(nrm, ex)
    # one template cylinder, instanced
    template = sweep(
        prof,
        np.array([[0.0, 0.0, -p["depth"]], [0.0, 0.0, p["height"]]]),
        np.tile([1.0, 0.0, 0.0], (2, 1)),
        np.tile([0.0, 1.0, 0.0], (2, 1)),
        False,
    )
    tv = template.vertices
    verts = (
        pts[:, None, :]
        + tv[None, :, 0:1] * ex[:, None, :]
        + tv[None, :, 1:2] * ey[:, None, :]
        + tv[None, :, 2:3] * nrm[:, None, :]
    )
    nv = len(tv)
    faces = template.faces[None, :, :] + (np.arange(len(pts)) * nv)[:, None, None]
    del k
    return Mesh(verts.reshape(-1, 3), faces.reshape(-1, 3))
