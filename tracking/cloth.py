# SPDX-License-Identifier: GPL-3.0-or-later
"""Deformable cloth tracker: a 2D triangle mesh follows the cloth in the image plane.

Method (after Hilsmann & Eisert 2008, as used for jewellery by Eisert, Jacquemin, Hilsmann,
"Virtual jewel rendering for augmented reality environments"):

* **Mesh.** A regular grid of vertices over the region marked on the first frame, split into
  triangles; its spacing is chosen so that the *anchor is a mesh vertex*. Every template pixel
  has fixed barycentric coordinates in its triangle, so the warp of the whole region is a fixed
  sparse matrix applied to the vertex positions.
* **Prediction (optical flow).** Vertex motion from the previous to the current frame, by one
  of: pyramidal Lucas-Kanade on the vertices (``lk``, default), DIS dense flow (``dis``) or
  Farneback dense flow (``farneback``) sampled at the vertices; fused with a second-difference
  smoothness prior and Huber weights (IRLS) in one sparse least-squares system.
* **Analysis by synthesis (refinement).** The first-frame texture, warped by the current mesh,
  is the synthetic frame; the remaining motion between it and the current frame is estimated
  directly (optical-flow constraint at every template pixel, vertex displacements as unknowns,
  so the flow is constrained by the mesh) with Gauss-Newton over a pixel pyramid. Because the
  reference is always the first frame, errors do not accumulate. Unknowns per frame: 2 per
  vertex plus a gain and an offset (photometric compensation of the mirror's auto exposure);
  Tukey weights from the MAD of the residuals reject self-occlusion and occluders; the smoothness
  prior penalises second differences of the vertex grid (zero for any affine motion). The normal
  equations are sparse (each vertex couples with its neighbours); they are accumulated with
  ``np.bincount`` and solved densely below 900 unknowns (faster at these sizes), with
  ``scipy.sparse`` above.
* **Lost and re-detection.** A frame is lost when too few pixels agree with the synthetic frame
  (robust inlier fraction) or their normalised correlation is low, and a search in the same
  frame (from the last good mesh and by re-detection, below) does not find the cloth either, or
  when the frame is black. A mesh that folds is rebuilt from its homography, not lost. Lost
  frames carry no pose. While lost, every frame is matched against the
  first-frame template (ORB features + RANSAC homography); a verified match restarts the mesh.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..domain.errors import JewelError
from .features import match_reference
from .homography import (
    DegenerateHomography,
    apply_homography,
    default_intrinsics,
    fit_homography,
    rotation_from_homography,
)
from .local import (
    SPAN,
    AnchorPatch,
    PatchLadder,
    choose_radius,
    correlation_length,
    radius_ladder,
)
from .sampling import (
    CLIP_TOLERANCE,
    bilinear,
    clipped_map,
    image_stack,
    mask_occluder,
    normalized_correlation,
    tukey,
)

MIN_REGION = 8
"""Smallest accepted region side in pixels."""
MIN_TEXTURE = 0.1
"""Smallest trackable texture: root mean square image gradient (grey levels per pixel) in the
region's weakest direction at a 3-pixel scale. Sensor noise alone gives under 0.05 up to a
noise of 3 grey levels; a printed photograph at 10 % contrast 0.3; a plain weave 1 and more."""
TEXTURE_SCALE = 3.0
HOMOGRAPHY_FLOOR = 0.05
"""Smallest weight of a mesh vertex in the orientation homography (occluded vertices follow
the smoothness prior and still carry some information)."""
LK_WINDOW = 21
"""Side in pixels of the Lucas-Kanade window of the prediction."""
CARRY = 0.01
"""Weight (relative to the mean data term per vertex) that holds each vertex near its
prediction during the refinement: a vertex with texture of its own hardly feels it; one
without (plain cloth, or hidden by an occluder) keeps its last shape relative to the cloth's
motion instead of drifting with whatever the prior extrapolates."""


@dataclass
class TrackerOptions:
    spacing: float = 0.0
    """Vertex spacing in pixels; 0 = region side / ``cells``."""
    cells: int = 8
    """Cells along the longer region side when ``spacing`` is 0."""
    levels: int = 3
    """Pyramid levels of the analysis-by-synthesis refinement (pixel strides finest * 2^l)."""
    finest_stride: int = 2
    """Template pixel stride at the finest level (1 = every pixel)..."""
    max_samples: int = 10000
    """...or larger, so that the finest level samples at most about this many pixels (a
    large region in a large frame costs no more than a small one: the anchor's precision
    comes from its own patch)."""
    iterations: tuple = (3, 2, 2, 2, 2)
    """Gauss-Newton iterations per level, coarsest first (truncated/padded to ``levels``)."""
    flow: str = "lk"
    """Prediction: ``lk`` (pyramidal LK on vertices), ``dis``, ``farneback`` or ``none``."""
    flow_levels: int = 3
    analysis_by_synthesis: bool = True
    smoothness: float = 0.01
    """Weight of the second-difference prior relative to the mean data term per vertex."""
    min_inliers: float = 0.35
    min_ncc: float = 0.6
    redetect_every: int = 1
    """While lost, attempt ORB re-detection every this many frames."""
    patch_radius: float = 12.0
    """Smallest half side in pixels of the anchor's local refinement patch (:mod:`.local`);
    0 = off (the anchor is the mesh vertex)."""
    patch_radius_max: float = 32.0
    """Largest half side (at most half the region's longer side)."""
    patch_ladder: float = 1.6
    """Ratio between the radii of successive patches from ``patch_radius`` to
    ``patch_radius_max``, the anchor taken from the largest that agrees with the smaller
    (:class:`.local.PatchLadder`); 0 = one patch, the smallest radius whose texture predicts
    enough precision (:func:`.local.choose_radius`)."""
    patch_reserve: float = 2.0
    """Radius of the ladder's reserve patch as a multiple of its largest rung, refined only
    while every rung is starved (:class:`.local.PatchLadder`); 0 = none."""
    max_fold: float = 0.05
    """Fraction of flipped triangles above which the mesh is rebuilt from its homography."""


@dataclass
class FrameResult:
    index: int
    time: float
    lost: bool
    confidence: float
    anchor: np.ndarray | None = None
    homography: np.ndarray | None = None
    rotation: np.ndarray | None = None
    condition: float | None = None
    mesh: np.ndarray | None = field(default=None, repr=False)
    note: str = ""


class NotEnoughTexture(JewelError):
    """The marked region is too plain to be tracked (the tracker refuses it at the start)."""

    def __str__(self) -> str:
        return f"{self.field}: cannot track: not enough texture in {self.value} " f"({self.expected})"


def region_texture(gray: np.ndarray, region) -> float:
    """Root mean square gradient (grey levels per pixel, at :data:`TEXTURE_SCALE`) of the
    region in its weakest direction: the smallest eigenvalue of the structure tensor."""
    import cv2

    x0, y0, x1, y1 = (int(round(v)) for v in region)
    h, w = gray.shape
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return 0.0
    m = int(3 * TEXTURE_SCALE) + 2
    X0, Y0, X1, Y1 = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, w), min(y1 + m, h)
    f = cv2.GaussianBlur(gray[Y0:Y1, X0:X1].astype(np.float32), (0, 0), TEXTURE_SCALE)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)[y0 - Y0 : y1 - Y0, x0 - X0 : x1 - X0]
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)[y0 - Y0 : y1 - Y0, x0 - X0 : x1 - X0]
    gx, gy = gx.astype(np.float64), gy.astype(np.float64)
    S = np.array([[np.mean(gx * gx), np.mean(gx * gy)], [np.mean(gx * gy), np.mean(gy * gy)]])
    return float(np.sqrt(max(np.linalg.eigvalsh(S)[0], 0.0)))


def noise_level(gray: np.ndarray, region) -> float:
    """Standard deviation (grey levels) of the sensor noise inside ``region``, from the median
    of the image's second differences (Immerkaer's operator, robust to the texture)."""
    import cv2

    x0, y0, x1, y1 = (int(round(v)) for v in region)
    h, w = gray.shape
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 - x0 < 3 or y1 - y0 < 3:
        return 1.0
    k = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    r = cv2.filter2D(gray[y0:y1, x0:x1].astype(np.float32), -1, k)[1:-1, 1:-1]
    return float(max(1.4826 * np.median(np.abs(r)) / 6.0, 0.25))


def vertex_texture(gray: np.ndarray, points, window: int, noise: float) -> np.ndarray:
    """Signal to noise ratio of the image gradient around each point (a ``window`` pixels
    square, in its weakest direction): how far a Lucas-Kanade measurement there can be
    trusted. Sensor noise alone reads about 1."""
    import cv2

    f = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), 1.0)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    a, b, c = (cv2.boxFilter(v, -1, (window, window)) for v in (gx * gx, gx * gy, gy * gy))
    h, w = gray.shape
    p = np.asarray(points, float).reshape(-1, 2)
    xi = np.clip(np.round(p[:, 0]), 0, w - 1).astype(int)
    yi = np.clip(np.round(p[:, 1]), 0, h - 1).astype(int)
    A, B, C = (m[yi, xi].astype(np.float64) for m in (a, b, c))
    lmin = 0.5 * (A + C) - np.sqrt(np.maximum(0.25 * (A - C) ** 2 + B * B, 0.0))
    # gradient noise of this filter chain for unit sensor noise
    d = np.zeros((15, 15), np.float32)
    d[7, 7] = 1.0
    kx = cv2.Sobel(cv2.GaussianBlur(d, (0, 0), 1.0), cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    floor = noise * float(np.sqrt((kx.astype(np.float64) ** 2).sum()))
    return np.sqrt(np.maximum(lmin, 0.0)) / max(floor, 1e-6)


def to_gray8(frame) -> np.ndarray:
    """Grey uint8 image of a BGR/BGRA/grey frame (other dtypes are clipped to 0..255)."""
    import cv2

    f = np.asarray(frame)
    if f.dtype != np.uint8:
        f = np.clip(np.nan_to_num(f.astype(np.float32)), 0, 255).astype(np.uint8)
    if f.ndim == 3:
        f = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY if f.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    return np.ascontiguousarray(f)


def to_gray(frame) -> np.ndarray:
    import cv2

    f = np.asarray(frame)
    if f.ndim == 3:
        f = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY if f.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    return f.astype(np.float32)


class Mesh:
    """Regular triangle grid through the anchor, with barycentric maps of template pixels."""

    def __init__(self, region, anchor, spacing: float, shape):
        x0, y0, x1, y1 = (float(v) for v in region)
        ax, ay = float(anchor[0]), float(anchor[1])
        h, w = shape

        def axis(lo, hi, a, lim):
            n = max(1, int(round((hi - lo) / spacing)))
            step = (hi - lo) / n
            k0 = int(np.ceil((a - lo) / step - 1e-9))
            k1 = int(np.ceil((hi - a) / step - 1e-9))
            vals = a + step * np.arange(-k0, k1 + 1)
            return vals, step

        self.xs, self.hx = axis(x0, x1, ax, w)
        self.ys, self.hy = axis(y0, y1, ay, h)
        nx, ny = len(self.xs), len(self.ys)
        self.nx, self.ny = nx, ny
        gx, gy = np.meshgrid(self.xs, self.ys)
        self.V0 = np.c_[gx.ravel(), gy.ravel()]
        self.n = nx * ny
        self.anchor_index = int(np.argmin(np.hypot(self.V0[:, 0] - ax, self.V0[:, 1] - ay)))
        vid = np.arange(self.n).reshape(ny, nx)
        a, b = vid[:-1, :-1].ravel(), vid[:-1, 1:].ravel()
        c, d = vid[1:, :-1].ravel(), vid[1:, 1:].ravel()
        self.triangles = np.r_[np.c_[a, b, d], np.c_[a, d, c]]
        # second differences along rows and columns (zero for affine motion)
        rows = []
        for j in range(ny):
            for i in range(1, nx - 1):
                rows.append((vid[j, i - 1], vid[j, i], vid[j, i + 1]))
        for j in range(1, ny - 1):
            for i in range(nx):
                rows.append((vid[j - 1, i], vid[j, i], vid[j + 1, i]))
        D = np.zeros((len(rows), self.n))
        for r, (p, q, s) in enumerate(rows):
            D[r, p], D[r, q], D[r, s] = 1.0, -2.0, 1.0
        self.DtD = D.T @ D

    def pixels(self, stride: int, shape):
        """Template pixels (integer positions) on a ``stride`` grid inside the mesh and frame."""
        h, w = shape
        xa = np.arange(np.ceil(max(self.xs[0], 0)), np.floor(min(self.xs[-1], w - 1)) + 1, stride)
        ya = np.arange(np.ceil(max(self.ys[0], 0)), np.floor(min(self.ys[-1], h - 1)) + 1, stride)
        if len(xa) == 0 or len(ya) == 0:
            return np.zeros((0, 2)), np.zeros((0, 3), int), np.zeros((0, 3))
        px, py = np.meshgrid(xa, ya)
        p = np.c_[px.ravel(), py.ravel()]
        return (p,) + self.barycentric(p)

    def barycentric(self, p):
        """Vertex indices (M,3) and weights (M,3) of points ``p`` in the template mesh."""
        p = np.asarray(p, float).reshape(-1, 2)
        fx = np.clip((p[:, 0] - self.xs[0]) / self.hx, 0, self.nx - 1 - 1e-9)
        fy = np.clip((p[:, 1] - self.ys[0]) / self.hy, 0, self.ny - 1 - 1e-9)
        i, j = np.floor(fx).astype(int), np.floor(fy).astype(int)
        i = np.minimum(i, max(self.nx - 2, 0))
        j = np.minimum(j, max(self.ny - 2, 0))
        u, v = fx - i, fy - j
        a = j * self.nx + i
        b, c, d = a + 1, a + self.nx, a + self.nx + 1
        upper = u >= v  # triangle (a, b, d)
        idx = np.where(upper[:, None], np.c_[a, b, d], np.c_[a, d, c])
        wts = np.where(upper[:, None], np.c_[1 - u, u - v, v], np.c_[1 - v, u, v - u])
        return idx, wts

    def warp(self, V, idx, wts):
        return np.einsum("nk,nkd->nd", wts, V[idx])

    def folded(self, V) -> float:
        """Fraction of triangles whose orientation flipped."""
        t = self.triangles
        a0 = _areas(self.V0, t)
        a1 = _areas(V, t)
        return float(np.mean(np.sign(a0) != np.sign(a1)))


def _areas(V, t):
    p, q, r = V[t[:, 0]], V[t[:, 1]], V[t[:, 2]]
    return 0.5 * ((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))


class _Level:
    def __init__(self, mesh: Mesh, stride: int, sigma: float, T: np.ndarray, sigma_t: float, raw: np.ndarray):
        self.stride, self.sigma, self.sigma_t = stride, sigma, sigma_t
        self.p, self.idx, self.w = mesh.pixels(stride, T.shape)
        nx = len(np.unique(self.p[:, 0])) if len(self.p) else 0
        self.grid = (len(self.p) // nx, nx) if nx else (0, 0)
        """Rows and columns of the template pixels (a regular grid, row by row)."""
        self.T = T[self.p[:, 1].astype(int), self.p[:, 0].astype(int)].astype(np.float64)
        self.clipped = clipped_map(raw, sigma_t)[self.p[:, 1].astype(int), self.p[:, 0].astype(int)].astype(np.float64)
        """Clipped fraction (:func:`clipped_map`) of each template pixel on the first frame."""
        n = mesh.n
        k = self.idx
        self.pair = (k[:, :, None] * n + k[:, None, :]).reshape(len(k), 9)
        self.ww = (self.w[:, :, None] * self.w[:, None, :]).reshape(len(k), 9)
        import scipy.sparse as sp

        rows = np.repeat(np.arange(len(k)), 3)
        self.B = sp.csr_matrix((self.w.ravel(), (rows, k.ravel())), shape=(len(k), n))
        self.Bt = self.B.T.tocsr()
        self.pair_flat = self.pair.ravel()
        # per-triangle aggregation of the 3x3 vertex blocks (6 unique products per pixel)
        if len(k):
            tri, inv = np.unique(k, axis=0, return_inverse=True)
            inv = inv.ravel()
        else:
            tri, inv = np.zeros((0, 3), int), np.zeros(0, int)
        self.G = sp.csr_matrix((np.ones(len(k)), (inv, np.arange(len(k)))), shape=(len(tri), len(k)))
        u6 = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
        self.w6 = np.stack([self.w[:, a] * self.w[:, b] for a, b in u6], axis=1)
        self.W6 = sp.csr_matrix(
            (self.w6.ravel(), ((inv[:, None] * 6 + np.arange(6)).ravel(), np.repeat(np.arange(len(k)), 6))),
            shape=(len(tri) * 6, len(k)),
        )
        self.scat_col = [u6.index((min(a, b), max(a, b))) for a in range(3) for b in range(3)]
        self.scat_idx = np.stack([tri[:, a] * n + tri[:, b] for a in range(3) for b in range(3)], axis=1).ravel()


class ClothTracker:
    """Track a region of the first frame; :meth:`step` per following frame."""

    def __init__(self, first_frame, region, anchor, K=None, options: TrackerOptions | None = None, fps: float = 30.0):
        from .blas import one_thread

        with one_thread():
            self._start(first_frame, region, anchor, K, options, fps)

    def _start(self, first_frame, region, anchor, K, options, fps):
        self.opt = options or TrackerOptions()
        g = to_gray(first_frame)
        self.shape = g.shape
        h, w = g.shape
        self.K = default_intrinsics(w, h) if K is None else np.asarray(K, float)
        x0, y0, x1, y1 = region
        tex = region_texture(g, region)
        if not tex >= MIN_TEXTURE:
            raise NotEnoughTexture(
                "--region",
                ",".join(f"{v:g}" for v in region),
                f"gradient {tex:.3f} grey levels/px in its weakest direction, need "
                f"{MIN_TEXTURE}: mark a region with a visible pattern, print or weave",
            )
        side = max(x1 - x0, y1 - y0)
        spacing = self.opt.spacing or max(side / max(self.opt.cells, 1), 2.0)
        self.mesh = Mesh(region, anchor, spacing, g.shape)
        area = (x1 - x0) * (y1 - y0)
        self._stride = max(int(self.opt.finest_stride), int(np.ceil(np.sqrt(area / max(self.opt.max_samples, 1)))), 1)
        self.noise = noise_level(g, region)
        snr = vertex_texture(g, self.mesh.V0, LK_WINDOW, self.noise)
        self._texture = np.clip((snr - 1.5) / 3.0, 0.0, 1.0) ** 2
        """Weight of each vertex's Lucas-Kanade motion: 0 on plain cloth (where the flow
        follows whatever edge passes, an occluder's), 1 on clear texture."""
        self._prior_scale = (max(self.mesh.nx, self.mesh.ny, 2) - 1) ** 4 / 8.0**4
        self.anchor0 = np.array(anchor, float)
        self.template = g
        self._blurred = {}
        self._level_cache = {}
        self.levels = self._levels_for(self.mesh.V0)
        self.fps = fps
        self.V = self.mesh.V0.copy()
        self.V_prev = None  # mesh of the previous good frame, for constant-velocity prediction
        self.gain, self.bias = 1.0, 0.0
        self.prev_gray = to_gray8(first_frame)
        self.lost = False
        self.index = 0
        self.since_lost = 0
        self._orb = None
        self.patch = None
        if self.opt.patch_radius > 0:
            largest = max(self.opt.patch_radius, self.opt.patch_radius_max)
            r = choose_radius(g, anchor, region, self.opt.patch_radius, largest)
            # the smallest patch spans several correlation lengths of the texture: on a
            # coarse (blurry, enlarged) texture a small patch has too little to hold on to
            smallest = min(max(self.opt.patch_radius, SPAN * correlation_length(g, anchor)), largest)
            radii = radius_ladder(smallest, largest, region, self.opt.patch_ladder)
            if r > 0 and len(radii) > 1:
                self.patch = PatchLadder(g, anchor, radii, region, self.mesh, self.opt.patch_reserve)
            elif r > 0:
                self.patch = AnchorPatch(g, anchor, r, region, self.mesh)
        self.first = self._result(0, 1.0, note="first frame")

    # ------------------------------------------------------------------ per frame
    def step(self, frame) -> FrameResult:
        """Track one more frame."""
        from .blas import one_thread

        with one_thread():
            return self._step(frame)

    def _step(self, frame) -> FrameResult:
        import cv2

        self.index += 1
        note = ""
        g = to_gray8(frame)
        if self.patch is not None:
            self.patch.stacks.clear()
        if g.shape != self.shape:
            g = cv2.resize(g, (self.shape[1], self.shape[0]), interpolation=cv2.INTER_AREA)
            note = "frame resized to the first frame's size"
        if float(g[::4, ::4].std()) < 2.0:  # black or uniform frame: nothing to track
            return self._lose(g, "blank frame")
        if self.lost:
            return self._recover(g, note)
        V = self._predict(g)
        if self.opt.analysis_by_synthesis:
            V, inl, ncc = self._refine(g, V)
        else:
            inl, ncc = self._score(g, V)
        min_inl, min_ncc = self.opt.min_inliers, self.opt.min_ncc
        scale_ok = True
        if self.mesh.folded(V) >= self.opt.max_fold and np.all(np.isfinite(V)):
            # a fold of the mesh is not a loss of the cloth: the mesh is rebuilt from its own
            # homography (which cannot fold) and refined again; only the image decides, with
            # the stricter agreement of a re-detection
            V, inl, ncc = self._unfold(g, V)
            note = (note + "; " if note else "") + "mesh unfolded"
            min_inl, min_ncc = max(min_inl, 0.5), max(min_ncc, 0.7)
            # a homography fitted to a broken mesh can collapse it onto a plain patch
            scale_ok = 0.5 < self._scale(V) / max(self._scale(self.V), 1e-9) < 2.0
        agrees = inl >= min_inl and ncc >= min_ncc and scale_ok
        local = (
            self.patch is not None
            and np.all(np.isfinite(V))
            and self.patch.refine(g, V, motion=V[self.mesh.anchor_index] - self.V[self.mesh.anchor_index])
        )
        if not agrees and not (local and self.patch.inliers >= 0.7 and self.patch.ncc >= 0.9):
            # before the cloth is declared gone, it is searched for in this very frame (from
            # the last good mesh and by re-detection): a prediction or a refinement that went
            # astray is no reason to report a cloth in plain view as lost
            found = self._search(g, note, "found again")
            if found is not None:
                return found
            return self._lose(g, f"lost (inliers {inl:.2f}, ncc {ncc:.2f})")
        self.V_prev, self.V = self.V, V
        self.prev_gray = g
        if local:
            inl, ncc = max(inl, self.patch.inliers), max(ncc, self.patch.ncc)
        return self._result(self.index, float(np.clip(inl * ncc, 0, 1)), note)

    def _unfold(self, g, V):
        try:
            H = fit_homography(self.mesh.V0, V, threshold=2.0, ransac=True).H
        except DegenerateHomography:
            return V, 0.0, 0.0
        Vh = apply_homography(H, self.mesh.V0)
        if not np.all(np.isfinite(Vh)):
            return V, 0.0, 0.0
        V2, inl, ncc = self._refine(g, Vh) if self.opt.analysis_by_synthesis else (Vh, *self._score(g, Vh))
        if self.mesh.folded(V2) >= self.opt.max_fold or not np.all(np.isfinite(V2)):
            V2 = Vh
            inl, ncc = self._score(g, Vh)
        return V2, inl, ncc

    def _lose(self, g, note) -> FrameResult:
        self.lost = True
        self.since_lost = 0
        self.V_prev = None
        return FrameResult(self.index, self.index / self.fps, True, 0.0, note=note)

    def _recover(self, g, note) -> FrameResult:
        self.since_lost += 1
        found = self._search(g, note, "recovered", self.since_lost % max(self.opt.redetect_every, 1) == 0)
        if found is not None:
            return found
        return FrameResult(self.index, self.index / self.fps, True, 0.0, note=(note + "; " if note else "") + "lost")

    def _search(self, g, note, what, redetect=True) -> FrameResult | None:
        """The cloth in ``g`` from the last good mesh or (``redetect``) by re-detection against
        the first frame, accepted with the stricter agreement of a re-detection; None if not
        found."""
        cands = [self.V]
        if redetect:
            H = self._redetect(g)
            if H is not None:
                cands.insert(0, apply_homography(H, self.mesh.V0))
        for V in cands:
            if not np.all(np.isfinite(V)):
                continue
            self.gain, self.bias = 1.0, 0.0
            V2, inl, ncc = self._refine(g, V)
            if self.mesh.folded(V2) >= self.opt.max_fold:
                V2, inl, ncc = self._unfold(g, V2)
            if inl >= max(self.opt.min_inliers, 0.5) and ncc >= max(self.opt.min_ncc, 0.7):
                self.V, self.V_prev, self.lost = V2, None, False
                if self.patch is not None:
                    self.patch.refine(g, V2, reset=True)
                self.prev_gray = g
                return self._result(self.index, float(np.clip(inl * ncc, 0, 1)), (note + "; " if note else "") + what)
        return None

    # ------------------------------------------------------------------ prediction
    def _predict(self, g) -> np.ndarray:
        import cv2

        V = self.V
        method = self.opt.flow
        if method == "none":
            if self.V_prev is not None:
                return V + 0.8 * (V - self.V_prev)
            return V.copy()
        x0, y0, x1, y1 = self._roi(V, 24)
        if x1 - x0 < 8 or y1 - y0 < 8:
            return V.copy()
        a = self.prev_gray[y0:y1, x0:x1]
        b = g[y0:y1, x0:x1]
        pts = (V - [x0, y0]).astype(np.float32)
        if method == "lk":
            nxt, st, err = cv2.calcOpticalFlowPyrLK(
                a,
                b,
                pts.reshape(-1, 1, 2),
                None,
                winSize=(21, 21),
                maxLevel=self.opt.flow_levels,
                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 0.01),
            )
            d = nxt.reshape(-1, 2) - pts
            wts = st.ravel().astype(float)
        else:
            a8, b8 = np.ascontiguousarray(a), np.ascontiguousarray(b)
            if method == "dis":
                dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_FAST)
                flow = dis.calc(a8, b8, None)
            elif method == "farneback":
                flow = cv2.calcOpticalFlowFarneback(a8, b8, None, 0.5, self.opt.flow_levels, 15, 3, 5, 1.1, 0)
            else:
                raise ValueError(f"unknown flow method {method!r}")
            fx = cv2.remap(flow[..., 0], pts[:, 0:1], pts[:, 1:2], cv2.INTER_LINEAR)
            fy = cv2.remap(flow[..., 1], pts[:, 0:1], pts[:, 1:2], cv2.INTER_LINEAR)
            d = np.c_[fx.ravel(), fy.ravel()]
            wts = np.ones(len(d))
        wts = wts * np.isfinite(d).all(1) * self._texture
        sup = getattr(self, "_support", None)
        if sup is not None and len(sup) == len(wts):
            # vertices the synthesis could not see last frame (occluded) get their motion
            # from the cloth's, not from flow that may follow the occluder
            # (its neighbours' too: an occluder reaches a vertex's flow window before the
            # vertex's own triangles)
            import cv2

            near = cv2.erode(
                sup.reshape(self.mesh.ny, self.mesh.nx).astype(np.float32),
                np.ones((3, 3), np.uint8),
                borderType=cv2.BORDER_REPLICATE,
            )
            wts = wts * np.clip((near.ravel() - 0.3) / 0.5, 0.0, 1.0)
        # the flow corrects the constant-velocity prediction: where it sees nothing (washed
        # out, hidden) the cloth goes on as it moved, not as a few distant vertices move
        cv = 0.8 * (V - self.V_prev) if self.V_prev is not None else np.zeros_like(V)
        d = np.nan_to_num(d) - cv
        return V + cv + self._smooth_displacements(V, d, wts)

    def _smooth_displacements(self, V, d, w0) -> np.ndarray:
        """Displacements of all vertices from per-vertex observations ``d`` of weights
        ``w0``: a similarity motion of the whole mesh (weighted, Huber) plus a smooth
        deviation from it (Huber IRLS with the second-difference prior) that vanishes where
        nothing is observed. Vertices without texture or hidden from view thus move with the
        cloth instead of following the flow of whatever passes over them."""
        n = self.mesh.n
        if n == 0 or not np.any(w0 > 0):
            return np.zeros_like(d) if not np.any(w0 > 0) else d
        g = _similarity_motion(V, d, w0)
        r = d - g
        lam = self.opt.smoothness * 4.0
        w = w0.copy()
        sol = np.zeros_like(r)
        wmean = max(float(w0.mean()), 1e-6)
        for _ in range(3):
            A = np.diag(w + 0.01 * wmean) + lam * wmean * self.mesh.DtD
            sol = np.linalg.solve(A, w[:, None] * r)
            e = np.linalg.norm(sol - r, axis=1)
            s = max(1.4826 * np.median(e[w0 > 0]), 0.3)
            w = w0 * np.where(e < 1.5 * s, 1.0, 1.5 * s / np.maximum(e, 1e-9))
        return g + sol

    # ------------------------------------------------------------------ analysis by synthesis
    def _roi(self, V, margin):
        h, w = self.shape
        x0 = int(max(np.floor(V[:, 0].min()) - margin, 0))
        y0 = int(max(np.floor(V[:, 1].min()) - margin, 0))
        x1 = int(min(np.ceil(V[:, 0].max()) + margin + 1, w))
        y1 = int(min(np.ceil(V[:, 1].max()) + margin + 1, h))
        return x0, y0, max(x1, x0), max(y1, y0)

    def _scale(self, V) -> float:
        a0 = np.abs(_areas(self.mesh.V0, self.mesh.triangles)).sum()
        a1 = np.abs(_areas(V, self.mesh.triangles)).sum()
        return float(np.sqrt(a1 / a0)) if a0 > 0 and np.isfinite(a1) and a1 > 0 else 1.0

    def _levels_for(self, V):
        """Pyramid levels (coarsest first) adapted to the mesh's current scale ``s``: template
        pixels are taken at least ``1/s`` apart, and the template is blurred so that, seen at
        scale ``s``, it matches the blur of the current image (native blur assumed 0.5 px)."""
        import cv2

        s = self._scale(V)
        q = 2.0 ** (np.round(4 * np.log2(np.clip(s, 1 / 64, 64))) / 4)  # quarter octaves
        if abs(np.log2(q)) < 0.3:
            q = 1.0
        key = float(q)
        if key in self._level_cache:
            return self._level_cache[key]
        beta = 0.5
        out = []
        for lev in range(self.opt.levels):
            st = self._stride * 2**lev
            if q < 1:
                st = max(st, int(np.floor(1.0 / q)) * 2**lev)
            sig_i = 0.0 if st * q <= 1.0 else 0.5 * st * q
            sig_t = 0.0 if sig_i == 0 and q >= 1 else float(np.sqrt(max((sig_i**2 + beta**2) / q**2 - beta**2, 0.0)))
            sig_t = round(sig_t, 2)
            if sig_t not in self._blurred:
                self._blurred[sig_t] = cv2.GaussianBlur(self.template, (0, 0), sig_t) if sig_t > 0 else self.template
            out.append(_Level(self.mesh, st, sig_i, self._blurred[sig_t], sig_t, self.template))
        out.reverse()
        self._level_cache[key] = out
        return out

    def _refine(self, g, V):
        V = V.copy()
        Vp = V.copy()  # the prediction: where a vertex without data of its own stays
        self.levels = self._levels_for(V)
        a, b = self.gain, self.bias
        iters = list(self.opt.iterations) + [self.opt.iterations[-1]] * len(self.levels)
        inl, ncc = 0.0, 0.0
        for li, lev in enumerate(self.levels):
            if len(lev.p) < 6:
                continue
            x0, y0, x1, y1 = self._roi(V, 4 + 3 * lev.sigma)
            if x1 - x0 < 4 or y1 - y0 < 4:
                return V, 0.0, 0.0
            stack = image_stack(g[y0:y1, x0:x1], lev.sigma)
            rh, rw = stack.shape[:2]
            last = li == len(self.levels) - 1
            rho = sc = None
            off = np.array([x0, y0], float)
            for _ in range(iters[li]):
                P = lev.B @ V - off
                inside = (P[:, 0] >= 0) & (P[:, 0] <= rw - 1) & (P[:, 1] >= 0) & (P[:, 1] <= rh - 1)
                if np.count_nonzero(inside) / len(inside) < 0.2:
                    return V, 0.0, 0.0
                s = bilinear(stack, P).astype(np.float64)
                Iw, Ix, Iy = s[:, 0], s[:, 1], s[:, 2]
                valid = inside & (np.abs(s[:, 3] - lev.clipped) < CLIP_TOLERANCE)
                if valid.sum() < 6:  # clipped: the next, finer level may see more
                    break
                T = lev.T
                r = Iw - (a * T + b)
                if sc is None:  # the residuals' scale, once per level
                    sc = max(1.4826 * np.median(np.abs(r[valid] - np.median(r[valid]))), 2.0)
                c = 4.685 * sc
                ar = np.abs(r)
                rho = tukey(r, c, ar < c)
                rho *= valid
                rho = mask_occluder(rho, (ar >= c) & valid, lev.grid, lev.stride)
                dV, da, db = self._gn_step(lev, Ix, Iy, T, r, rho, V, Vp)
                if not (np.all(np.isfinite(dV)) and np.isfinite(da) and np.isfinite(db)):
                    return V, 0.0, 0.0
                step = np.abs(dV).max()
                if step > 50:  # divergence guard
                    dV *= 50 / step
                V = V + dV
                a, b = a + da, b + db
                if not (0.2 < a < 5):
                    a, b = 1.0, 0.0
                if step < 0.01:
                    break
            if last and rho is not None:
                # per-vertex support: fraction of its pixels that agree with the synthesis
                tot = lev.Bt @ np.ones(len(rho))
                self._support = np.where(tot > 0, (lev.Bt @ rho) / np.maximum(tot, 1e-9), 0.0)
                # agreement of the pixels that can be seen (clipped ones say nothing), times
                # the share of the region inside the frame
                inl = float(rho[valid].sum() / max(valid.sum(), 1)) * float(inside.mean())
                m = rho > 0.5
                if m.sum() > 10:
                    ncc = normalized_correlation(Iw[m], T[m])
        self.gain, self.bias = a, b
        return V, inl, ncc

    def _gn_step(self, lev, Ix, Iy, T, r, rho, V, Vp):
        n = self.mesh.n
        c3 = np.stack([rho * Ix * Ix, rho * Ix * Iy, rho * Iy * Iy], axis=1)
        S = (lev.W6 @ c3).reshape(-1, 6, 3)  # per triangle: 6 unique products x 3 channels
        Hxx, Hxy, Hyy = (
            np.bincount(lev.scat_idx, S[:, :, ch][:, lev.scat_col].ravel(), minlength=n * n).reshape(n, n)
            for ch in range(3)
        )
        rIx, rIy = rho * Ix, rho * Iy
        C = lev.Bt @ np.stack([-rIx * T, -rIy * T, -rIx, -rIy, rIx * r, rIy * r], axis=1)
        Hxa, Hya, Hxb, Hyb, gxv, gyv = C.T
        rT = rho * T
        Haa, Hab, Hbb = (rT * T).sum(), rT.sum(), rho.sum()
        ga, gb = -(rT * r).sum(), -(rho * r).sum()
        m = 2 * n + 2
        Hm = np.zeros((m, m))
        Hm[:n, :n], Hm[:n, n : 2 * n], Hm[n : 2 * n, n : 2 * n] = Hxx, Hxy, Hyy
        Hm[n : 2 * n, :n] = Hxy.T
        Hm[:n, 2 * n], Hm[n : 2 * n, 2 * n] = Hxa, Hya
        Hm[:n, 2 * n + 1], Hm[n : 2 * n, 2 * n + 1] = Hxb, Hyb
        Hm[2 * n, : 2 * n], Hm[2 * n + 1, : 2 * n] = Hm[: 2 * n, 2 * n], Hm[: 2 * n, 2 * n + 1]
        Hm[2 * n :, 2 * n :] = [[Haa, Hab], [Hab, Hbb]]
        gvec = np.concatenate([gxv, gyv, [ga, gb]])
        dmean = max(np.trace(Hm[: 2 * n, : 2 * n]) / (2 * n), 1e-6)
        # second differences shrink with the spacing h as h^2 and their count grows as 1/h^2:
        # scaling by (cells/8)^4 keeps the prior's strength independent of the mesh resolution
        lam = self.opt.smoothness * dmean * self._prior_scale
        Hm[:n, :n] += lam * self.mesh.DtD
        Hm[n : 2 * n, n : 2 * n] += lam * self.mesh.DtD
        gvec[:n] += lam * self.mesh.DtD @ V[:, 0]
        gvec[n : 2 * n] += lam * self.mesh.DtD @ V[:, 1]
        mu = CARRY * dmean
        Hm[np.diag_indices(2 * n)] += mu
        gvec[:n] += mu * (V[:, 0] - Vp[:, 0])
        gvec[n : 2 * n] += mu * (V[:, 1] - Vp[:, 1])
        Hm[np.diag_indices(m)] += 1e-3 * dmean + 1e-9
        Hm[2 * n, 2 * n] += 1e-3 * Haa + 1e-9
        Hm[2 * n + 1, 2 * n + 1] += 1e-3 * Hbb + 1e-9
        try:
            if m > 900:
                import scipy.sparse as sp
                import scipy.sparse.linalg as spl

                d = spl.spsolve(sp.csc_matrix(Hm), -gvec)
            else:
                import scipy.linalg as sl

                d = sl.cho_solve(sl.cho_factor(Hm, check_finite=False), -gvec, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return np.full((n, 2), np.nan), np.nan, np.nan
        return d[: 2 * n].reshape(2, n).T, d[2 * n], d[2 * n + 1]

    def _score(self, g, V):
        """Inlier fraction and NCC of the synthetic frame at ``V`` (without refining)."""
        import cv2

        lev = self._levels_for(V)[-1]
        P = self.mesh.warp(V, lev.idx, lev.w).astype(np.float32)
        h, w = self.shape
        valid = (P[:, 0] >= 0) & (P[:, 0] <= w - 1) & (P[:, 1] >= 0) & (P[:, 1] <= h - 1)
        g = g.astype(np.float32)
        src = cv2.GaussianBlur(g, (0, 0), lev.sigma) if lev.sigma > 0 else g
        Iw = bilinear(src, P).ravel().astype(float)
        if valid.sum() < 10:
            return 0.0, 0.0
        A = np.c_[lev.T[valid], np.ones(valid.sum())]
        coef, *_ = np.linalg.lstsq(A, Iw[valid], rcond=None)
        r = Iw[valid] - A @ coef
        sc = max(1.4826 * np.median(np.abs(r)), 2.0)
        inl = float(np.mean(np.abs(r) < 3 * sc)) * float(valid.mean())
        return inl, normalized_correlation(Iw[valid], lev.T[valid])

    # ------------------------------------------------------------------ re-detection
    def _redetect(self, g):
        import cv2

        if self._orb is None:
            self._orb = cv2.ORB_create(1500)
            x0, y0, x1, y1 = self._roi(self.mesh.V0, 0)
            mask = np.zeros(self.shape, np.uint8)
            mask[y0:y1, x0:x1] = 255
            t8 = np.clip(self.template, 0, 255).astype(np.uint8)
            self._kp0, self._des0 = self._orb.detectAndCompute(t8, mask)
        if self._des0 is None or len(self._kp0) < 8:
            return None
        found = match_reference(self._orb, self._des0, g)
        if found is None:
            return None
        kp, good = found
        src = np.float32([self._kp0[m.queryIdx].pt for m in good])
        dst = np.float32([kp[m.trainIdx].pt for m in good])
        H, mask = cv2.findHomography(src, dst, cv2.RANSAC, 4.0)
        if H is None or mask is None or mask.sum() < 10 or not np.all(np.isfinite(H)):
            return None
        return H

    # ------------------------------------------------------------------ output
    def _result(self, index, confidence, note="") -> FrameResult:
        V = self.V
        anchor = V[self.mesh.anchor_index].copy() if self.patch is None else self.patch.anchor(V)
        H = R = cond = None
        try:
            # vertices weighted by what places them: texture of their own, seen this frame
            sup = getattr(self, "_support", None)
            wts = HOMOGRAPHY_FLOOR + self._texture
            if sup is not None and len(sup) == len(V) and (sup > 0.5).sum() >= 4:
                wts = HOMOGRAPHY_FLOOR + self._texture * np.clip((sup - 0.5) / 0.4, 0.0, 1.0) ** 2
            fit = fit_homography(self.mesh.V0, V, weights=wts, threshold=1.0)
            H, cond = fit.H, fit.condition
            if self.patch is not None:
                H = local_homography(H, *self.patch.local_points(V))
            R = rotation_from_homography(H, self.K)
        except DegenerateHomography as e:
            note = (note + "; " if note else "") + f"no orientation: {e}"
            H = R = None
        if not np.all(np.isfinite(anchor)):
            return FrameResult(index, index / self.fps, True, 0.0, note="non-finite anchor")
        return FrameResult(index, index / self.fps, False, confidence, anchor, H, R, cond, V.copy(), note)


def local_homography(H, P, X) -> np.ndarray:
    """``A H`` with ``A`` the affine map that takes ``H``'s image of the first-frame points
    ``P`` onto their local positions ``X``: the perspective of the whole cloth, the in-plane
    motion (rotation, shear, scale) of the neighbourhood of the anchor."""
    Y = apply_homography(H, P)
    c = Y.mean(0)
    M, *_ = np.linalg.lstsq(np.c_[Y - c, np.ones(len(Y))], X, rcond=None)
    A = np.eye(3)
    A[:2, :2] = M[:2].T
    A[:2, 2] = M[2] - M[:2].T @ c
    out = A @ H
    if not np.all(np.isfinite(out)) or abs(out[2, 2]) < 1e-12:
        raise DegenerateHomography("local motion is degenerate")
    return out / out[2, 2]


SIMILARITY_PRIOR = 4.0
"""The rotation and scale of a frame's predicted motion are pulled towards none with the
weight of this many vertices spread over the whole mesh: when only a few vertices close
together see texture (the cloth washed out by the exposure, the rest hidden), their flow
fixes the translation but would turn and scale the whole mesh by its noise."""


def _similarity_motion(V, d, w, iterations: int = 3) -> np.ndarray:
    """Displacements at ``V`` of the similarity (rotation, scale, translation) that best fits
    the observed displacements ``d`` (weights ``w``, Huber; rotation and scale pulled towards
    none, :data:`SIMILARITY_PRIOR`); the weighted median translation where the points do not
    determine one."""
    W = np.maximum(np.asarray(w, float), 0.0)
    X = V + d
    ww = W.copy()
    out = None
    spread = float(((V - V.mean(0)) ** 2).sum(1).mean()) * SIMILARITY_PRIOR
    for _ in range(iterations):
        s = ww.sum()
        if s <= 1e-12:
            break
        cv = (ww[:, None] * V).sum(0) / s
        cx = (ww[:, None] * X).sum(0) / s
        p, q = V - cv, X - cx
        a = (ww * (p * q).sum(1)).sum()
        b = (ww * (p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0])).sum()
        den = (ww * (p * p).sum(1)).sum()
        if den + spread <= 1e-9 * s:
            out = np.broadcast_to(cx - cv, V.shape).copy()
            break
        a, b = (a + spread) / (den + spread), b / (den + spread)
        M = np.array([[a, -b], [b, a]])
        out = (p @ M.T + cx) - V
        e = np.linalg.norm(out - d, axis=1)
        sc = max(1.4826 * np.median(e[W > 0]), 0.3)
        ww = W * np.where(e < 1.5 * sc, 1.0, 1.5 * sc / np.maximum(e, 1e-9))
    if out is None:
        k = W > 0
        out = np.broadcast_to(np.median(d[k], axis=0) if k.any() else np.zeros(2), V.shape).copy()
    return out


def track_frames(frames, region, anchor, K=None, options=None, fps=30.0, progress=None):
    """Track over an iterable of frames; returns a list of :class:`FrameResult`."""
    it = iter(frames)
    first = next(it)
    tr = ClothTracker(first, region, anchor, K, options, fps)
    out = [tr.first]
    for f in it:
        out.append(tr.step(f))
        if progress:
            progress(out[-1])
    return out
