# SPDX-License-Identifier: GPL-3.0-or-later
"""Local refinement of the anchor: the first frame's texture around the anchor, warped by the
cloth mesh, matched again to the current frame with a warp of its own.

The mesh (:mod:`.cloth`) follows the cloth as a whole; its smoothness prior and its cell size
keep it from following a bend or a fold shorter than a few cells, so on its own the anchor
would follow the sway and not the bend. Here a square patch of the first frame around the
anchor (``2 * radius + 1`` pixels a side, at most 33 samples a side, a Gaussian window) is
mapped by

    x(p) = M(p) + sum_k c_k b_k((p - a0) / radius),   b = [1, u, v, u^2, u v, v^2]

where ``M`` is the current mesh warp (itself smoothed over the patch into the same quadratic
basis, so that its kinks between triangles do not bias the patch) and the 12 coefficients
``c`` (a quadratic displacement field per axis) are estimated by robust Gauss-Newton (Tukey
weights from the MAD of the residuals; solid groups of rejected pixels masked with their rim,
as an occluder; saturated highlights left out where the exposure changed them) against the
first frame, with a gain, a gain gradient across the patch and an offset of the patch's own
(the local shading of a fold). The prior on ``c`` is weak: a standard deviation of
:data:`MESH_SIGMA` pixels towards the mesh, orders of magnitude below the data wherever the
patch has texture, so nothing pulls the anchor back to the global motion; along an edge (a
direction the patch knows :data:`ANISOTROPY` times less well than its best one) the last
correction holds, fading towards the mesh (:data:`HOLD`). Because the reference is the first
frame, nothing accumulates. The coefficients carry over from frame to frame (a travelling bend
moves little between frames).
The anchor is ``x(a0)``; the local affine part gives the orientation its local in-plane
motion (:meth:`AnchorPatch.local_points`).

No single size suits every cloth: a larger patch averages more noise away, a smaller one is
not bent by a fold inside the larger one nor lets a fine weave slip by a thread.
:class:`PatchLadder` refines patches of several radii and takes, frame by frame, the largest
whose warp explains the smallest one's pixels about as well as the smallest one does.

The refinement is refused (the mesh's anchor plus the last correction, fading towards the
mesh, is used) when the patch is mostly occluded or saturated, when its match is poor, or when
the cloth's scale has changed so much that a fixed-size patch no longer fits it.
"""

from __future__ import annotations

import numpy as np

from .sampling import (
    CLIP_TOLERANCE,
    StackCache,
    bilinear,
    clipped_map,
    mask_occluder,
    normalized_correlation,
    tukey,
)

BASIS = 6
WINDOW = 0.6
"""Standard deviation of the patch's Gaussian window, as a fraction of its radius."""
MAX_SMEAR = 24
"""Longest motion blur (pixels) a template is smeared by."""
MIN_SCALE, MAX_SCALE = 0.6, 1.7
"""Local scale range (current / first frame) inside which the patch refines the anchor."""


MESH_SIGMA = 2.0
"""Prior standard deviation (pixels) of the correction's translation and linear terms: where
the patch's own texture does not determine a direction (an edge, a plain patch, pixels hidden
by an occluder) the anchor stays with the mesh; where it does, the data outweigh it by orders
of magnitude."""
ANISOTROPY = 0.02
"""Directions of the translation (and of the linear terms) that the patch's texture fixes
less than this fraction as well as its best one (along an edge) are held, in proportion, at
the last frame's correction (fading, :data:`HOLD`): they would otherwise wander with the
noise and the exposure."""
SPAN = 4.0
"""The smallest patch of a ladder spans at least this many correlation lengths of its
texture (:func:`correlation_length`) in radius (:class:`.cloth.ClothTracker` applies it)."""
MISFIT = 0.1
"""A larger patch is taken when its warp leaves at most this much more residual (relative)
over the smallest patch's pixels than the smallest patch's own warp..."""
MISFIT_FLOOR = 0.5
"""...plus this (grey levels squared)."""
BLUR_RATIO = 3.0
"""A patch is a candidate under motion blur when its radius is at least this many times the
length of the smear."""
CORE = 12.0
"""Radius (pixels) around the anchor that must agree with the first frame, whatever the
patch's size."""
JUMP = 2.0
"""Largest change (pixels) of a patch's correction from one frame to the next, growing by
half of it for every frame the patch was refused; a larger change is refused (a patch partly
hidden can slide along what is left in view)."""
HOLD = 0.9
"""Share of its correction that a patch keeps from one frame to the next where nothing
determines it: in the directions its texture does not fix (:data:`ANISOTROPY`) and, all of
it, while the patch is refused. The mesh is the prior: a correction that nothing confirms
returns to it within about ``1 / (1 - HOLD)`` frames instead of holding whatever it was when
the data last spoke (the pull of an occluder, say)."""
MIN_INLIERS = 0.6
"""Smallest window-weighted fraction of the patch that must agree with the first frame for the
correction to be taken (an occluder over the rest)."""

PRECISION = 0.08
"""Target standard deviation (pixels) of the anchor's refinement at a noise of ``NOISE`` grey
levels, from the Gauss-Newton normal matrix of the first frame's patch (Cramer-Rao bound):
the patch grows until its texture reaches it."""
NOISE = 2.0


def _gradients(img: np.ndarray, sigma: float):
    import cv2

    f = img.astype(np.float32)
    if sigma > 0:
        f = cv2.GaussianBlur(f, (0, 0), sigma)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    return f, gx, gy


def patch_stride(radius: float) -> int:
    """Pixel stride of a patch of ``radius``: at most 33 samples a side."""
    return max(1, int(np.ceil((2 * float(radius) + 1) / 33.0)))


def _patch_pixels(shape, anchor, radius, region):
    """Integer pixels of the patch inside the frame and the region, :func:`patch_stride`
    apart (33 x 33 samples at most)."""
    h, w = shape
    ax, ay = float(anchor[0]), float(anchor[1])
    x0, y0, x1, y1 = region
    st = patch_stride(radius)
    xs = np.arange(np.ceil(max(ax - radius, x0, 0)), np.floor(min(ax + radius, x1, w - 1)) + 1, st)
    ys = np.arange(np.ceil(max(ay - radius, y0, 0)), np.floor(min(ay + radius, y1, h - 1)) + 1, st)
    px, py = np.meshgrid(xs, ys)
    return np.c_[px.ravel(), py.ravel()]


def _patch_grid(P) -> tuple:
    """Rows and columns of the patch pixels (a regular grid, row by row)."""
    nx = len(np.unique(P[:, 0])) if len(P) else 0
    return (len(P) // nx, nx) if nx else (0, 0)


def anchor_precision(template: np.ndarray, anchor, radius: float, region, sigma: float = 0.8) -> float:
    """Predicted standard deviation (pixels) of the refined anchor for a patch of ``radius``."""
    f, gx, gy = _gradients(template, sigma)
    P = _patch_pixels(template.shape, anchor, radius, region)
    if len(P) < 25:
        return float("inf")
    yi, xi = P[:, 1].astype(int), P[:, 0].astype(int)
    d = (P - np.asarray(anchor, float)) / radius
    B = _basis(d)
    w = np.exp(-0.5 * (d**2).sum(1) / WINDOW**2)
    Ix, Iy, T = gx[yi, xi].astype(float), gy[yi, xi].astype(float), f[yi, xi].astype(float)
    J = np.c_[Ix[:, None] * B, Iy[:, None] * B, -T, -np.ones_like(T), -T[:, None] * B[:, 1:3]]
    Hm = (J * w[:, None]).T @ J
    Hm[np.diag_indices_from(Hm)] += 1e-6 * max(np.trace(Hm) / len(Hm), 1e-9)
    try:
        Hi = np.linalg.inv(Hm)
    except np.linalg.LinAlgError:
        return float("inf")
    v = Hi[0, 0] + Hi[BASIS, BASIS]
    return float(NOISE * np.sqrt(v)) if np.isfinite(v) and v > 0 else float("inf")


PLAIN = 10.0
"""The patch is off when even its best radius predicts a precision over ``PLAIN`` times
:data:`PRECISION` (the anchor's surroundings carry no texture at all)."""


def choose_radius(template: np.ndarray, anchor, region, smallest: float = 12.0, largest: float = 48.0) -> float:
    """The smallest patch radius (pixels, ``smallest`` .. ``largest``, at most half the
    region's longer side) whose predicted precision reaches :data:`PRECISION` (else the most
    precise one); 0 when even that one is :data:`PLAIN` times less precise. A patch on an
    edge or on faint texture still places the anchor across the edge and leaves the rest to
    the mesh (:data:`MESH_SIGMA`)."""
    x0, y0, x1, y1 = region
    cap = max(min(largest, 0.5 * max(x1 - x0, y1 - y0)), 4.0)
    r = min(smallest, cap)
    best = (anchor_precision(template, anchor, r, region), r)
    while r < cap and best[0] > PRECISION:
        r = min(r * 1.25, cap)
        best = min(best, (anchor_precision(template, anchor, r, region), r))
    return float(best[1]) if best[0] <= PLAIN * PRECISION else 0.0


def correlation_length(template: np.ndarray, anchor, radius: float = 16.0) -> float:
    """Correlation length (pixels) of the texture around ``anchor``: the ratio of its
    standard deviation to its root mean square gradient (a sine of period ``p`` gives
    ``p / 2 pi``). A patch must span several of them to place the anchor: a coarse texture
    (a blurry or enlarged image) needs a larger smallest patch than a fine weave."""
    import cv2

    x, y, r = int(round(anchor[0])), int(round(anchor[1])), int(radius)
    h, w = template.shape
    p = template[max(y - r, 0) : min(y + r + 1, h), max(x - r, 0) : min(x + r + 1, w)]
    if p.shape[0] < 5 or p.shape[1] < 5:
        return 0.0
    p = p.astype(np.float64)
    gx = cv2.Sobel(p, cv2.CV_64F, 1, 0, ksize=3, scale=0.125)[1:-1, 1:-1]
    gy = cv2.Sobel(p, cv2.CV_64F, 0, 1, ksize=3, scale=0.125)[1:-1, 1:-1]
    g2 = float(np.mean(gx * gx + gy * gy))
    return float(np.sqrt(p[1:-1, 1:-1].var() / g2)) if g2 > 1e-9 else 0.0


def radius_ladder(smallest: float, largest: float, region, ratio: float) -> list:
    """Radii from ``smallest`` to ``largest`` (at most half the region's longer side) in
    steps of ``ratio``, the last one the largest; one radius when ``ratio`` is at most 1."""
    x0, y0, x1, y1 = region
    cap = max(min(largest, 0.5 * max(x1 - x0, y1 - y0)), 4.0)
    r = min(smallest, cap)
    if not ratio > 1.0:
        return [r]
    out = [r]
    while out[-1] * ratio < cap * 1.1:
        out.append(min(out[-1] * ratio, cap))
    if out[-1] < cap:
        out[-1] = cap
    return out


_TRANSLATION = [0, BASIS]
_LINEAR = [1, 2, BASIS + 1, BASIS + 2]
_IX_T, _IX_L = np.ix_(_TRANSLATION, _TRANSLATION), np.ix_(_LINEAR, _LINEAR)


def _basis(d: np.ndarray) -> np.ndarray:
    u, v = d[:, 0], d[:, 1]
    return np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=1)


class AnchorPatch:
    """Patch of the first frame around ``anchor``; :meth:`refine` once per tracked frame."""

    def __init__(
        self,
        template: np.ndarray,
        anchor,
        radius: float,
        region,
        mesh,
        sigmas=(2.0, 0.8),
        iterations=(6, 4),
        quadratic: float = 0.05,
    ):
        r = float(radius)
        self.P0 = _patch_pixels(template.shape, anchor, r, region)
        self.a0 = np.array([float(anchor[0]), float(anchor[1])])
        self.radius = r
        d = (self.P0 - self.a0) / r
        self.B = _basis(d)
        self.window = np.exp(-0.5 * ((d**2).sum(1)) / WINDOW**2)
        self._core = np.exp(-0.5 * ((self.P0 - self.a0) ** 2).sum(1) / (WINDOW * CORE) ** 2)
        """The window of the smallest patch, for the agreement around the anchor itself."""
        self.grid = _patch_grid(self.P0)
        self.stride = float(patch_stride(r))
        self.idx, self.wts = mesh.barycentric(self.P0)
        sw = np.sqrt(self.window)[:, None]
        self._fit = np.linalg.pinv(self.B * sw) * sw.T  # (BASIS, N)
        self._affine_of_coef = np.linalg.pinv(np.c_[self.P0 - self.a0, np.ones(len(self.P0))]) @ self.B  # (3, BASIS)
        self._coef_of = (None, None, None)
        self.stacks = StackCache()
        """The frame's blurred stacks by region and blur (a ladder shares one)."""
        """The last mesh (bytes) with its :meth:`mesh_coef` and :meth:`base`."""
        self.mesh = mesh
        self.sigmas, self.iterations = tuple(sigmas), tuple(iterations)
        t = template.astype(np.float32)
        # the first frame around the patch, kept for templates blurred along the motion
        m = int(np.ceil(r)) + 2 * MAX_SMEAR + 8
        h, w = t.shape
        cx0, cy0 = int(max(self.P0[:, 0].min() - m + r, 0)), int(max(self.P0[:, 1].min() - m + r, 0))
        cx1 = int(min(self.P0[:, 0].max() + m - r + 1, w))
        cy1 = int(min(self.P0[:, 1].max() + m - r + 1, h))
        self._crop = np.ascontiguousarray(t[cy0:cy1, cx0:cx1])
        self._crop_at = (cx0, cy0)
        self.T = self._T0 = self._templates(0.0, (1.0, 0.0))
        yi, xi = (self.P0[:, 1] - cy0).astype(int), (self.P0[:, 0] - cx0).astype(int)
        self.clipped = [clipped_map(self._crop, sg)[yi, xi].astype(np.float64) for sg in self.sigmas]
        """Per level, the clipped fraction of each patch pixel on the first frame."""
        self.quadratic = quadratic
        self.coef = np.zeros((BASIS, 2))
        self.gain, self.bias = 1.0, 0.0
        self.shade = np.zeros(2)
        self.inliers = 0.0
        self.ncc = 0.0
        self.accepted = False
        self._smear = 0.0
        self._cost = np.inf
        self.spread = np.full(2, np.inf)
        """Standard deviation (pixels, x and y) of the last accepted anchor."""
        self._scale = 2.0
        self._starved = False
        self._since = 0
        """Frames since the last accepted correction."""

    def _templates(self, length: float, direction) -> list:
        """Template samples per level, smeared by a motion of ``length`` pixels along
        ``direction`` (first-frame axes) during the exposure."""
        import cv2

        img = self._crop
        if length < 1.0 and getattr(self, "_T0", None) is not None:
            return self._T0
        if length >= 1.0:
            n = int(np.ceil(length)) | 1
            k = np.zeros((n, n), np.float32)
            c = n // 2
            dx, dy = direction
            for s in np.linspace(-0.5, 0.5, 4 * n):
                k[int(round(c + s * length * dy)), int(round(c + s * length * dx))] += 1.0
            img = cv2.filter2D(img, -1, k / k.sum(), borderType=cv2.BORDER_REFLECT)
        yi = (self.P0[:, 1] - self._crop_at[1]).astype(int)
        xi = (self.P0[:, 0] - self._crop_at[0]).astype(int)
        return [(cv2.GaussianBlur(img, (0, 0), s) if s > 0 else img)[yi, xi].astype(np.float64) for s in self.sigmas]

    def mesh_coef(self, V) -> np.ndarray:
        """The mesh warp over the patch as a quadratic field (window-weighted least squares):
        the refinement starts from the mesh without its kinks between triangles. Read-only;
        the last mesh's is kept (a frame asks for it several times)."""
        V = np.asarray(V, float)
        key = V.tobytes()
        if self._coef_of[0] != key:
            c = self._fit @ self.mesh.warp(V, self.idx, self.wts)
            b = self.B @ c
            c.setflags(write=False)
            b.setflags(write=False)
            self._coef_of = (key, c, b)
        return self._coef_of[1]

    def base(self, V) -> np.ndarray:
        """Positions of the patch pixels under the (smoothed) mesh warp ``V`` (N, 2); read-only."""
        self.mesh_coef(V)
        return self._coef_of[2]

    def positions(self, V, coef=None) -> np.ndarray:
        return self.base(V) + self.B @ (self.coef if coef is None else coef)

    def local_scale(self, V) -> float:
        det = abs(np.linalg.det(self.local_jacobian(V)))
        return float(np.sqrt(det)) if np.isfinite(det) else 0.0

    def _attempt(self, gray: np.ndarray, V, reset: bool) -> bool:
        """One refinement; a failed start from the last correction is retried from the mesh
        alone, unless it failed for want of usable pixels."""
        self._since += 1
        return self._refine(gray, V, reset) or (not reset and not self._starved and self._refine(gray, V, True))

    def refine(self, gray: np.ndarray, V, *, reset: bool = False, motion=None, smears=None) -> bool:
        """Refine the correction against ``gray`` (uint8 or float grey frame) for the mesh
        ``V``; True when accepted (then :attr:`coef` holds it), False to keep the last one.
        ``motion``: the anchor's image motion since the previous frame; above 2 pixels the
        template is also tried smeared along it by half and by all of it (motion blur), and
        the best agreement wins; ``smears`` (pixels) replaces those lengths."""
        if not self.accepted and not reset:
            self.coef = HOLD * self.coef  # refused last frame: nothing confirms the correction
        if smears is None:
            smears = [0.0]
            if motion is not None and np.all(np.isfinite(motion)):
                speed = float(np.hypot(*motion))
                if speed > 2.0:
                    smears += [min(0.5 * speed, MAX_SMEAR), min(speed, MAX_SMEAR)]
        if list(smears) == [0.0] or motion is None or not np.all(np.isfinite(motion)):
            self.T = self._T0 if self._smear else self.T
            self._smear = 0.0
            self.accepted = self._attempt(gray, V, reset)
            return self.accepted
        J = self.local_jacobian(V)
        try:
            d = np.linalg.solve(J, np.asarray(motion, float))
        except np.linalg.LinAlgError:
            d = np.asarray(motion, float)
        d = d / max(np.hypot(*d), 1e-9)
        saved = (self.coef.copy(), self.gain, self.bias, self.shade.copy())
        saved_t = (self._smear, self.T)
        best = None
        for L in smears:
            self.coef, self.gain, self.bias, self.shade = saved
            self.T = self._templates(L / max(np.sqrt(abs(np.linalg.det(J))), 1e-3), d)
            ok = self._attempt(gray, V, reset)
            if ok and (best is None or self._cost < best[0]):
                best = (
                    self._cost,
                    L,
                    self.coef.copy(),
                    self.gain,
                    self.bias,
                    self.shade,
                    self.inliers,
                    self.ncc,
                    self.T,
                    self.spread,
                )
        self.accepted = best is not None
        if best is None:
            self.coef, self.gain, self.bias, self.shade = saved
            self._smear, self.T = saved_t
            return False
        (_, self._smear, self.coef, self.gain, self.bias, self.shade, self.inliers, self.ncc, self.T, self.spread) = (
            best
        )
        return True

    def local_jacobian(self, V) -> np.ndarray:
        """2x2 derivative of the mesh warp over the patch (least squares: the affine fit to the
        smoothed warp's positions is a fixed linear map of its quadratic coefficients)."""
        return (self._affine_of_coef @ self.mesh_coef(V))[:2].T

    def _refine(self, gray: np.ndarray, V, reset: bool) -> bool:
        self._starved = True
        if len(self.P0) < 25:
            return False
        s = self.local_scale(V)
        if not (MIN_SCALE <= s <= MAX_SCALE):
            return False
        base = self.base(V)
        coef = np.zeros((BASIS, 2)) if reset else self.coef.copy()
        c_last = HOLD * coef.T.ravel()  # along an edge the last correction holds, fading
        a, b = (1.0, 0.0) if reset else (self.gain, self.bias)
        shade = np.zeros(2) if reset else self.shade.copy()
        uv = self.B[:, 1:3]
        h, w = gray.shape
        n = len(base)
        for sig, T, iters, clipped in zip(self.sigmas, self.T, self.iterations, self.clipped):
            X = base + self.B @ coef
            m = int(3 * sig + 6)
            x0 = int(max(np.floor(X[:, 0].min()) - m, 0))
            y0 = int(max(np.floor(X[:, 1].min()) - m, 0))
            x1 = int(min(np.ceil(X[:, 0].max()) + m + 1, w))
            y1 = int(min(np.ceil(X[:, 1].max()) + m + 1, h))
            if x1 - x0 < 8 or y1 - y0 < 8:
                return False
            stack = self.stacks.get(gray, (x0, y0, x1, y1), sig)
            rh, rw = stack.shape[:2]
            prior = sc = None
            J = np.empty((n, 2 * BASIS + 4))
            J[:, 2 * BASIS] = -T
            J[:, 2 * BASIS + 1] = -1.0
            J[:, 2 * BASIS + 2 :] = -T[:, None] * uv  # shading across the patch
            off = np.array([x0, y0], float)
            for _ in range(iters):
                X = base + self.B @ coef - off
                valid = (X[:, 0] >= 0) & (X[:, 0] <= rw - 1) & (X[:, 1] >= 0) & (X[:, 1] <= rh - 1)
                if np.count_nonzero(valid) / n < 0.5:
                    return False
                smp = bilinear(stack, X).astype(np.float64)
                Iw, Ix, Iy = smp[:, 0], smp[:, 1], smp[:, 2]
                valid &= np.abs(smp[:, 3] - clipped) < CLIP_TOLERANCE
                if np.count_nonzero(valid) < 25:
                    return False
                self._starved = False
                r = Iw - ((a + uv @ shade) * T + b)
                if sc is None:  # the residuals' scale, once per level
                    rv = r[valid]
                    sc = max(1.4826 * np.median(np.abs(rv - np.median(rv))), 1.5)
                c = 4.685 * sc
                ar = np.abs(r)
                rho = tukey(r, c, ar < c)
                rho *= valid
                rho *= self.window
                rho = mask_occluder(rho, (ar >= c) & valid, self.grid, self.stride)
                np.multiply(Ix[:, None], self.B, out=J[:, :BASIS])
                np.multiply(Iy[:, None], self.B, out=J[:, BASIS : 2 * BASIS])
                Jw = J * rho[:, None]
                Hm = J.T @ Jw
                g = Jw.T @ r
                dmean = max(np.trace(Hm[: 2 * BASIS, : 2 * BASIS]) / (2 * BASIS), 1e-6)
                reg = np.full(2 * BASIS + 4, 1e-4 * dmean)
                # the mesh, where the patch's texture says nothing (a plain patch) or little
                # (along an edge: directions the patch knows far less well than its best
                # one are lifted to ANISOTROPY of it, towards the mesh)
                if prior is None:  # once per level: the patch's information changes little
                    floor = (sc / MESH_SIGMA) ** 2
                    prior = []
                    for kk, ix in (_TRANSLATION, _IX_T), (_LINEAR, _IX_L):
                        lam, vec = np.linalg.eigh(Hm[ix])
                        lift = np.maximum(ANISOTROPY * lam[-1] - lam, 0.0)
                        prior.append((ix, kk, (vec * lift) @ vec.T, floor * np.eye(len(kk))))
                for k in (3, 4, 5):  # a weak pull of the curvature terms towards zero
                    reg[k] = reg[BASIS + k] = self.quadratic * dmean
                # shading across the patch: held near zero unless the data insist
                reg[2 * BASIS + 2 :] = np.diag(Hm)[2 * BASIS + 2 :] + 1e-9
                Hm.flat[:: len(Hm) + 1] += reg + 1e-9
                cvec = coef.T.ravel()
                g[: 2 * BASIS] += reg[: 2 * BASIS] * cvec
                for ix, kk, Pm, Pf in prior:
                    Hm[ix] += Pm + Pf
                    g[kk] += Pm @ (cvec[kk] - c_last[kk]) + Pf @ cvec[kk]
                g[2 * BASIS + 2 :] += reg[2 * BASIS + 2 :] * shade
                try:
                    delta = -np.linalg.solve(Hm, g)
                except np.linalg.LinAlgError:
                    return False
                if not np.all(np.isfinite(delta)):
                    return False
                step = np.abs(delta[: 2 * BASIS]).max()
                if step > 0.5 * self.radius:
                    delta *= 0.5 * self.radius / step
                coef = coef + delta[: 2 * BASIS].reshape(2, BASIS).T
                a, b = a + delta[2 * BASIS], b + delta[2 * BASIS + 1]
                shade = np.clip(shade + delta[2 * BASIS + 2 :], -0.5 * a, 0.5 * a)
                if not (0.2 < a < 5):
                    return False
                if step < 0.005:
                    break
        # agreement over the usable part of the patch (clipped pixels say nothing either way)
        wsum = (self.window * valid).sum()
        mk = rho > 0.25 * self.window
        self.inliers = float((self.window * mk).sum() / max(wsum, 1e-9))
        if wsum < 0.3 * self.window.sum():
            self.inliers = 0.0
            self._starved = True
        self.ncc = normalized_correlation(Iw[mk], T[mk]) if mk.sum() > 20 else 0.0
        self._cost = float((rho * r * r).sum() / max(rho.sum(), 1e-9) / max(a * a, 1e-9) + 30.0 * (1.0 - self.inliers))
        # and around the anchor itself: a large patch must not answer for a hidden anchor
        # (unless it is saturated: then it says nothing, and the patch's texture further out
        # places it)
        core = self._core * valid
        core_in = float((self._core * mk).sum() / max(core.sum(), 1e-9))
        if core.sum() < 0.3 * self._core.sum():
            core_in = 1.0
        if wsum <= 0 or self.inliers < MIN_INLIERS or core_in < MIN_INLIERS or self.ncc < 0.8:
            return False
        if np.abs(coef[0]).max() > 0.6 * self.radius:  # the mesh and the patch disagree
            return False
        if np.hypot(*(coef[0] - self.coef[0])) > JUMP * (1.0 + 0.5 * self._since):
            return False  # a jump relative to the mesh: a slide along what is left in view
        # standard deviation of the anchor (x, y): the weighted least squares' sandwich
        # covariance at the residuals' scale
        try:
            Hi = np.linalg.inv(Hm)
        except np.linalg.LinAlgError:
            return False
        cov = sc * sc * (Hi @ ((J * (rho * rho)[:, None]).T @ J) @ Hi)
        self.spread = np.sqrt(np.maximum(np.diag(cov)[_TRANSLATION], 0.0))
        self._scale = sc
        self.coef, self.gain, self.bias, self.shade = coef, a, b, shade
        self._since = 0
        return True

    def anchor(self, V) -> np.ndarray:
        return self.mesh_coef(V)[0] + self.coef[0]

    def predict(self, P, V):
        """Where this patch's warp puts first-frame points ``P`` (N, 2), and its gain there."""
        Bp = _basis((np.asarray(P, float) - self.a0) / self.radius)
        return Bp @ (self.mesh_coef(V) + self.coef), self.gain + Bp[:, 1:3] @ self.shade

    def misfit(self, gray: np.ndarray, V, other: AnchorPatch) -> float:
        """Mean robust residual (grey levels squared) of ``other``'s warp over this patch's
        pixels and window, at the finest level: how well another patch's answer explains
        the anchor's immediate surroundings."""
        import cv2

        X, gain = other.predict(self.P0, V)
        sig = self.sigmas[-1]
        m = int(3 * sig + 3)
        h, w = gray.shape
        x0, y0 = int(max(np.floor(X[:, 0].min()) - m, 0)), int(max(np.floor(X[:, 1].min()) - m, 0))
        x1 = int(min(np.ceil(X[:, 0].max()) + m + 1, w))
        y1 = int(min(np.ceil(X[:, 1].max()) + m + 1, h))
        if x1 - x0 < 4 or y1 - y0 < 4:
            return float("inf")
        roi = gray[y0:y1, x0:x1].astype(np.float32)
        if sig > 0:
            roi = cv2.GaussianBlur(roi, (0, 0), sig)
        Iw = bilinear(roi, X - [x0, y0]).ravel().astype(np.float64)
        r = Iw - (gain * self.T[-1] + other.bias)
        c = 4.685 * max(self._scale, 1.5)
        rho = np.minimum(r * r, c * c) * self.window
        return float(rho.sum() / max(self.window.sum(), 1e-9))

    def local_points(self, V, k: int = 5):
        """A ``k x k`` grid over the patch: first-frame points and their current positions
        under the mesh plus the local correction (for the orientation's local motion)."""
        lin = np.linspace(-1, 1, k)
        gx, gy = np.meshgrid(lin, lin)
        d = np.c_[gx.ravel(), gy.ravel()] * 0.7
        P = self.a0 + d * self.radius
        return P, _basis(d) @ (self.mesh_coef(V) + self.coef)


class PatchLadder:
    """Patches of several radii around the anchor, each refined on its own; the anchor is
    taken from the largest one that explains the anchor's immediate surroundings (the
    smallest patch's pixels) about as well as the smallest one does. A larger patch is less
    noisy; where the cloth bends or folds within it, or where a periodic weave lets it slip,
    its quadratic warp no longer fits the middle, and a smaller one is taken, frame by frame.
    Under motion blur a patch must be several times larger than the smear to place the
    anchor along the motion (:data:`BLUR_RATIO`); smaller ones are not candidates. Same
    interface as :class:`AnchorPatch`."""

    def __init__(self, template: np.ndarray, anchor, radii, region, mesh, reserve: float = 2.0):
        self.patches = [AnchorPatch(template, anchor, r, region, mesh) for r in sorted(radii)]
        big = self.patches[-1].radius
        x0, y0, x1, y1 = region
        wide = min(reserve * big, 0.5 * max(x1 - x0, y1 - y0))
        self.reserve = AnchorPatch(template, anchor, wide, region, mesh) if wide > 1.25 * big else None
        """A patch ``reserve`` times as wide as the largest rung, refined only while every rung
        is starved (the anchor's surroundings saturated: a highlight under a rising exposure):
        its texture further out places the anchor. None when the region leaves no room."""
        for p in self.patches[1:] + ([self.reserve] if self.reserve else []):
            p.stacks = self.patches[0].stacks
        self.chosen = self.patches[-1]
        self.accepted = False
        self._disagreed = False
        """Whether the rungs refused the last frame in which they had pixels to judge."""

    @property
    def stacks(self):
        return self.patches[0].stacks

    @property
    def radius(self) -> float:
        return self.chosen.radius

    @property
    def inliers(self) -> float:
        return self.chosen.inliers

    @property
    def ncc(self) -> float:
        return self.chosen.ncc

    def refine(self, gray: np.ndarray, V, *, reset: bool = False, motion=None) -> bool:
        # the largest patch finds the motion blur's length, the others take it
        big = self.patches[-1]
        ok_big = big.refine(gray, V, reset=reset, motion=motion)
        smears = [big._smear] if ok_big else None
        ok = [p.refine(gray, V, reset=reset, motion=motion, smears=smears) for p in self.patches[:-1]] + [ok_big]
        good = [p for p, o in zip(self.patches, ok) if o]
        small = self.patches[0]
        if not ok[0] and not small._starved and small.radius >= BLUR_RATIO * small._smear:
            good = []  # the anchor's own surroundings disagree: no larger patch answers for them
        if not all(p._starved for p in self.patches):
            self._disagreed = not good
        wide = self.reserve
        if not good and wide is not None:
            # only while the rungs say nothing, and the last they said was not a refusal (an
            # occluder, a fold): from its last correction if it answered the last frame
            if all(p._starved for p in self.patches) and not self._disagreed:
                if wide.refine(gray, V, reset=reset or not (self.accepted and self.chosen is wide), motion=motion):
                    self.chosen, self.accepted = wide, True
                    return True
            elif self.chosen is wide:  # not asked: its correction fades as a refused rung's does
                wide.coef = HOLD * wide.coef
        self.accepted = bool(good)
        if not good:
            return False
        sharp = [p for p in good if p.radius >= BLUR_RATIO * p._smear] or good[-1:]
        ref = sharp[0]
        base = ref.misfit(gray, V, ref)
        chosen = ref
        for p in sharp[1:]:
            if ref.misfit(gray, V, p) <= (1.0 + MISFIT) * base + MISFIT_FLOOR:
                chosen = p
        self.chosen = chosen
        return True

    def anchor(self, V) -> np.ndarray:
        return self.chosen.anchor(V)

    def local_points(self, V, k: int = 5):
        return self.chosen.local_points(V, k)
