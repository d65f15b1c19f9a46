# SPDX-License-Identifier: GPL-3.0-or-later
"""View-dependent blending of the two nearest capture angles (the paper's section 2.2).

* :func:`bracket`: for a view angle ``a``, the capture angles ``alpha_f <= a <= alpha_c`` just
  below and above it and ``t = (a - alpha_f) / (alpha_c - alpha_f)``; angles beyond the captured
  range clamp to the first/last view; an angle equal to a capture angle gives that view with
  weight exactly 1 (uneven steps are fine).
* Blends of the two samples ``c_f``, ``c_c``: ``nearest`` (t < 0.5 ? c_f : c_c), ``linear``
  ``(1 - t) c_f + t c_c``, ``bezier``: weight ``w = B(t)``, the cubic Bezier with control values
  ``0, k, 1 - k, 1`` and ``k = (1 - s) / 3``, ``s = clamp(steepness * |g_f - g_c|, 0, 1)`` with
  ``g`` the grey level (Rec. 709 luma, 0..1). ``s = 0`` is exactly linear; ``s = 1`` is the
  smoothstep ``3t^2 - 2t^3`` (slope 1.5 at the middle): pixels whose grey levels differ a lot
  (specular flashes) switch faster, so a highlight is not ghosted into two half-bright copies.
  ``B(0) = 0``, ``B(1) = 1`` always.
* :func:`render_view`: the numpy renderer used for evaluation: disparity-compensated
  interpolation. Both captures are warped into the novel view through the hull (each pixel's
  ray meets the hull, the point is projected into the two captures with their calibration -
  the paper's per-view texture coordinates - with occlusion by the hull's depth buffers); the
  residual misalignment of the two warped frames (a crystal refracts, the metal reflects, the
  hull is an outer bound) is measured by dense optical flow (OpenCV DIS) and each frame moved
  its share along it; with the flow interpolation of the raw captures and the raw captures
  themselves these are three hypotheses, blended per pixel by their photo-consistency.
  At the middle between two captures a plain average is already second-order accurate, so
  the gain over the naive peer grows with the spacing (measured by
  ``benchmarks/bench_turntable.py``, numbers in the README).
* :func:`naive_view`: the peer without geometry: blends the two nearest images directly.
* The Bezier blend equals the linear one at ``t = 0.5`` (``B(1/2) = 1/2`` for every ``k``), so
  held-out views half way between captures cannot tell them apart.
"""

from __future__ import annotations

import numpy as np

from ..domain.errors import JewelError

MODES = ("nearest", "linear", "bezier")
LUMA = np.array([0.2126, 0.7152, 0.0722])


def bracket(angles, a: float) -> tuple[int, int, float]:
    A = np.asarray(angles, float)
    if len(A) == 1:
        return 0, 0, 0.0
    a = float(np.clip(a, A[0], A[-1]))
    i = int(np.searchsorted(A, a, side="right") - 1)
    i = min(max(i, 0), len(A) - 2)
    t = (a - A[i]) / (A[i + 1] - A[i])
    return i, i + 1, float(np.clip(t, 0.0, 1.0))


def bezier_weight(t, s):
    k = (1 - np.clip(s, 0, 1)) / 3
    u = 1 - t
    return 3 * k * t * u * u + 3 * (1 - k) * t * t * u + t**3


def blend(cf: np.ndarray, cc: np.ndarray, t: float, mode: str = "linear", steepness: float = 4.0):
    """Blend float colour arrays (..., 3) in [0, 255] or [0, 1] (grey difference scaled to 0..1)."""
    if mode not in MODES:
        raise JewelError("blend", mode, " or ".join(MODES))
    if mode == "nearest":
        return cf if t < 0.5 else cc
    if mode == "linear":
        return (1 - t) * cf + t * cc
    scale = 255.0 if max(float(np.max(cf, initial=0)), float(np.max(cc, initial=0))) > 1.0 else 1.0
    d = np.abs((cf - cc) @ LUMA) / scale
    w = bezier_weight(t, steepness * d)[..., None]
    return (1 - w) * cf + w * cc


def naive_view(images, angles, a, mode="linear", steepness=4.0) -> np.ndarray:
    i, j, t = bracket(angles, a)
    out = blend(images[i].astype(np.float64), images[j].astype(np.float64), t, mode, steepness)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _source_depth(model, k: int) -> np.ndarray:
    """Hull depth buffer of capture view ``k`` (cached on the model)."""
    from .textures import zbuffer

    cache = model.__dict__.setdefault("_zbuffers", {})
    if k not in cache:
        cache[k] = zbuffer(model.vertices, model.faces, model.Ps[k], model.background.shape[:2])
    return cache[k]


def _visible(model, k: int, X: np.ndarray, tol: float):
    """Pixels of ``X`` in view ``k`` and whether the hull shows X there (depth test; a point
    within ``tol`` mm of the front surface counts as seen, and so does one the hull's depth
    buffer misses at a silhouette edge)."""
    from .calibration import project

    uv, z = project(model.Ps[k], X)
    zb = _source_depth(model, k)
    h, w = zb.shape
    col = np.clip(np.round(uv[:, 0]).astype(int), 0, w - 1)
    row = np.clip(np.round(uv[:, 1]).astype(int), 0, h - 1)
    front = zb[row, col]
    return uv, (z <= front + tol) | ~np.isfinite(front)


def _flow(a: np.ndarray, b: np.ndarray, up: int = 2) -> np.ndarray:
    """Dense optical flow a -> b: (H, W, 2) with a(p) ~ b(p + flow(p)). OpenCV DIS (medium
    preset, 20 variational refinement iterations) on the grey images upsampled ``up`` times
    (small captures: sub-pixel motion), the flow brought back to the image's pixels."""
    import cv2

    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    dis.setVariationalRefinementIterations(20)
    g = [cv2.cvtColor(np.clip(x + 0.5, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY) for x in (a, b)]
    if up > 1:
        g = [cv2.resize(x, None, fx=up, fy=up, interpolation=cv2.INTER_CUBIC) for x in g]
    F = dis.calc(g[0], g[1], None)
    if up > 1:
        F = cv2.resize(F, (a.shape[1], a.shape[0]), interpolation=cv2.INTER_AREA) / up
    return F


def flow_pair(A: np.ndarray, B: np.ndarray, t: float, checked: bool = False):
    """Two frames moved toward the in-between position ``t`` along their dense flow (both
    directions): A at ``p - t F_AB(p)``, B at ``p - (1 - t) F_BA(p)``. ``checked``: also the
    flows' forward-backward disagreement per pixel (:func:`flow_check`)."""
    F, G = _flow(A, B), _flow(B, A)
    pair = (_pull(A, F, t), _pull(B, G, 1 - t))
    return (*pair, flow_check(F, G)) if checked else pair


def flow_check(F: np.ndarray, G: np.ndarray) -> np.ndarray:
    """How much the two flows contradict each other, per pixel, against the tolerance of the
    forward-backward check of Sundaram, Brox and Keutzer (2010):
    ``|F(p) + G(p + F(p))|^2 / (0.01 (|F|^2 + |G(p + F(p))|^2) + 0.5)``, the larger of the two
    directions (a flow that follows real motion comes back to where it started, within a
    tolerance that grows with the motion; one fitted to a highlight that appears in one frame
    only does not). Below 1: consistent."""
    import cv2

    h, w = F.shape[:2]
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))

    def check(X, Y):
        Yx = cv2.remap(
            Y.astype(np.float32), gx + X[..., 0], gy + X[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        return ((X + Yx) ** 2).sum(2) / (0.01 * ((X**2).sum(2) + (Yx**2).sum(2)) + 0.5)

    return np.maximum(check(F, G), check(G, F))


PULL_INTERPOLATION = 2  # cv2.INTER_CUBIC: bilinear smooths sub-pixel shifts as much as naive blending


def _pull(img: np.ndarray, flow: np.ndarray, s: float) -> np.ndarray:
    """``img`` sampled at ``p - s * flow(p)`` (:data:`PULL_INTERPOLATION`, edges replicated)."""
    import cv2

    h, w = img.shape[:2]
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    return cv2.remap(
        img.astype(np.float32),
        gx - s * flow[..., 0],
        gy - s * flow[..., 1],
        PULL_INTERPOLATION,
        borderMode=cv2.BORDER_REPLICATE,
    )


def warped_pair(model, a: float, i: int, j: int, motion: bool = False):
    """The captures ``i`` and ``j`` warped into the view at angle ``a`` through the hull
    (disparity compensation): rasterise the hull in the target view, intersect each pixel's
    ray with its triangle (the surface point X), project X into both captures with their
    calibration and sample there; where the hull hides X from one capture (depth test against
    that capture's hull depth buffer) the other one's sample is used for both. Returns
    (W_i, W_j, mask): float RGB frames (the backdrop outside the hull, the captures themselves
    in a 2 px band around it) and the hull's mask in the view; ``motion``: also the distance
    between the two captures' pixels of each surface point (the motion the hull predicts)."""
    import cv2

    from .calibration import project, view_pose
    from .raster import barycentric, triangle_ids
    from .textures import sample

    h, w = model.background.shape[:2]
    T = view_pose(model.camera, a)
    P = model.K @ T[:3]
    uv, z = project(P, model.vertices)
    tri = uv[model.faces]
    ids = triangle_ids(tri, z[model.faces].mean(1), (h, w))
    rr, cc, t_id, bc = barycentric(ids, tri)
    R, tt = T[:3, :3], T[:3, 3]
    C = -R.T @ tt
    rays = np.stack([cc, rr, np.ones_like(cc)], axis=1).astype(float) @ np.linalg.inv(model.K).T @ R
    tri3 = model.vertices[model.faces[t_id]]
    n = np.cross(tri3[:, 1] - tri3[:, 0], tri3[:, 2] - tri3[:, 0])
    den = (n * rays).sum(1)
    s = ((n * (tri3[:, 0] - C)).sum(1)) / np.where(np.abs(den) < 1e-12, 1e-12, den)
    X_bc = (tri3 * bc[:, :, None]).sum(1)
    X = np.where((np.abs(den) > 1e-9)[:, None] & (s > 0)[:, None], C + s[:, None] * rays, X_bc)
    tol = 0.02 * max(float(np.ptp(model.vertices, axis=0).max()), 1e-6)
    pi, vi = _visible(model, i, X, tol)
    ci = sample(model.images[i], pi)
    if j != i:
        pj, vj = _visible(model, j, X, tol)
        cj = sample(model.images[j], pj)
        only_i, only_j = vi & ~vj, vj & ~vi
        cj[only_i] = ci[only_i]
        ci[only_j] = cj[only_j]
    else:
        cj = ci
    mask = np.zeros((h, w), bool)
    mask[rr, cc] = True
    # outside the hull the backdrop; in a 2 px band around it the captures as they are (the odd
    # edge pixel of the jewel that the hull's raster misses is not replaced by the backdrop)
    band = cv2.dilate(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool) & ~mask
    Wi, Wj = model.background.astype(np.float32), model.background.astype(np.float32)
    Wi[band], Wj[band] = model.images[i][band], model.images[j][band]
    Wi[rr, cc] = ci
    Wj[rr, cc] = cj
    if not motion:
        return Wi, Wj, mask
    # the motion the hull predicts between the two captures (pixels; the backdrop: none)
    M = np.zeros((h, w), np.float32)
    if j != i:
        M[rr, cc] = np.linalg.norm(pi - pj, axis=1)
    return Wi, Wj, mask, M


METHODS = ("select", "hull", "flow", "warp", "none")
SELECT_SIGMA = 20.0  # grey levels (sum of |dR|+|dG|+|dB| over a 5x5 window, mean)


FLOW_CHECK = 1.0
"""A flow is believed where it agrees forward and backward (weight ``exp(-e / FLOW_CHECK)``,
``e`` of :func:`flow_check`: 1 at the check's tolerance)."""
FLOW_TRUST_PX = 2.0
"""Where the hull predicts the two captures this many pixels apart, the flow is believed
whatever its check says (the check fails at every occlusion of a large motion, and the
plain blend there is two copies of everything that moved)."""


def _disagreement(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Local disagreement of two frames: ``|dR| + |dG| + |dB|``, mean over a 5x5 window."""
    import cv2

    return cv2.blur(np.abs(p - q).sum(2), (5, 5))


def flow_trust(err: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Where the flow step is believed (0..1): its two flows agree forward and backward
    (``err`` from :func:`flow_check`), or the hull predicts the two captures at least
    :data:`FLOW_TRUST_PX` pixels apart there (``predicted``; fading in over the pixel below).
    The rest is where a dense capture's two images are about a pixel apart and the flow
    claims more: a highlight that appears in one of them only, which the flow moves away
    (and photo-consistency then prefers, both frames dark) though the plain blend keeps it."""
    consistent = np.exp(-err / FLOW_CHECK)
    return np.maximum(consistent, np.clip(predicted - (FLOW_TRUST_PX - 1.0), 0.0, 1.0))


def render_view(
    model, a: float, mode: str = "bezier", steepness: float = 4.0, method: str = "select", fallback: bool = True
) -> np.ndarray:
    """Novel view at turntable angle ``a`` from a :class:`~.pipeline.Model`: disparity-
    compensated interpolation of the two nearest captures f and c.

    Hypotheses, each a pair of frames aligned to the view, blended with ``mode`` at ``t``:

    * ``hull``: both captures warped into the view through the hull (:func:`warped_pair`,
      occlusion by the hull's depth), then the residual misalignment of the two warped frames
      (what the surface cannot explain: refraction, reflections, a hull that is only an outer
      bound) measured by dense optical flow (DIS, both directions) and each frame moved its
      share of the way along it (:func:`flow_pair`);
    * ``flow``: the same flow interpolation on the raw captures (apparent motion only);
    * ``none``: the captures as they are (what stays put: backdrop, lit facets).

    ``select`` (default) blends the three per pixel with weights ``exp(-(e_h - min e) / sigma)``,
    ``e_h`` the local disagreement of hypothesis h's two frames (photo-consistency, as a plane
    sweep picks depths): a hypothesis under which f and c agree is believed. ``warp``: the
    hull-warped frames without flow. An angle equal to a capture angle gives that capture
    exactly; beyond the captured range the end capture is used (warped to the angle).

    ``fallback`` (``select`` only): per pixel back to the plain blend of the two captures
    where the flow step is not believed (:func:`flow_trust`: its forward-backward check fails
    where the hull predicts a small motion), a rule of the flows and the hull alone (no view
    it is measured on enters it)."""
    import cv2

    if mode not in MODES:
        raise JewelError("blend", mode, " or ".join(MODES))
    if method not in METHODS:
        raise JewelError("method", method, " or ".join(METHODS))
    i, j, t = bracket(model.angles, a)
    if t == 0.0 and float(model.angles[i]) == float(a):
        return model.images[i].copy()  # a capture angle: that view exactly
    if t == 1.0 and float(model.angles[j]) == float(a):
        return model.images[j].copy()
    if t == 1.0:
        i, t = j, 0.0
    if t == 0.0:  # beyond the range: the end capture, warped to the angle
        Wi, _, mask = warped_pair(model, a, i, i)
        out = model.background.astype(np.float64).copy()
        out[mask] = Wi[mask]
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)
    A, B = model.images[i].astype(np.float32), model.images[j].astype(np.float32)
    pairs = {}
    if method in ("select", "none"):
        pairs["none"] = (A, B)
    trust = {}  # the hull flow's forward-backward check (fallback only)
    if method in ("select", "flow"):
        pairs["flow"] = flow_pair(A, B, t)
    if method in ("select", "hull", "warp"):
        Wi, Wj, mask, predicted = warped_pair(model, a, i, j, motion=True)
        if method != "warp" and mask.any():
            *pairs["hull"], err = flow_pair(Wi, Wj, t, checked=True)
            trust["hull"] = err
        else:
            pairs["hull"] = (Wi, Wj)
    outs = [blend(p.astype(np.float64), q.astype(np.float64), t, mode, steepness) for p, q in pairs.values()]
    if len(outs) == 1:
        out = outs[0]
    else:
        e = np.stack([_disagreement(p, q) for p, q in pairs.values()])
        w = np.exp(-(e - e.min(0)) / SELECT_SIGMA)
        w /= w.sum(0)
        out = sum(wk[..., None] * o for wk, o in zip(w, outs))
        if fallback and "hull" in trust:  # the plain blend where the hull's flow is not believed
            wn = 1.0 - flow_trust(trust["hull"], cv2.dilate(predicted, np.ones((5, 5), np.uint8)))
            out = wn[..., None] * outs[0] + (1 - wn[..., None]) * out
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)
