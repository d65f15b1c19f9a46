# SPDX-License-Identifier: GPL-3.0-or-later
"""Silhouettes by segmentation against the known background image.

Method (per pixel, images as float RGB in [0, 1], ``I`` the view, ``B`` the empty background):

1. **Difference**: ``d = max_c |I_c - B_c|``; a pixel is a candidate when ``d > threshold``.
2. **Shadows** (the jewel's shadow on the backdrop): a candidate is background again when it is
   darker than the background by a bounded factor, ``shadow_min <= L_I / L_B < 1 - 1e-3``
   (L = mean of the channels), with nearly the same chromaticity,
   ``|I / sum(I) - B / sum(B)|_inf < shadow_chroma`` and ``d < shadow_max_diff``.
3. **Highlights**: a pixel brighter than ``highlight`` in every channel, or brighter than the
   background by ``highlight_ratio``, is foreground whatever its colour (specular flashes that
   happen to match a white backdrop).
4. **Cleanup**: morphological opening (``open_px``) removes noise, closing (``close_px``) joins
   glints, holes up to ``max_hole_px`` pixels are filled (a ring's hole stays open), components
   below ``min_area`` pixels are dropped.

:func:`check_views` flags frames that segment badly (empty, or an area far from the views
around them - e.g. a fully specular frame): the pipeline leaves them out of the carving
(saying so) rather than letting them erase the hull.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class SegmentParams:
    threshold: float = 0.08
    shadow_min: float = 0.35
    shadow_chroma: float = 0.04
    shadow_max_diff: float = 0.45
    highlight: float = 0.97
    highlight_ratio: float = 1.6
    open_px: int = 0  # an opening erases 1-2 px wires in one view, and carving then everywhere
    close_px: int = 1
    max_hole_px: int = 12
    min_area: int = 6


def segment(img: np.ndarray, background: np.ndarray, p: SegmentParams | None = None) -> np.ndarray:
    """Boolean foreground mask (H, W)."""
    import cv2
    from scipy import ndimage

    p = p or SegmentParams()
    I = img.astype(np.float32) / 255.0
    B = background.astype(np.float32) / 255.0
    d = np.abs(I - B).max(axis=2)
    cand = d > p.threshold
    LI, LB = I.mean(axis=2), B.mean(axis=2) + 1e-4
    ratio = LI / LB
    chroma = np.abs(I / (I.sum(axis=2, keepdims=True) + 1e-4) - B / (B.sum(axis=2, keepdims=True) + 1e-4)).max(axis=2)
    shadow = (ratio >= p.shadow_min) & (ratio < 1 - 1e-3) & (chroma < p.shadow_chroma) & (d < p.shadow_max_diff)
    high = (I.min(axis=2) > p.highlight) & (B.min(axis=2) < p.highlight) | (ratio > p.highlight_ratio)
    fg = (cand & ~shadow) | high
    fg = fg.astype(np.uint8)
    if p.open_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * p.open_px + 1,) * 2)
        fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, k)
    if p.close_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * p.close_px + 1,) * 2)
        padded = cv2.copyMakeBorder(fg, p.close_px, p.close_px, p.close_px, p.close_px, cv2.BORDER_REPLICATE)
        fg = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, k)[p.close_px : -p.close_px, p.close_px : -p.close_px]
    fg = fg.astype(bool)
    if p.max_hole_px > 0:
        holes, n = ndimage.label(~fg)
        if n:
            sizes = ndimage.sum(np.ones_like(holes), holes, index=np.arange(1, n + 1))
            border = np.unique(np.concatenate([holes[0], holes[-1], holes[:, 0], holes[:, -1]]))
            small = np.zeros(n + 1, bool)
            small[1:] = sizes <= p.max_hole_px
            small[border] = False
            fg |= small[holes]
    if p.min_area > 0:
        lab, n = ndimage.label(fg)
        if n:
            sizes = ndimage.sum(np.ones_like(lab), lab, index=np.arange(1, n + 1))
            keep = np.zeros(n + 1, bool)
            keep[1:] = sizes >= p.min_area
            fg = keep[lab]
    return fg


def segment_all(images, background, p: SegmentParams | None = None) -> list[np.ndarray]:
    return [segment(im, background, p) for im in images]


def touches_border(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def check_views(masks, low=0.35, high=2.5, window=3) -> list[str | None]:
    """Per view None (good) or the reason it segments badly: empty, or an area below ``low`` or
    above ``high`` times the median area of the ``window`` views on each side."""
    areas = np.array([m.sum() for m in masks], float)
    out: list[str | None] = []
    for i, a in enumerate(areas):
        if a == 0:
            out.append("empty silhouette")
            continue
        nb = np.concatenate([areas[max(0, i - window) : i], areas[i + 1 : i + 1 + window]])
        nb = nb[nb > 0]
        if nb.size >= 2:
            med = float(np.median(nb))
            if a < low * med or a > high * med:
                out.append(f"area {int(a)} px against {int(med)} px around it")
                continue
        if m_full := (a > 0.9 * masks[i].size):
            out.append("the whole frame segments as jewel" if m_full else None)
            continue
        out.append(None)
    return out
