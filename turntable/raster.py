# SPDX-License-Identifier: GPL-3.0-or-later
"""A small numpy/OpenCV triangle rasteriser (painter's order, 1/16 px sub-pixel precision):
triangle ids per pixel, barycentric coordinates. Used for hull silhouettes, texel positions
in the atlas and the numpy novel-view renderer."""

from __future__ import annotations

import numpy as np


def triangle_ids(tri2d: np.ndarray, depth: np.ndarray | None, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int32 image of triangle ids (-1 none); ``tri2d`` (F, 3, 2) pixel coordinates
    (pixel centres at integers), ``depth`` (F,) (drawn far to near) or None."""
    import cv2

    h, w = shape
    out = np.full((h, w), -1, np.int32)
    F = len(tri2d)
    if F == 0:
        return out
    ok = np.isfinite(tri2d).all(axis=(1, 2))
    if depth is not None:
        ok &= np.isfinite(depth) & (depth > 0)
    order = np.nonzero(ok)[0]
    if depth is not None:
        order = order[np.argsort(-depth[order], kind="stable")]
    pts = np.round(tri2d[order] * 16).astype(np.int64)
    lim = 1 << 26
    pts = np.clip(pts, -lim, lim).astype(np.int32)
    for k, p in zip(order, pts):
        cv2.fillPoly(out, [p], int(k), lineType=cv2.LINE_8, shift=4)
    return out


def barycentric(ids: np.ndarray, tri2d: np.ndarray):
    """Pixel rows/cols covered, their triangle ids and barycentric weights (M, 3), clipped."""
    rr, cc = np.nonzero(ids >= 0)
    t = ids[rr, cc]
    a, b, c = tri2d[t, 0], tri2d[t, 1], tri2d[t, 2]
    p = np.stack([cc, rr], axis=1).astype(np.float64)
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) < 1e-12, 1e-12, den)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    bc = np.clip(np.stack([1 - v - w, v, w], axis=1), 0, 1)
    bc /= np.maximum(bc.sum(1, keepdims=True), 1e-12)
    return rr, cc, t, bc


def mesh_mask(vertices, faces, P, shape) -> np.ndarray:
    """Silhouette of a mesh through a 3x4 projection."""
    from .camera import project

    uv, z = project(P, vertices)
    tri = uv[faces]
    ids = triangle_ids(tri, None if z.min() > 0 else z[faces].mean(1), shape)
    return ids >= 0
