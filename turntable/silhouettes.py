# SPDX-License-Identifier: GPL-3.0-or-later
"""Silhouettes by segmentation against the known background image.

Method (per pixel, images as float RGB in [0, 1], ``I`` the view, ``B`` the empty background):

1. **Difference**: ``d = max_c |I_c - B_c|``; a pixel is a candidate when ``d > threshold``.
2. **Shadows** (the jewel's shadow on the backdrop): a candidate is background again when it is
   darker than the background by a bounded factor, ``shadow_min <= L_I / L_B < 1 - 1e-3``
   (L = mean of the channels), with nearly the same chromaticity,
   ``|I / sum(I) - B / sum(B)|_inf < shadow_chroma`` and ``d < shadow_max_diff``, and smooth:
   the local (3x3, over the shadow-like pixels) standard deviation of ``L_I / L_B`` below
   ``shadow_texture`` (a stone that
   darkens the backdrop seen through it keeps its colour too, but its facets cut it up).
3. **Highlights**: a pixel brighter than ``highlight`` in every channel, or brighter than the
   background by ``highlight_ratio``, is foreground whatever its colour (specular flashes that
   happen to match a white backdrop).
4. **Cleanup** (:func:`_cleanup`): morphological opening (``open_px``) removes noise, closing (``close_px``) joins
   glints, holes up to ``max_hole_px`` pixels are filled (a ring's hole stays open), components
   below ``min_area`` pixels are dropped.

**Transparent stones**: the backdrop seen through a stone looks like the backdrop. With a second
known backdrop per view (:func:`segment_matted`) the opacity from the two (triangulation
matting) marks it as jewel; with one backdrop :func:`fill_see_through` fills the holes inside
the outline that do not look like the open backdrop (a stone darkened with the backdrop's
colour kept, which the shadow rule took for a shadow; a ring's hole stays open), and says which
views were uncertain (holes near the backdrop's colour: a clear stone cannot be told from a
hole with one backdrop).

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
    shadow_texture: float = 0.03  # local std (3x3) of the brightness ratio above which it is no shadow
    highlight: float = 0.97
    highlight_ratio: float = 1.6
    open_px: int = 0  # an opening erases 1-2 px wires in one view, and carving then everywhere
    close_px: int = 1
    max_hole_px: int = 12
    min_area: int = 6
    alpha: float = 0.1  # two backdrops: opacity above which a pixel is jewel
    see_through: float = 0.5  # one backdrop: a hole this far (x threshold) from the backdrop is a stone


def _candidates(I: np.ndarray, B: np.ndarray, p: SegmentParams, shadows: bool = False) -> np.ndarray:
    """Steps 1-3 on float images in [0, 1]: the raw foreground before the cleanup (``shadows``:
    the pixels that differ from the background but were taken for a shadow instead)."""
    d = np.abs(I - B).max(axis=2)
    cand = d > p.threshold
    LI, LB = I.mean(axis=2), B.mean(axis=2) + 1e-4
    ratio = LI / LB
    chroma = np.abs(I / (I.sum(axis=2, keepdims=True) + 1e-4) - B / (B.sum(axis=2, keepdims=True) + 1e-4)).max(axis=2)
    shadow = (ratio >= p.shadow_min) & (ratio < 1 - 1e-3) & (chroma < p.shadow_chroma) & (d < p.shadow_max_diff)
    if p.shadow_texture > 0 and shadow.any():  # a shadow is smooth; a stone darkening the backdrop is facetted
        import cv2

        # over the shadow-like pixels of the window only (a shadow's own edge is no texture)
        w = (shadow & cand).astype(np.float32)
        n = np.maximum(cv2.blur(w, (3, 3)), 1e-6)
        mu = cv2.blur(ratio * w, (3, 3)) / n
        sd = np.sqrt(np.maximum(cv2.blur(ratio * ratio * w, (3, 3)) / n - mu * mu, 0.0))
        shadow &= sd < p.shadow_texture
    high = (I.min(axis=2) > p.highlight) & (B.min(axis=2) < p.highlight) | (ratio > p.highlight_ratio)
    if shadows:
        return cand & shadow & ~high
    return (cand & ~shadow) | high


def _holes(fg: np.ndarray):
    """The holes of a mask: (labels of ~fg, count, sizes, the labels touching the border)."""
    from scipy import ndimage

    holes, n = ndimage.label(~fg)
    sizes = ndimage.sum(np.ones_like(holes), holes, index=np.arange(1, n + 1)) if n else np.zeros(0)
    border = np.unique(np.concatenate([holes[0], holes[-1], holes[:, 0], holes[:, -1]]))
    return holes, n, sizes, border


def _cleanup(fg: np.ndarray, p: SegmentParams) -> np.ndarray:
    """Step 4: opening, closing, small holes filled, small components dropped."""
    import cv2
    from scipy import ndimage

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
        holes, n, sizes, border = _holes(fg)
        if n:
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


def segment(img: np.ndarray, background: np.ndarray, p: SegmentParams | None = None) -> np.ndarray:
    """Boolean foreground mask (H, W)."""
    p = p or SegmentParams()
    I = img.astype(np.float32) / 255.0
    B = background.astype(np.float32) / 255.0
    return _cleanup(_candidates(I, B, p), p)


def _linear(img: np.ndarray) -> np.ndarray:
    """sRGB uint8 -> linear light in [0, 1] (compositing is linear in light, not in code values)."""
    c = img.astype(np.float32) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def matte(img: np.ndarray, background: np.ndarray, img2: np.ndarray, background2: np.ndarray) -> np.ndarray:
    """Opacity per pixel from the same view in front of two known backdrops (triangulation
    matting, Smith and Blinn 1996): with ``I_k = F + (1 - alpha) B_k``,
    ``alpha = 1 - (I_1 - I_2) . (B_1 - B_2) / |B_1 - B_2|^2`` (least squares over the
    channels, linear light). A pixel whose backdrops do not differ has opacity 0."""
    I1, I2, B1, B2 = (_linear(x) for x in (img, img2, background, background2))
    dB = B1 - B2
    den = (dB * dB).sum(axis=2)
    alpha = 1.0 - ((I1 - I2) * dB).sum(axis=2) / np.maximum(den, 1e-6)
    return np.where(den > 1e-4, np.clip(alpha, 0.0, 1.0), 0.0)


def segment_matted(img, background, img2, background2, p: SegmentParams | None = None) -> np.ndarray:
    """Boolean foreground mask from a view in front of two backdrops: jewel where either image
    differs from its backdrop (steps 1-3) or where the opacity of :func:`matte` exceeds
    ``p.alpha`` (the backdrop seen through a stone is changed by it: its opacity is above 0
    even where one backdrop's colour happens to come through unchanged)."""
    p = p or SegmentParams()
    fg = _candidates(img.astype(np.float32) / 255.0, background.astype(np.float32) / 255.0, p)
    fg |= _candidates(img2.astype(np.float32) / 255.0, background2.astype(np.float32) / 255.0, p)
    fg |= matte(img, background, img2, background2) > p.alpha
    return _cleanup(fg, p)


def segment_all(images, background, p: SegmentParams | None = None) -> list[np.ndarray]:
    return [segment(im, background, p) for im in images]


def fill_see_through(mask: np.ndarray, img: np.ndarray, background: np.ndarray, p: SegmentParams | None = None):
    """Holes of a one-backdrop silhouette where the backdrop shows through a stone, filled.

    A hole (background pixels enclosed by the jewel's outline, not touching the image border)
    is either the backdrop seen past the jewel (a ring's or a bail's hole: it must stay open)
    or a stone that the rules above called background: the backdrop through it, darkened
    with its colour kept (taken for a shadow, which cannot lie inside the jewel's outline), or
    nearly unchanged. The cue per hole is how far its pixels are from the background image,
    against the open backdrop's own noise (outside the outline, 2 px from the jewel): a hole
    whose mean difference is above ``p.see_through`` times the segmentation threshold is
    filled; one between the noise and that (or with the open backdrop's colour but cut by
    edges, as a facetted stone is) is left as it is and its view reported as uncertain.
    In a view with such a hole (the backdrop seen through the jewel somewhere), also what the
    shadow rule took inside the convex outline, and what differs from the background by more
    than three times the open backdrop's noise (at least half the threshold) inside it or one
    pixel out from the outline (a pale stone's faint rim). Returns (mask, added pixels,
    uncertain)."""
    from scipy import ndimage

    p = p or SegmentParams()
    holes, n, sizes, border = _holes(mask)
    inner = np.ones(n + 1, bool)
    inner[0] = False
    inner[border] = False
    if not inner[1:].any():  # no backdrop seen through the jewel anywhere: nothing to keep
        return mask, 0, False
    I = img.astype(np.float32) / 255.0
    B = background.astype(np.float32) / 255.0
    d = np.abs(I - B).max(axis=2)
    g = np.hypot(*np.gradient(I.mean(axis=2)))
    outside = ~ndimage.binary_dilation(mask | inner[holes], iterations=2)
    if outside.sum() < 50:
        return mask, 0, False
    d_noise, g_open = float(np.quantile(d[outside], 0.9)), float(np.quantile(g[outside], 0.99))
    idx = np.arange(1, n + 1)
    # edges: in the hole's own pixels, 2 px from the jewel around it (the jewel's edge is no cue)
    core = np.where(ndimage.binary_dilation(mask, iterations=2), 0, holes)
    colour = np.zeros(n + 1)
    colour[1:] = ndimage.mean(d, holes, idx)
    edges = np.zeros(n + 1)
    with np.errstate(invalid="ignore", divide="ignore"):  # a hole that is all edge: no cue
        edges[1:] = np.nan_to_num(ndimage.mean((g > g_open).astype(float), core, idx))
    fill = inner & (colour > p.see_through * p.threshold)
    unsure = inner & ~fill & ((colour > 2 * d_noise + 1 / 255) | (edges > 0.5))
    out = mask | fill[holes]
    # inside the outline (the convex hull of the silhouette), what the shadow rule took (a
    # stone darkening the backdrop; a shadow cast there is kept too: the hull stays
    # conservative) and what differs from the background by well more than the open
    # backdrop's noise though less than the threshold (a pale stone at the jewel's edge)
    low = max(0.5 * p.threshold, 3.0 * float(np.quantile(d[outside], 0.999)))
    extra = (_candidates(I, B, p, shadows=True) | (d > low)) & ~out
    if extra.any():
        import cv2

        pts = cv2.findNonZero(out.astype(np.uint8))
        if pts is not None and len(pts) >= 3:
            env = np.zeros(mask.shape, np.uint8)
            cv2.fillConvexPoly(env, cv2.convexHull(pts), 1)
            out = out | (extra & env.astype(bool))
        # and at the outline itself, one pixel out: its faint edge (a pale stone's rim)
        out = out | (extra & ndimage.binary_dilation(out))
    return out, int(out.sum() - mask.sum()), bool(unsure.any())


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
