# SPDX-License-Identifier: GPL-3.0-or-later
"""Textures: every view projected into the xatlas atlas, laid out as a strip of tiles.

For each atlas texel the hull surface point is found (rasterising the mesh in UV space), then
projected into each view with that view's calibration and sampled bilinearly; texels the hull
hides in that view (depth test against the hull's z-buffer) keep the colour the camera saw
there anyway (what is in front), and are counted in ``visible``. Empty texels are filled by
dilation (so bilinear sampling does not bleed background at chart borders).

Strip layout: tile ``k`` (view ``k`` in increasing angle order) at column ``k % cols`` and row
``k // cols`` counted from the top; the atlas uv of a point maps into tile ``k`` as
``U = (k % cols + u) / cols``, ``V = 1 - (k // cols + 1 - v) / rows`` (v up, as glTF/Blender
after the flip the image writers do).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .camera import project
from .raster import barycentric, triangle_ids


@dataclass
class Strip:
    image: np.ndarray  # (rows*S, cols*S, 3) uint8, or 4 with the silhouettes as alpha
    tile: int
    cols: int
    rows: int
    count: int
    visible: np.ndarray  # per view: fraction of texels the hull shows to that view

    def layout(self) -> dict:
        return {"tile": self.tile, "cols": self.cols, "rows": self.rows, "count": self.count}


def texel_points(vertices, faces, uv, size):
    """Texel rows, cols and the 3D point of each covered texel of a ``size`` atlas."""
    tri = np.stack([uv[:, 0] * size - 0.5, (1 - uv[:, 1]) * size - 0.5], axis=1)[faces]
    ids = triangle_ids(tri, None, (size, size))
    rr, cc, t, bc = barycentric(ids, tri)
    X = (vertices[faces[t]] * bc[:, :, None]).sum(1)
    return rr, cc, X


def zbuffer(vertices, faces, P, shape):
    uv, z = project(P, vertices)
    tri = uv[faces]
    ids = triangle_ids(tri, z[faces].mean(1), shape)
    rr, cc, t, bc = barycentric(ids, tri)
    zb = np.full(shape, np.inf)
    zb[rr, cc] = (z[faces[t]] * bc).sum(1)
    return zb


def sample(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples (M, 3) float of ``img`` at pixel coordinates ``uv`` (M, 2), clamped."""
    import cv2

    n = len(uv)
    width = 4096
    rows = max(-(-n // width), 1)
    m = np.zeros((rows * width, 2), np.float32)
    m[:n] = uv
    m = m.reshape(rows, width, 2)
    out = cv2.remap(img.astype(np.float32), m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, img.shape[2])[:n]


def fill_empty(tile: np.ndarray, mask: np.ndarray, iterations: int = 8) -> np.ndarray:
    import cv2

    img = tile.astype(np.float32)
    m = mask.astype(np.float32)
    k = np.ones((3, 3), np.float32)
    for _ in range(iterations):
        if m.all():
            break
        s = cv2.filter2D(img * m[..., None], -1, k, borderType=cv2.BORDER_CONSTANT)
        c = cv2.filter2D(m, -1, k, borderType=cv2.BORDER_CONSTANT)
        grow = (m == 0) & (c > 0)
        img[grow] = s[grow] / c[grow][:, None]
        m[grow] = 1
    return img


def project_views(vertices, faces, uv, images, Ps, size=256, silhouettes=None) -> Strip:
    """Every view projected into the atlas, a tile per view. ``silhouettes`` (one boolean
    mask per view): the strip gets them as alpha (sampled like the colour, so soft at the
    outline): the conservative hull reaches a little beyond the jewel, and there a tile would
    otherwise show the capture's backdrop."""
    n = len(images)
    cols = int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    rr, cc, X = texel_points(vertices, faces, uv, size)
    channels = 3 if silhouettes is None else 4
    strip = np.zeros((rows * size, cols * size, channels), np.uint8)
    visible = np.zeros(n)
    mask = np.zeros((size, size), bool)
    mask[rr, cc] = True
    for k, (img, P) in enumerate(zip(images, Ps)):
        if silhouettes is not None:
            img = np.concatenate([img, 255 * silhouettes[k][:, :, None].astype(np.uint8)], axis=2)
        pix, z = project(P, X)
        zb = zbuffer(vertices, faces, P, img.shape[:2])
        col = np.clip(np.round(pix[:, 0]).astype(int), 0, img.shape[1] - 1)
        row = np.clip(np.round(pix[:, 1]).astype(int), 0, img.shape[0] - 1)
        vis = z <= zb[row, col] + 0.02 * max(float(np.ptp(vertices)), 1e-6)
        visible[k] = vis.mean() if len(vis) else 0.0
        tile = np.zeros((size, size, channels), np.float32)
        tile[rr, cc] = sample(img, pix)
        tile = fill_empty(tile, mask)
        r0, c0 = (k // cols) * size, (k % cols) * size
        strip[r0 : r0 + size, c0 : c0 + size] = np.clip(tile + 0.5, 0, 255).astype(np.uint8)
    return Strip(strip, size, cols, rows, n, visible)


def tile_uv(uv: np.ndarray, k, layout: dict) -> np.ndarray:
    """Atlas uv (v up) into tile ``k`` of the strip (v up)."""
    cols, rows = layout["cols"], layout["rows"]
    k = np.asarray(k)
    U = ((k % cols) + uv[..., 0]) / cols
    V = 1 - ((k // cols) + 1 - uv[..., 1]) / rows
    return np.stack([U, V], axis=-1)


@dataclass
class CaptureStrip:
    """The captures themselves (not re-projected), cropped to the box every view's hull
    projection falls in, one tile per view (the :class:`Strip`'s order and grid), the
    silhouettes as alpha: what the runtime's projective lookups read."""

    image: np.ndarray  # (rows*th, cols*tw, 4) uint8
    crop: tuple[int, int, int, int]  # x0, y0, x1, y1 (capture pixels, end exclusive)
    tile: tuple[int, int]  # tw, th (strip pixels)
    cols: int
    rows: int
    count: int
    depth: np.ndarray | None = None  # (rows*th, cols*tw) uint8: the hull's depth, same tiles
    depth_range: tuple[float, float] = (0.0, 1.0)  # mm at 0 and 254; 255: no hull there
    tolerance: float = 0.0  # mm: a point this far behind the front still counts as seen

    def layout(self) -> dict:
        out = {
            "crop": [int(c) for c in self.crop],
            "tile": [int(t) for t in self.tile],
            "cols": self.cols,
            "rows": self.rows,
            "count": self.count,
        }
        if self.depth is not None:
            out["depth_range"] = [float(self.depth_range[0]), float(self.depth_range[1])]
            out["depth_tolerance"] = float(self.tolerance)
        return out


RING_CONTRAST = 40.0
"""Grey levels (largest channel) between a capture and the empty rig at which a pixel just
outside the silhouette counts as all jewel (its alpha below: the difference over this)."""


def capture_strip(
    images, silhouettes, Ps, vertices, faces=None, background=None, max_side: int = 4096, margin: int = 3, grow: int = 1
) -> CaptureStrip:
    """Tile ``k``: capture ``k`` inside the crop box (the union of the hull's projections into
    every view, grown by ``margin`` px, inside the image), scaled down only where the strip
    would be wider or taller than ``max_side`` px; alpha: the silhouette (255 inside). With the
    empty rig's ``background``, the ``grow`` px ring just outside the silhouette (the pixels the
    outline crosses, part jewel, part backdrop) gets a soft alpha, the pixel's difference from
    the empty rig over :data:`RING_CONTRAST`, and the colour unmixed from the backdrop
    (``B + (I - B) / alpha``), so that drawn over the capture's own backdrop it gives the
    capture's pixel back and over another one no fringe of the capture's backdrop. With ``faces``: also each
    view's hull depth buffer in the same tiles (``depth``: 0..254 over ``depth_range`` mm, 255
    where the hull is not), for the lookups' occlusion test (the tolerance of
    :func:`~.blending.warped_pair`: 2 % of the hull's largest extent)."""
    import cv2

    n = len(images)
    h, w = images[0].shape[:2]
    cols = int(math.ceil(math.sqrt(n)))
    rows = int(math.ceil(n / cols))
    lo, hi = np.array([np.inf, np.inf]), np.array([-np.inf, -np.inf])
    for P in Ps:
        uv, z = project(P, vertices)
        uv = uv[np.isfinite(uv).all(1) & (z > 0)]
        if len(uv):
            lo, hi = np.minimum(lo, uv.min(0)), np.maximum(hi, uv.max(0))
    if not np.isfinite(lo).all():
        lo, hi = np.array([0.0, 0.0]), np.array([w - 1.0, h - 1.0])
    x0, y0 = (max(int(np.floor(c)) - margin, 0) for c in lo)
    x1, y1 = min(int(np.ceil(hi[0])) + margin + 1, w), min(int(np.ceil(hi[1])) + margin + 1, h)
    cw, ch = max(x1 - x0, 1), max(y1 - y0, 1)
    scale = min(1.0, max_side / (cols * cw), max_side / (rows * ch))
    tw, th = max(int(cw * scale), 1), max(int(ch * scale), 1)
    out = np.zeros((rows * th, cols * tw, 4), np.uint8)
    for k, img in enumerate(images):
        sil = np.asarray(silhouettes[k], bool)
        rgb, a = img[..., :3].astype(np.float32), sil.astype(np.float32)
        if grow and background is not None:  # the outline's mixed pixels, unmixed (see above)
            ring = cv2.dilate(sil.astype(np.uint8), np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)).astype(bool) & ~sil
            B = background[..., :3].astype(np.float32)
            a[ring] = np.clip(np.abs(rgb - B).max(2)[ring] / RING_CONTRAST, 0.0, 1.0)
            m = ring & (a > 0)
            rgb[m] = np.clip(B[m] + (rgb[m] - B[m]) / a[m][:, None], 0, 255)
        tile = np.concatenate([rgb, 255 * a[:, :, None]], axis=2)[y0:y1, x0:x1]
        tile = np.clip(tile + 0.5, 0, 255).astype(np.uint8)
        if (tw, th) != (cw, ch):
            tile = cv2.resize(tile, (tw, th), interpolation=cv2.INTER_AREA)
        r0, c0 = (k // cols) * th, (k % cols) * tw
        out[r0 : r0 + th, c0 : c0 + tw] = tile
    strip = CaptureStrip(out, (x0, y0, x1, y1), (tw, th), cols, rows, n)
    if faces is None:
        return strip
    zbs = [zbuffer(vertices, faces, P, (h, w))[y0:y1, x0:x1] for P in Ps]
    finite = [z[np.isfinite(z)] for z in zbs]
    zs = np.concatenate(finite) if any(len(f) for f in finite) else np.array([0.0, 1.0])
    lo_z, hi_z = float(zs.min()), float(max(zs.max(), zs.min() + 1e-3))
    depth = np.full((rows * th, cols * tw), 255, np.uint8)
    for k, z in enumerate(zbs):
        q = np.where(np.isfinite(z), np.round(254 * (np.nan_to_num(z, posinf=hi_z) - lo_z) / (hi_z - lo_z)), 255)
        q = q.astype(np.uint8)
        if (tw, th) != (cw, ch):
            q = cv2.resize(q, (tw, th), interpolation=cv2.INTER_NEAREST)
        r0, c0 = (k // cols) * th, (k % cols) * tw
        depth[r0 : r0 + th, c0 : c0 + tw] = q
    strip.depth, strip.depth_range = depth, (lo_z, hi_z)
    strip.tolerance = 0.02 * max(float(np.ptp(vertices, axis=0).max()), 1e-6)
    return strip
