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
