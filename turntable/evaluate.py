# SPDX-License-Identifier: GPL-3.0-or-later
"""Error measures against ground truth: PSNR/SSIM (full frame, jewel region, highlights),
volumetric IoU (manifold3d booleans) and Chamfer distance (mm), and the exact visual hull of a
true mesh from a capture's views (the bound of any silhouette method)."""

from __future__ import annotations

import numpy as np


def psnr(a, b, mask=None) -> float:
    d = (a.astype(np.float64) - b.astype(np.float64)) ** 2
    mse = d[mask].mean() if mask is not None else d.mean()
    return float("inf") if mse == 0 else float(10 * np.log10(255.0**2 / mse))


def ssim(a, b) -> float:
    from skimage.metrics import structural_similarity

    return float(structural_similarity(a, b, channel_axis=2, data_range=255))


def highlight_mask(img, background, q=0.9):
    """Bright pixels of the jewel (grey above its ``q`` quantile and different from background)."""
    g = img.astype(np.float64) @ [0.2126, 0.7152, 0.0722]
    fg = np.abs(img.astype(np.float64) - background).max(axis=2) > 20
    if not fg.any():
        return fg
    return fg & (g >= np.quantile(g[fg], q))


def _manifold(v, f, which=1):
    """A mesh as a manifold3d solid: vertices repeated along open edges (a UV atlas' seams)
    welded (``Mesh.merge``, open edges only: marching cubes' near-degenerate triangles on
    closed surfaces stay as they are; merging every coincident vertex made them non-manifold),
    its connected parts united (a truth mesh may be a union of overlapping closed parts). A
    mesh that is not closed, or encloses no volume, raises ValueError naming it (an IoU of 0
    would be read as a result)."""
    import manifold3d as m3

    mesh = m3.Mesh(vert_properties=np.asarray(v, np.float32), tri_verts=np.asarray(f, np.uint32))
    mesh.merge()
    solid = m3.Manifold(mesh)
    if solid.status() != m3.Error.NoError:
        raise ValueError(f"iou: mesh {which} is not a closed manifold ({solid.status().name})")
    parts = [p for p in solid.decompose() if p.volume() > 0]
    if not parts:
        raise ValueError(f"iou: mesh {which} encloses no volume")
    out = parts[0]
    for p in parts[1:]:
        out = out + p
    return out


def iou(v1, f1, v2, f2) -> float:
    """Volume IoU of two closed meshes (each may be a union of closed parts), see
    :func:`_manifold`."""
    a, b = _manifold(v1, f1, 1), _manifold(v2, f2, 2)
    inter = (a ^ b).volume()
    uni = (a + b).volume()
    return float(inter / uni)


def chamfer(v1, f1, v2, f2, n=20000, seed=0) -> float:
    import trimesh
    from scipy.spatial import cKDTree

    p = trimesh.sample.sample_surface(trimesh.Trimesh(v1, f1, process=False), n, seed=seed)[0]
    q = trimesh.sample.sample_surface(trimesh.Trimesh(v2, f2, process=False), n, seed=seed)[0]
    return float((cKDTree(q).query(p)[0].mean() + cKDTree(p).query(q)[0].mean()) / 2)


def exact_visual_hull(K, camera, angles, size, vertices, faces, scale=4, resolution=160):
    """The visual hull of a true mesh from these views: its silhouettes rasterised at ``scale``
    times the pixels (``size`` = (w, h)) through the true rig, carved at ``resolution`` by the
    sub-pixel field without guard; (vertices, faces). IoU with it measures what the pipeline
    (segmentation, calibration, carving, meshing) loses; IoU of it with the true mesh is what
    no reconstruction from silhouettes can exceed (concavities, parts never seen edge-on)."""
    return exact_visual_hull_of_rigs(K, [(camera, angles)], size, vertices, faces, scale, resolution)


def exact_visual_hull_of_rigs(K, rigs, size, vertices, faces, scale=4, resolution=160):
    """:func:`exact_visual_hull` from several rigs at once, ``rigs`` = [(camera, angles)] or
    [(camera, angles, tilt)]: e.g. the rings of a second rotation axis (the jewel tilted)."""
    from . import hull
    from .calibration import projections, scaled_intrinsics
    from .raster import mesh_mask

    K = scaled_intrinsics(K, scale)
    w, h = size
    Ps = [
        P
        for camera, angles, *tilt in rigs
        for P in projections(K, camera, angles, [tilt[0] if tilt else 0.0] * len(angles))
    ]
    sils = [mesh_mask(vertices, faces, P, (h * scale, w * scale)) for P in Ps]
    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    vol = {"center": ((lo + hi) / 2).tolist(), "size": (hi - lo + 0.1 * (hi - lo).max()).tolist()}
    g, field, level = hull.carve_subpixel(sils, Ps, vol, resolution, guard_px=0.0, outline_px=0.5)
    return hull.marching(g, level, field)
