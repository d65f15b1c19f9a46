# SPDX-License-Identifier: GPL-3.0-or-later
"""What the cloth mesh (:mod:`.cloth`) and the anchor patch (:mod:`.local`) sample from a
frame and how they compare it with the first one: the blurred image with its gradients and its
saturated share, bilinear samples of it, the mask of an occluder among rejected pixels and the
normalised correlation of two samplings."""

from __future__ import annotations

import numpy as np

OCCLUDER_CORE = 6.0
"""Side (pixels) of the smallest square of rejected pixels taken as an occluder."""
OCCLUDER_MARGIN = 4.0
"""Pixels of the first frame within this distance (pixels) of an occluder's rejected pixels
are rejected too: its rim, where the image is a blend of both, would otherwise push the mesh
aside as the occluder moves."""
SATURATED = 250.0
"""Grey level at or above which a pixel is taken as a saturated highlight (clipped by the
camera's exposure)."""
CLIP_TOLERANCE = 1e-3
"""A sample is left out when the saturated share of what reaches it (through the blur and the
gradient stencil) differs by more than this between the first frame and the current one: a
highlight that saturates (or stops saturating) as the exposure drifts biases even a sample
it only touches; one saturated alike in both frames is consistent."""


def clipped_map(gray: np.ndarray, sigma: float) -> np.ndarray:
    """Share (float32) of saturated pixels (:data:`SATURATED`) that reach each pixel through
    its 3x3 gradient stencil and a blur of ``sigma``: 0 where nothing is saturated."""
    import cv2

    sat = np.asarray(gray) >= SATURATED
    out = np.zeros(sat.shape, np.float32)
    rows, cols = np.flatnonzero(sat.any(1)), np.flatnonzero(sat.any(0))
    if not len(rows):
        return out
    # only around the saturated pixels: beyond the blur's reach the share is 0 (OpenCV's
    # Gaussian kernel reaches round(4 sigma) pixels)
    reach = 2 + (int(round(4 * sigma)) if sigma > 0 else 0)
    y0, y1 = max(rows[0] - reach, 0), min(rows[-1] + reach + 1, sat.shape[0])
    x0, x1 = max(cols[0] - reach, 0), min(cols[-1] + reach + 1, sat.shape[1])
    m = cv2.blur(sat[y0:y1, x0:x1].astype(np.float32), (3, 3))
    out[y0:y1, x0:x1] = cv2.GaussianBlur(m, (0, 0), sigma) if sigma > 0 else m
    return out


def image_stack(gray: np.ndarray, sigma: float) -> np.ndarray:
    """The image blurred by ``sigma``, its x and y gradients and its saturated share
    (:func:`clipped_map`), as 4 float32 channels for one bilinear sampling."""
    import cv2

    raw = np.asarray(gray)
    f = raw.astype(np.float32)
    if sigma > 0:
        f = cv2.GaussianBlur(f, (0, 0), sigma)
    gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    return cv2.merge([f, gx, gy, clipped_map(raw, sigma)])


class StackCache:
    """:func:`image_stack` of regions of one frame, computed once: the refinements of a frame
    (each patch of a ladder, each motion blur tried) ask for the same region again. Another
    array empties it; :meth:`clear` for a frame decoded into the same array."""

    def __init__(self):
        self._frame = None
        self._stacks: dict = {}

    def clear(self):
        """Forget the frame (its array may be reused for the next one)."""
        self._frame, self._stacks = None, {}

    def get(self, gray: np.ndarray, roi, sigma: float) -> np.ndarray:
        """``image_stack(gray[y0:y1, x0:x1], sigma)`` for ``roi = (x0, y0, x1, y1)``."""
        if gray is not self._frame:
            self._frame, self._stacks = gray, {}
        key = (*roi, float(sigma))
        out = self._stacks.get(key)
        if out is None:
            x0, y0, x1, y1 = roi
            out = self._stacks[key] = image_stack(gray[y0:y1, x0:x1], sigma)
        return out


def mask_occluder(rho, rejected, grid, stride: float) -> np.ndarray:
    """Weights ``rho`` of template pixels on a regular ``grid`` (rows, columns; ``stride``
    pixels apart) with the surroundings of every solid group of ``rejected`` pixels (one that
    holds a square of :data:`OCCLUDER_CORE` pixels: the misfit along an edge is thin, an
    occluder is not) set to 0, out to :data:`OCCLUDER_MARGIN` pixels beyond it."""
    import cv2

    ny, nx = grid
    if ny * nx != len(rho) or ny < 2 or nx < 2 or not rejected.any():
        return rho
    k = int(min(max(2, round(OCCLUDER_CORE / stride)), ny, nx))
    core = cv2.erode(
        rejected.reshape(ny, nx).astype(np.uint8), np.ones((k, k), np.uint8), borderType=cv2.BORDER_REPLICATE
    )
    if not core.any():
        return rho
    reach = max(1, int(round(OCCLUDER_MARGIN / stride)))
    grown = cv2.dilate(core, np.ones((k + 2 * reach, k + 2 * reach), np.uint8))
    return np.where(grown.ravel() > 0, 0.0, rho)


def bilinear(img, P) -> np.ndarray:
    """Bilinear samples of ``img`` (H,W[,C]) at points ``P`` (N,2): (N,C) float32. A longer map
    is folded into 2D rows of 512 because OpenCV's remap limits each side to 32767."""
    import cv2

    n = len(P)
    if 0 < n <= 32767:  # one row of points: no padding, no folding
        m = np.asarray(P, np.float32).reshape(1, n, 2)
        out = cv2.remap(img, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return out.reshape(n, img.shape[2] if img.ndim == 3 else 1)
    cols = 512
    rows = max(1, -(-n // cols))
    m = np.zeros((rows * cols, 2), np.float32)
    m[:n] = P
    m = m.reshape(rows, cols, 2)
    out = cv2.remap(img, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    ch = img.shape[2] if img.ndim == 3 else 1
    return out.reshape(rows * cols, ch)[:n]


def tukey(r: np.ndarray, c: float, inside: np.ndarray) -> np.ndarray:
    """Tukey's biweight ``(1 - (r / c)^2)^2`` where ``inside`` (``|r| < c``), else 0."""
    u = r / c
    np.multiply(u, u, out=u)
    np.subtract(1.0, u, out=u)
    np.multiply(u, u, out=u)
    u[~inside] = 0.0
    return u


def normalized_correlation(a, b) -> float:
    """Normalised cross-correlation of two samplings of the same points (0 where either is
    flat)."""
    a = a - a.mean()
    b = b - b.mean()
    d = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / d) if d > 1e-9 else 0.0
