# SPDX-License-Identifier: GPL-3.0-or-later
"""Rigid pose of a wrist or neck modelled as a cylinder (bracelet, necklace).

Model: on the first frame the wrist/neck is a cylinder of known radius (mm) whose axis is
vertical in the image and passes through the horizontal centre of the marked region; the
region's width is the silhouette width, which fixes the depth
``Z = r * sqrt(1 + (2 f / width)^2)`` (tangent rays of a cylinder). Feature points inside the
region are back-projected onto the cylinder (ray-cylinder intersection, near side) and become
3D model points. Per frame: pyramidal LK with a forward-backward check, then ``solvePnPRansac``
(robust) seeded with the previous pose and refined by Levenberg-Marquardt on the inliers.
Points that fail are dropped; the set is re-seeded from the current pose when it thins out.
When lost, ORB matches against the first frame (with their 3D model points) give a PnP
re-detection. The anchor is the back-projected anchor point, re-projected with the pose; the
rotation is relative to the first frame (OpenCV camera axes); ``position_mm`` is the anchor in
camera coordinates.

Silhouette term (``SilhouetteOptions``, on by default). *Segmentation*: a colour model learned on
the first frame, a BGR histogram (``bins`` per channel) of the limb (the region's central
``1 - 2 * inset`` of its width) against the background (two bands beside the region, ``band``
region widths wide, over the rows the contours use); a pixel's limb probability is
``p = h_limb / (h_limb + h_back)`` (each histogram normalised, plus a small prior), lightly
smoothed. *Occluding contours*: for a cylinder of radius r (axis = model y) seen from the camera
centre ``o`` (model frame), the two limb lines are the surface generators at angles
``atan2(o_z, o_x) +- acos(r / |o_xz|)``, exact lines in the image (no distortion); they are used
over ``span`` times the region's height (model y range, about its centre row). *Observed
edges*: ``samples`` points along each predicted line; along its outward normal, within
``+-search`` px, the step in ``p`` (mean over ``window`` px inside minus outside, sub-pixel by a
parabola) is the edge, kept when the step is at least ``contrast`` from a limb-like inner side
(mean ``p >= inside_min``) to a background-like outer side (``p <= outside_max``). *Joint fit*:
``scipy.optimize.least_squares`` over (rvec, tvec) from the points-only PnP pose, residuals =
point reprojection errors (px, RANSAC inliers) and the signed distances (px) of the edge points
to the re-computed projected limb lines, the latter scaled by
``sqrt(weight * n_point_residuals / n_edge_residuals)`` so that the silhouette has ``weight``
times the total weight of the points; robust ``soft_l1`` loss with ``f_scale`` px; edges are
re-measured at the new pose ``iterations`` times. *Fallback*: the points-only pose is kept (note
``"points only (silhouette ...)"``, confidence x 0.9) when either line has fewer than
``min_fraction`` valid samples, the median edge residual after the fit exceeds
``max_residual`` px, or the fit moves the pose implausibly (over ``max_jump_deg``); otherwise
the note says ``"points+silhouette"``. Edges are searched first near the contours of the
points-only pose, then (too few found: the points may have slipped) near the previous frame's.
Re-detected (recovered) frames refine the ORB inliers' pose the same way. Defaults: weight 3
(the two lines carry the depth and the tilt that a narrow strip of points leaves poorly
determined), ``f_scale`` 1 px, 2 x 32 edge samples over twice the region's height.
``CylinderTracker(..., silhouette=True | False | SilhouetteOptions(...))``; the command line
uses the defaults. Assumptions: the background beside the limb differs in colour from it (the
model is learned once; where background or lighting makes the two alike, the edge checks
above are meant to turn the frame into a points-only one); the limb is a straight cylinder of
the given radius over the span.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cloth import FrameResult, to_gray
from .features import match_reference
from .homography import DegenerateHomography, default_intrinsics, fit_homography


@dataclass
class RigidResult(FrameResult):
    position: np.ndarray | None = None


@dataclass
class SilhouetteOptions:
    """Parameters of the silhouette term (see the module docstring)."""

    enabled: bool = True
    bins: int = 16
    """colour histogram bins per BGR channel"""
    inset: float = 0.15
    """share of the region width left out on each side when learning the limb colours"""
    band: float = 1.0
    """width of each background band beside the region, in region widths"""
    span: float = 2.0
    """length of the contour lines used, in region heights"""
    samples: int = 32
    """edge samples per contour line"""
    search: float = 6.0
    """px searched either side of the predicted contour"""
    window: float = 3.0
    """px averaged either side of a candidate edge"""
    contrast: float = 0.3
    """minimum step in limb probability (inside minus outside) for a valid edge"""
    inside_min: float = 0.6
    """minimum mean limb probability on the inner side of a valid edge"""
    outside_max: float = 0.4
    """maximum mean limb probability on the outer side of a valid edge"""
    min_fraction: float = 0.4
    """minimum share of valid samples on each line, else points only"""
    max_residual: float = 1.5
    """px, maximum median |edge residual| after the fit, else points only"""
    max_jump_deg: float = 10.0
    """maximum rotation change from the points-only pose, else points only"""
    weight: float = 3.0
    """total weight of the silhouette residuals relative to the point residuals (the edges are
    fewer than the points but carry the depth and tilt that a narrow patch of points leaves
    poorly determined)"""
    f_scale: float = 1.0
    """px, scale of the soft_l1 loss"""
    iterations: int = 2
    """edge re-measurements (each followed by a joint fit)"""


def cylinder_contours(K, R, t, radius, y0, y1):
    """The two occluding (limb) lines of the cylinder ``x^2 + z^2 = r^2`` (model frame, axis y)
    between model heights ``y0`` and ``y1``, seen with pose (R, t): image end points, shape
    (2 lines, 2 ends, 2), ordered left then right in the image; ``None`` when the camera is
    inside the cylinder or behind it."""
    R = np.asarray(R, float)
    t = np.asarray(t, float).ravel()
    o = -R.T @ t
    d = math.hypot(o[0], o[2])
    if not math.isfinite(d) or d <= radius * 1.0001:
        return None
    alpha, beta = math.atan2(o[2], o[0]), math.acos(radius / d)
    c1, s1 = math.cos(alpha - beta), math.sin(alpha - beta)
    c2, s2 = math.cos(alpha + beta), math.sin(alpha + beta)
    P = np.array(
        [
            [c1 * radius, y0, s1 * radius],
            [c1 * radius, y1, s1 * radius],
            [c2 * radius, y0, s2 * radius],
            [c2 * radius, y1, s2 * radius],
        ]
    )
    x = (P @ R.T + t) @ np.asarray(K, float).T
    if np.any(x[:, 2] <= 1e-6):
        return None
    e = (x[:, :2] / x[:, 2:3]).reshape(2, 2, 2)
    if e[0, 0, 0] + e[0, 1, 0] > e[1, 0, 0] + e[1, 1, 0]:
        e = e[::-1]
    return e


def _line_distance(lines, side, pts):
    """Signed distances of ``pts`` (M,2) to lines[side] (M line indices)."""
    a, b = lines[side, 0], lines[side, 1]
    d = b - a
    n = np.hypot(d[:, 0], d[:, 1])
    return (d[:, 0] * (pts[:, 1] - a[:, 1]) - d[:, 1] * (pts[:, 0] - a[:, 0])) / np.maximum(n, 1e-9)


class Silhouette:
    """Colour model of the limb against its background, learned on the first frame, and
    sub-pixel measurement of its occluding edges near predicted contour lines."""

    def __init__(self, frame, region, y_range_img, opt: SilhouetteOptions):
        self.opt = opt
        img = self._bgr(frame)
        h, w = img.shape[:2]
        x0, y0, x1, y1 = region
        rw = max(x1 - x0, 2.0)
        ya, yb = int(max(0, np.floor(y_range_img[0]))), int(min(h, np.ceil(y_range_img[1])))
        fx0, fx1 = int(np.ceil(x0 + opt.inset * rw)), int(np.floor(x1 - opt.inset * rw))
        fg = img[int(max(0, y0)) : int(min(h, y1)), max(0, fx0) : min(w, fx1)].reshape(-1, 3)
        bw = max(int(opt.band * rw), 4)
        gap = 3
        lb = img[ya:yb, max(0, int(x0) - gap - bw) : max(0, int(x0) - gap)].reshape(-1, 3)
        rb = img[ya:yb, min(w, int(np.ceil(x1)) + gap) : min(w, int(np.ceil(x1)) + gap + bw)]
        bg = np.concatenate([lb, rb.reshape(-1, 3)])
        self.ok = len(fg) >= 50 and len(bg) >= 50
        self.why = "" if self.ok else "no room to learn the colour model"
        nb = max(2, int(opt.bins))
        self.q = 256.0 / nb
        self.nb = nb
        if self.ok:
            hf = np.bincount(self._index(fg), minlength=nb**3).astype(np.float64)
            hb = np.bincount(self._index(bg), minlength=nb**3).astype(np.float64)
            pf = (hf + 0.1) / (hf.sum() + 0.1 * nb**3)
            pb = (hb + 0.1) / (hb.sum() + 0.1 * nb**3)
            self.lut = (pf / (pf + pb)).astype(np.float32)

    @staticmethod
    def _bgr(frame):
        f = np.asarray(frame)
        if f.dtype != np.uint8:
            f = np.clip(np.nan_to_num(f.astype(np.float32)), 0, 255).astype(np.uint8)
        if f.ndim == 2:
            f = np.dstack([f] * 3)
        return f[..., :3]

    def _index(self, px):
        b = (px.astype(np.int32) * self.nb) // 256
        return (b[..., 0] * self.nb + b[..., 1]) * self.nb + b[..., 2]

    def measure(self, frame, lines, axis_mid):
        """Edge points near the predicted ``lines`` (2,2,2): (points (M,2), side (M,), valid
        share per line (2,))."""
        import cv2

        o = self.opt
        img = self._bgr(frame)
        h, w = img.shape[:2]
        n = max(int(o.samples), 2)
        step = 0.5
        s = np.arange(-o.search, o.search + 1e-9, step)
        u = (np.arange(n) + 0.5) / n
        P = lines[:, :1] + u[None, :, None] * (lines[:, 1:2] - lines[:, :1])  # (2,n,2)
        d = lines[:, 1] - lines[:, 0]
        nrm = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
        mid = lines.mean(1)
        sgn = np.sign(np.sum((mid - axis_mid) * nrm, 1))
        nrm = nrm * np.where(sgn == 0, 1, sgn)[:, None]  # outward
        C = P[:, :, None, :] + s[None, None, :, None] * nrm[:, None, None, :]  # (2,n,S,2)
        lo = np.floor(C.reshape(-1, 2).min(0)).astype(int) - 3
        hi = np.ceil(C.reshape(-1, 2).max(0)).astype(int) + 4
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, [w, h])
        if np.any(hi - lo < 4):
            return np.zeros((0, 2)), np.zeros(0, int), np.zeros(2)
        roi = img[lo[1] : hi[1], lo[0] : hi[0]]
        pm = self.lut[self._index(roi)]
        pm = cv2.GaussianBlur(pm, (0, 0), 0.7)
        mx = (C[..., 0] - lo[0]).astype(np.float32).reshape(2 * n, -1)
        my = (C[..., 1] - lo[1]).astype(np.float32).reshape(2 * n, -1)
        prof = cv2.remap(pm, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
        inside_img = (
            ((C[..., 0] >= 0) & (C[..., 0] <= w - 1) & (C[..., 1] >= 0) & (C[..., 1] <= h - 1))
            .reshape(2 * n, -1)
            .all(1)
        )
        k = max(int(round(o.window / step)), 1)
        cs = np.concatenate([np.zeros((2 * n, 1)), np.cumsum(np.nan_to_num(prof), 1)], 1)
        L = prof.shape[1]
        ks = np.arange(k, L - k + 1)
        inner = (cs[:, ks] - cs[:, ks - k]) / k
        outer = (cs[:, ks + k] - cs[:, ks]) / k
        score = inner - outer
        j = np.argmax(score, 1)
        best = score[np.arange(2 * n), j]
        jj = np.clip(j, 1, score.shape[1] - 2)
        sm, s0, sp = (score[np.arange(2 * n), jj - 1], score[np.arange(2 * n), jj], score[np.arange(2 * n), jj + 1])
        den = sm - 2 * s0 + sp
        delta = np.where(np.abs(den) > 1e-9, 0.5 * (sm - sp) / np.where(den == 0, 1, den), 0.0)
        delta = np.clip(delta, -0.5, 0.5)
        pos = s[0] + (ks[jj] - 0.5 + delta) * step  # boundary between samples ks-1 and ks
        r_ = np.arange(2 * n)
        valid = (
            inside_img
            & np.isfinite(prof).all(1)
            & (best >= o.contrast)
            & (inner[r_, j] >= o.inside_min)
            & (outer[r_, j] <= o.outside_max)
            & (j > 0)
            & (j < score.shape[1] - 1)
        )
        E = P.reshape(-1, 2) + pos[:, None] * np.repeat(nrm, n, 0)
        side = np.repeat([0, 1], n)
        frac = valid.reshape(2, n).mean(1)
        return E[valid], side[valid], frac


def backproject_cylinder(pts, K, R, t, radius):
    """Model-frame points (N,3) where the pixels' rays first hit the cylinder x^2+z^2 = r^2
    (model frame: axis along y); NaN rows where a ray misses."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    d = np.c_[pts, np.ones(len(pts))] @ np.linalg.inv(K).T
    o_m = -R.T @ t
    d_m = d @ R  # R^T d for each row
    a = d_m[:, 0] ** 2 + d_m[:, 2] ** 2
    b = 2 * (o_m[0] * d_m[:, 0] + o_m[2] * d_m[:, 2])
    c = o_m[0] ** 2 + o_m[2] ** 2 - radius**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (-b - np.sqrt(disc)) / (2 * a)
    s = np.where((disc >= 0) & (s > 0), s, np.nan)
    return o_m + s[:, None] * d_m


class CylinderTracker:
    def __init__(
        self,
        first_frame,
        region,
        anchor,
        K=None,
        radius_mm: float = 30.0,
        fps: float = 30.0,
        max_points: int = 300,
        silhouette: bool | SilhouetteOptions = True,
    ):
        g = to_gray(first_frame)
        self.shape = g.shape
        h, w = g.shape
        self.K = default_intrinsics(w, h) if K is None else np.asarray(K, float)
        self.r = float(radius_mm)
        self.fps = fps
        self.max_points = max_points
        x0, y0, x1, y1 = region
        f, cx, cy = self.K[0, 0], self.K[0, 2], self.K[1, 2]
        width = max(x1 - x0, 2.0)
        Z = self.r * np.sqrt(1 + (2 * f / width) ** 2)
        self.R0 = np.eye(3)
        self.t0 = np.array([((x0 + x1) / 2 - cx) * Z / f, (anchor[1] - cy) * Z / f, Z])
        self.rvec = np.zeros((3, 1))
        self.tvec = self.t0.reshape(3, 1).copy()
        A = backproject_cylinder([anchor], self.K, self.R0, self.t0, self.r)[0]
        if not np.all(np.isfinite(A)):  # anchor at the silhouette edge: clamp to the surface
            A = np.array([np.clip(anchor[0] - (x0 + x1) / 2, -1, 1) * 0, 0.0, -self.r])
        self.A = A
        self.region = region
        if isinstance(silhouette, SilhouetteOptions):
            self.sil_opt = silhouette
        else:
            self.sil_opt = SilhouetteOptions(enabled=bool(silhouette))
        # model heights of the contour lines: `span` region heights about the region's centre
        ym = ((y0 + y1) / 2 - cy) * Z / f - self.t0[1]
        half = 0.5 * self.sil_opt.span * max(y1 - y0, 2.0) * Z / f
        self.y_range = (ym - half, ym + half)
        self.sil = None
        if self.sil_opt.enabled:
            rows = (cy + (ym - half + self.t0[1]) * f / Z, cy + (ym + half + self.t0[1]) * f / Z)
            self.sil = Silhouette(first_frame, region, rows, self.sil_opt)
        self.g8_0 = np.clip(g, 0, 255).astype(np.uint8)
        self.prev = self.g8_0
        self.index = 0
        self.lost = False
        self._orb = None
        self._seed(self.g8_0, np.eye(3), self.t0)
        self.P_img0 = self.img.copy()
        self.first = self._result(1.0, "first frame")

    def _mask(self, R, t):
        """Mask of the cylinder patch corresponding to the first-frame region."""
        x0, y0, x1, y1 = self.region
        m = np.zeros(self.shape, np.uint8)
        uu = np.linspace(x0, x1, 12)
        vv = np.linspace(y0, y1, 12)
        grid = np.array([(u, v) for v in vv for u in uu])
        M = backproject_cylinder(grid, self.K, self.R0, self.t0, self.r)
        M = M[np.isfinite(M).all(1)]
        if len(M) < 3:
            return m
        import cv2

        p, _ = cv2.projectPoints(M, cv2.Rodrigues(R)[0], t.reshape(3, 1), self.K, None)
        hull = cv2.convexHull(p.reshape(-1, 2).astype(np.float32)).astype(np.int32)
        cv2.fillConvexPoly(m, hull, 255)
        return m

    def _seed(self, g8, R, t):
        import cv2

        mask = self._mask(R, t)
        pts = cv2.goodFeaturesToTrack(g8, self.max_points, 0.01, 5, mask=mask)
        pts = np.zeros((0, 2)) if pts is None else pts.reshape(-1, 2).astype(float)
        M = backproject_cylinder(pts, self.K, R, t, self.r) if len(pts) else np.zeros((0, 3))
        ok = np.isfinite(M).all(1)
        self.img, self.model = pts[ok], M[ok]
        self.n_seed = max(len(self.img), 1)

    def step(self, frame) -> RigidResult:
        """Track one more frame."""
        from .blas import one_thread

        with one_thread():
            return self._step(frame)

    def _step(self, frame) -> RigidResult:
        import cv2

        self.index += 1
        g = to_gray(frame)
        note = ""
        if g.shape != self.shape:
            g = cv2.resize(g, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_AREA)
            frame = cv2.resize(np.asarray(frame), (self.shape[1], self.shape[0]), interpolation=cv2.INTER_AREA)
            note = "frame resized to the first frame's size"
        g8 = np.clip(g, 0, 255).astype(np.uint8)
        if float(g.std()) < 2.0:
            return self._lose(g8, "blank frame")
        if not self.lost and len(self.img) >= 6:
            prev_pose = np.r_[self.rvec.ravel(), self.tvec.ravel()]
            p0 = self.img.astype(np.float32).reshape(-1, 1, 2)
            lk = dict(
                winSize=(21, 21), maxLevel=3, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.01)
            )
            p1, st, _ = cv2.calcOpticalFlowPyrLK(self.prev, g8, p0, None, **lk)
            pb, st2, _ = cv2.calcOpticalFlowPyrLK(g8, self.prev, p1, None, **lk)
            fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
            ok = (st.ravel() == 1) & (st2.ravel() == 1) & (fb < 1.0)
            if ok.sum() >= 6 and self._pnp(self.model[ok], p1.reshape(-1, 2)[ok], guess=True):
                keep = np.flatnonzero(ok)[self._inl]
                scale = 1.0
                if self.sil is not None:
                    used, why = self._refine_silhouette(
                        frame, self.model[keep], p1.reshape(-1, 2)[keep].astype(float), prev_pose
                    )
                    sil_note = "points+silhouette" if used else f"points only ({why})"
                    note = (note + "; " if note else "") + sil_note
                    scale = 1.0 if used else 0.9
                self.img, self.model = p1.reshape(-1, 2)[keep].astype(float), self.model[keep]
                self.prev = g8
                R = cv2.Rodrigues(self.rvec)[0]
                if len(self.img) < 0.5 * self.n_seed:
                    self._seed(g8, R, self.tvec.ravel())
                return self._result(scale * min(1.0, len(keep) / max(0.5 * self.n_seed, 1)), note)
            return self._lose(g8, "lost (too few consistent points)")
        if self._redetect(g8):
            self.lost = False
            self.prev = g8
            note = (note + "; " if note else "") + "recovered"
            if self.sil is not None:
                used, why = self._refine_silhouette(frame, *self._redetected)
                note += "; " + ("points+silhouette" if used else f"points only ({why})")
            self._seed(g8, cv2.Rodrigues(self.rvec)[0], self.tvec.ravel())
            return self._result(0.5, note)
        return self._lose(g8, "lost")

    def _pnp(self, M, p, guess) -> bool:
        import cv2

        if len(M) < 6:
            return False
        rv, tv = self.rvec.copy(), self.tvec.copy()
        ok, rv, tv, inl = cv2.solvePnPRansac(
            M,
            p.astype(np.float64),
            self.K,
            None,
            rv,
            tv,
            useExtrinsicGuess=guess,
            iterationsCount=100,
            reprojectionError=2.0,
            confidence=0.99,
            flags=cv2.SOLVEPNP_ITERATIVE,
        )
        if not ok or inl is None or len(inl) < max(6, 0.3 * len(M)):
            return False
        inl = inl.ravel()
        rv, tv = cv2.solvePnPRefineLM(M[inl], p[inl].astype(np.float64), self.K, None, rv, tv)
        if not (np.all(np.isfinite(rv)) and np.all(np.isfinite(tv))) or tv[2, 0] <= self.r:
            return False
        self.rvec, self.tvec, self._inl = rv, tv, inl
        return True

    def _refine_silhouette(self, frame, M, p, prev_pose=None):
        """Joint robust fit of points and occluding contours, from the points-only pose;
        updates the pose when the silhouette is reliable. The edges are first searched near
        the contours of the points-only pose, then (when too few are found there: the points
        may have slipped) near those of the previous frame's pose. Returns (used, reason)."""
        import cv2
        from scipy.optimize import least_squares

        o = self.sil_opt
        if not self.sil.ok:
            return False, f"silhouette unreliable: {self.sil.why}"
        y0, y1 = self.y_range
        K, r = self.K, self.r
        x = np.r_[self.rvec.ravel(), self.tvec.ravel()]
        R_pnp = cv2.Rodrigues(self.rvec)[0]
        n_p = 2 * len(M)

        def pose(x):
            return cv2.Rodrigues(x[:3].reshape(3, 1))[0], x[3:]

        def edges(x):
            R, t = pose(x)
            lines = cylinder_contours(K, R, t, r, y0, y1)
            if lines is None:
                return None
            am = K @ (R @ np.array([0.0, 0.5 * (y0 + y1), 0.0]) + t)
            return self.sil.measure(frame, lines, am[:2] / am[2])

        for it in range(max(int(o.iterations), 1)):
            m = edges(x)
            if it == 0 and prev_pose is not None and (m is None or m[2].min() < o.min_fraction):
                m = edges(prev_pose)
            if m is None:
                return False, "silhouette unreliable: degenerate contour"
            E, side, frac = m
            if frac.min() < o.min_fraction or len(E) < 6:
                return False, f"silhouette unreliable: {100 * frac.min():.0f} % edges found"
            ws = np.sqrt(o.weight * n_p / len(E))

            def edge_res(x):
                ln = cylinder_contours(K, *pose(x), r, y0, y1)
                if ln is None:
                    return np.full(len(E), 1e3)
                return ws * _line_distance(ln, side, E)

            def fun(x):
                q, _ = cv2.projectPoints(M, x[:3], x[3:], K, None)
                return np.r_[(q.reshape(-1, 2) - p).ravel(), edge_res(x)]

            def jac(x):
                # points: OpenCV's analytic Jacobian; edges: forward differences (few rows)
                _, J = cv2.projectPoints(M, x[:3], x[3:], K, None)
                e0 = edge_res(x)
                Je = np.empty((len(E), 6))
                for k in range(6):
                    h = 1e-6 if k < 3 else 1e-4
                    dx = np.zeros(6)
                    dx[k] = h
                    Je[:, k] = (edge_res(x + dx) - e0) / h
                return np.r_[J[:, :6], Je]

            sol = least_squares(
                fun,
                x,
                jac=jac,
                loss="soft_l1",
                f_scale=o.f_scale,
                method="trf",
                x_scale=np.r_[np.full(3, 0.01), np.full(3, 1.0)],
                max_nfev=50,
            )
            if not np.all(np.isfinite(sol.x)):
                return False, "silhouette unreliable: fit failed"
            x = sol.x
        R, t = pose(x)
        ln = cylinder_contours(K, R, t, r, y0, y1)
        if ln is None or t[2] <= r:
            return False, "silhouette unreliable: degenerate contour"
        med = float(np.median(np.abs(_line_distance(ln, side, E))))
        if med > o.max_residual:
            return False, f"silhouette unreliable: edge residual {med:.1f} px"
        jump = np.degrees(np.linalg.norm(cv2.Rodrigues(R @ R_pnp.T)[0]))
        if jump > o.max_jump_deg:
            return False, f"silhouette unreliable: pose jump {jump:.1f} deg"
        self.rvec, self.tvec = x[:3].reshape(3, 1).copy(), x[3:].reshape(3, 1).copy()
        return True, ""

    def _redetect(self, g8) -> bool:
        import cv2

        if self._orb is None:
            self._orb = cv2.ORB_create(1000)
            kp, des = self._orb.detectAndCompute(self.g8_0, self._mask(self.R0, self.t0))
            pts = np.array([k.pt for k in kp]) if kp else np.zeros((0, 2))
            M = backproject_cylinder(pts, self.K, self.R0, self.t0, self.r) if len(pts) else pts
            ok = np.isfinite(M).all(1) if len(pts) else np.zeros(0, bool)
            self._orb_M = M[ok] if len(pts) else M
            self._orb_des = des[ok] if des is not None and len(pts) else None
        if self._orb_des is None or len(self._orb_M) < 8:
            return False
        found = match_reference(self._orb, self._orb_des, g8)
        if found is None:
            return False
        kp, good = found
        M = self._orb_M[[m.queryIdx for m in good]]
        p = np.array([kp[m.trainIdx].pt for m in good])
        if not (self._pnp(M, p, guess=True) and len(self._inl) >= 10):
            return False
        self._redetected = (M[self._inl], p[self._inl].astype(float))
        return True

    def _lose(self, g8, note) -> RigidResult:
        self.lost = True
        return RigidResult(self.index, self.index / self.fps, True, 0.0, note=note)

    def _result(self, confidence, note="") -> RigidResult:
        import cv2

        R = cv2.Rodrigues(self.rvec)[0]
        t = self.tvec.ravel()
        X = R @ self.A + t
        a = self.K @ X
        anchor = a[:2] / a[2]
        H = cond = None
        try:
            # homography of the tracked points, first frame -> now (reported for completeness)
            p0, _ = cv2.projectPoints(self.model, np.zeros(3), self.t0, self.K, None)
            fit = fit_homography(p0.reshape(-1, 2), self.img, threshold=2.0)
            H, cond = fit.H, fit.condition
        except DegenerateHomography:
            pass
        if not (np.all(np.isfinite(anchor)) and np.all(np.isfinite(R))):
            return RigidResult(self.index, self.index / self.fps, True, 0.0, note="non-finite pose")
        return RigidResult(
            self.index, self.index / self.fps, False, float(confidence), anchor, H, R, cond, None, note, position=X
        )
