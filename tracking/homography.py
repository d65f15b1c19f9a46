# SPDX-License-Identifier: GPL-3.0-or-later
"""Homography from tracked points, and its decomposition into a rotation.

* :func:`fit_homography` — Hartley-normalised DLT inside an iteratively re-weighted (Huber)
  loop, optionally seeded by RANSAC; it reports the *conditioning* of the estimate
  (``condition`` = s1 / s8 of the normalised 9-column DLT matrix: a well spread quadrilateral
  gives 1e1..1e3, nearly collinear points 1e6 and more) and refuses degenerate input with
  :class:`DegenerateHomography` instead of returning NaN.
* :func:`rotation_from_homography` — the plane seen in the first frame is assumed fronto-parallel
  (the cloth faces the mirror); with ``K`` the intrinsics, ``K^-1 H K`` has the first two
  columns of the relative rotation (scaled) as its first two columns. They are normalised,
  completed by their cross product and projected onto SO(3) with an SVD.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_CONDITION = 1e7
"""Above this condition number the DLT is considered degenerate (collinear/coincident points)."""


class DegenerateHomography(ValueError):
    """The points do not determine a homography (too few, coincident or collinear)."""


@dataclass(frozen=True)
class HomographyFit:
    H: np.ndarray
    """3x3, maps source pixels to destination pixels, normalised so that H[2,2] == 1."""
    condition: float
    """Condition number s1/s8 of the normalised DLT system (large: ill-conditioned)."""
    inliers: np.ndarray
    """Boolean mask of the points that agree within the robust threshold."""
    rms: float
    """Root mean square transfer error of the inliers, pixels."""


def default_intrinsics(width: int, height: int) -> np.ndarray:
    """The documented default: focal = 1.2 * max(width, height) pixels, principal point centred."""
    f = 1.2 * max(width, height)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def _normaliser(pts: np.ndarray) -> np.ndarray:
    c = pts.mean(axis=0)
    d = np.sqrt(((pts - c) ** 2).sum(axis=1)).mean()
    if not np.isfinite(d) or d < 1e-9:
        raise DegenerateHomography("points coincide")
    s = np.sqrt(2.0) / d
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


def _homogeneous(pts: np.ndarray) -> np.ndarray:
    out = np.ones((len(pts), 3))
    out[:, :2] = pts
    return out


def _apply(H: np.ndarray, pts: np.ndarray) -> np.ndarray:
    ph = _homogeneous(pts) @ H.T
    w = ph[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return ph[:, :2] / w


def apply_homography(H: np.ndarray, pts) -> np.ndarray:
    """Map ``(N,2)`` pixel points through ``H``."""
    return _apply(np.asarray(H, float), np.asarray(pts, float).reshape(-1, 2))


def _dlt_system(src: np.ndarray, dst: np.ndarray) -> tuple:
    """The normalisers and the direct linear transform's matrix of a correspondence (the
    weights apart: they change between the robust fit's iterations, these do not)."""
    Ts, Td = _normaliser(src), _normaliser(dst)
    s = _apply(Ts, src)
    d = _apply(Td, dst)
    n = len(s)
    A = np.zeros((2 * n, 9))
    xy1 = _homogeneous(s)
    u, v = d[:, 0], d[:, 1]
    A[0::2, 0:3] = xy1
    A[0::2, 6:9] = -u[:, None] * xy1
    A[1::2, 3:6] = xy1
    A[1::2, 6:9] = -v[:, None] * xy1
    return Ts, Td, A


def _dlt_solve(system: tuple, w: np.ndarray) -> tuple[np.ndarray, float]:
    Ts, Td, A = system
    sw = np.sqrt(np.repeat(w, 2))[:, None]
    _, sv, vt = np.linalg.svd(A * sw, full_matrices=False)
    if len(sv) < 9:
        raise DegenerateHomography("fewer than 4 points with weight")
    cond = float(sv[0] / sv[7]) if sv[7] > 0 else np.inf
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise DegenerateHomography(f"ill-conditioned (condition {cond:.3g}): collinear points")
    Hn = vt[-1].reshape(3, 3)
    H = np.linalg.inv(Td) @ Hn @ Ts
    if abs(H[2, 2]) < 1e-12 or not np.all(np.isfinite(H)):
        raise DegenerateHomography("homography maps the origin to infinity")
    return H / H[2, 2], cond


def _dlt(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float]:
    return _dlt_solve(_dlt_system(src, dst), w)


def fit_homography(
    src, dst, weights=None, threshold: float = 2.0, ransac: bool = False, iterations: int = 3
) -> HomographyFit:
    """Robust homography mapping ``src`` (N,2) onto ``dst`` (N,2).

    ``weights`` are prior confidences in [0, 1]; ``threshold`` is the Huber scale in pixels.
    Raises :class:`DegenerateHomography` for fewer than four usable points, coincident or
    (nearly) collinear points, or any non-finite input.
    """
    src = np.asarray(src, float).reshape(-1, 2)
    dst = np.asarray(dst, float).reshape(-1, 2)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, float).reshape(-1)
    good = np.isfinite(src).all(1) & np.isfinite(dst).all(1) & np.isfinite(w) & (w > 0)
    src, dst, w = src[good], dst[good], w[good]
    if len(src) < 4:
        raise DegenerateHomography(f"{len(src)} usable points, need at least 4")
    inl = np.ones(len(src), bool)
    if ransac and len(src) >= 8:
        import cv2

        H0, mask = cv2.findHomography(src.astype(np.float32), dst.astype(np.float32), cv2.RANSAC, 3.0 * threshold)
        if H0 is not None and mask is not None and mask.sum() >= 4:
            inl = mask.ravel().astype(bool)
    ww = w * inl
    system = _dlt_system(src, dst)
    H, cond = _dlt_solve(system, ww)
    for _ in range(iterations):
        e = np.linalg.norm(_apply(H, src) - dst, axis=1)
        e = np.where(np.isfinite(e), e, 1e9)
        huber = np.where(e <= threshold, 1.0, threshold / np.maximum(e, 1e-12))
        ww = w * huber * (e < 10 * threshold)
        if (ww > 0).sum() < 4:
            break
        H, cond = _dlt_solve(system, ww)
    e = np.linalg.norm(_apply(H, src) - dst, axis=1)
    inliers = np.zeros(len(good), bool)
    inliers[np.flatnonzero(good)] = e < 3 * threshold
    rms = float(np.sqrt(np.mean(e[e < 3 * threshold] ** 2))) if np.any(e < 3 * threshold) else float("inf")
    return HomographyFit(H, cond, inliers, rms)


def rotation_from_homography(H, K) -> np.ndarray:
    """Relative rotation (3x3, OpenCV camera axes: x right, y down, z forward) of a plane that
    was fronto-parallel in the first frame and is mapped by ``H`` (first frame -> current)."""
    H = np.asarray(H, float)
    K = np.asarray(K, float)
    M = np.linalg.inv(K) @ H @ K
    if not np.all(np.isfinite(M)):
        raise DegenerateHomography("non-finite homography")
    n1, n2 = np.linalg.norm(M[:, 0]), np.linalg.norm(M[:, 1])
    if n1 < 1e-12 or n2 < 1e-12:
        raise DegenerateHomography("homography collapses the plane")
    lam = 2.0 / (n1 + n2)
    if M[2, 2] * lam < 0:  # the plane must stay in front of the camera
        lam = -lam
    r1, r2 = M[:, 0] * lam, M[:, 1] * lam
    r3 = np.cross(r1, r2)
    U, _, Vt = np.linalg.svd(np.c_[r1, r2, r3])
    R = U @ Vt
    if np.linalg.det(R) < 0:
        R = U @ np.diag([1, 1, -1]) @ Vt
    return R


def quaternion_from_matrix(R) -> list[float]:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of a rotation matrix."""
    R = np.asarray(R, float)
    tr = np.trace(R)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q = q / np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    return [float(v) for v in q]


def rotation_angle_deg(Ra, Rb) -> float:
    """Angle in degrees of the rotation taking ``Rb`` to ``Ra``."""
    c = (np.trace(np.asarray(Ra) @ np.asarray(Rb).T) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
