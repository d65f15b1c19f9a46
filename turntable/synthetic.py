# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender-free synthetic turntable captures (for fast tests): a mesh shaded with a Lambert term
plus a sharp Phong highlight (light fixed to the camera, so highlights flash as the jewel turns)
in front of a smooth gradient background, rasterised with :mod:`.raster`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import capture as jcap
from .calibration import project, view_pose
from .raster import barycentric, triangle_ids


def background(w, h):
    y, x = np.mgrid[0:h, 0:w]
    bg = np.stack([0.55 + 0.1 * x / w, 0.6 + 0.05 * y / h, 0.7 + 0 * x], axis=2)
    return (bg * 255).astype(np.uint8)


def render(
    vertices, faces, K, camera, angle, size, base=(0.85, 0.7, 0.3), shininess=60.0, bg=None, specular=0.9, tilt=0.0
):
    w, h = size
    T = view_pose(camera, angle, tilt)
    P = K @ T[:3]
    uv, z = project(P, vertices)
    tri = uv[faces]
    ids = triangle_ids(tri, z[faces].mean(1), (h, w))
    img = (bg if bg is not None else background(w, h)).astype(np.float64) / 255
    rr, cc, t, _bc = barycentric(ids, tri)
    Xc = vertices @ T[:3, :3].T + T[:3, 3]
    a, b, c = Xc[faces[:, 0]], Xc[faces[:, 1]], Xc[faces[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    n = n[t]
    view = -(a[t] + b[t] + c[t]) / 3
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    n = np.where((n * view).sum(1, keepdims=True) < 0, -n, n)
    light = np.array([0.4, -0.5, -1.0])
    light /= np.linalg.norm(light)
    lam = np.clip((n * light).sum(1), 0, 1)
    hv = light + view
    hv /= np.linalg.norm(hv, axis=1, keepdims=True)
    spec = np.clip((n * hv).sum(1), 0, 1) ** shininess
    col = np.asarray(base)[None] * (0.25 + 0.75 * lam[:, None]) + specular * spec[:, None]
    img[rr, cc] = np.clip(col, 0, 1)
    return (img * 255 + 0.5).astype(np.uint8)


def default_camera(radius_mm: float, size: int, fill: float = 0.7):
    d = 8.0 * radius_mm
    f = fill * size / 2 * d / radius_mm
    K = np.array([[f, 0, size / 2 - 0.5], [0, f, size / 2 - 0.5], [0, 0, 1.0]])
    return K, {"distance": d, "elevation": 20.0, "offset": [0.0, 0.0], "roll": 0.0}


def write_capture(
    folder,
    vertices,
    faces,
    angles,
    size=96,
    heldout=(),
    camera=None,
    K=None,
    frames=None,
    manifest_extra=None,
    names=None,
    tilted=(),
):
    """A capture folder of the mesh (``frames`` overrides some views' images by index;
    ``tilted``: (angle, tilt) views of the second axis)."""
    folder = Path(folder)
    (folder / "views").mkdir(parents=True, exist_ok=True)
    radius = float(np.linalg.norm(vertices, axis=1).max())
    if camera is None or K is None:
        K0, cam0 = default_camera(radius, size)
        K = K if K is not None else K0
        camera = camera or cam0
    bg = background(size, size)
    jcap.write_image(folder / "background.png", bg)
    views = []
    for i, a in enumerate(angles):
        name = names[i] if names else f"views/view_{i:03d}.png"
        img = frames[i] if frames and i in frames else render(vertices, faces, K, camera, a, (size, size), bg=bg)
        jcap.write_image(folder / name, img)
        views.append({"file": name, "angle": float(a)})
    held = []
    for j, a in enumerate(heldout):
        name = f"heldout/held_{j:03d}.png"
        (folder / "heldout").mkdir(exist_ok=True)
        jcap.write_image(folder / name, render(vertices, faces, K, camera, a, (size, size), bg=bg))
        held.append({"file": name, "angle": float(a)})
    tilt_views = []
    for j, (a, tilt) in enumerate(tilted):
        name = f"tilted/tilted_{j:03d}.png"
        (folder / "tilted").mkdir(exist_ok=True)
        jcap.write_image(folder / name, render(vertices, faces, K, camera, a, (size, size), bg=bg, tilt=tilt))
        tilt_views.append({"file": name, "angle": float(a), "tilt": float(tilt)})
    np.savez(folder / "truth.npz", vertices=vertices, faces=faces)
    m = {
        "axis": [0, 0, 1],
        "views": views,
        "background": "background.png",
        "intrinsics": {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]},
        "camera": camera,
        "heldout": held,
        "truth": "truth.npz",
        **({"tilted": tilt_views} if tilt_views else {}),
        **(manifest_extra or {}),
    }
    jcap.write_manifest(folder, m)
    return folder


def gem_mesh():
    """A faceted gem-like solid (an octahedron on a squat box) of radius ~5 mm."""
    import trimesh

    box = trimesh.creation.box((6.0, 3.0, 6.0))
    oct_ = trimesh.creation.icosphere(subdivisions=0, radius=3.5)
    oct_.apply_translation([0, -2.0, 0])
    m = trimesh.util.concatenate([box, oct_])
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def plate_and_stone_mesh():
    """A plate facing -Y with a block standing on its front (a stone on a brooch): what lies
    in front of the plate beside the block no view of a single ring looks along."""
    import trimesh

    plate = trimesh.creation.box((7.0, 1.0, 7.0))
    block = trimesh.creation.box((2.5, 3.0, 2.5))
    block.apply_translation([0, -2.0, 0])
    m = trimesh.util.concatenate([plate, block])
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def wire_mesh(thickness=0.12):
    """A square plate with a thin wire loop standing on it (the wire is ~0.1 voxel thick)."""
    import trimesh

    plate = trimesh.creation.box((6.0, 1.0, 4.0))
    plate.apply_translation([0, 0, -2.0])
    wire = trimesh.creation.cylinder(radius=thickness / 2, height=5.0, sections=8)
    wire.apply_translation([2.0, 0, 2.5])
    m = trimesh.util.concatenate([plate, wire])
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def board_images(K, size, folder: Path, pattern=(7, 5), count=3, kind="chessboard"):
    """Chessboard (``pattern`` inner corners) or ChArUco (``pattern`` squares, DICT_4X4_50)
    photos, 4x the view size, through intrinsics ``K`` of the views."""
    import cv2

    S = 4
    Kb = np.array([[K[0, 0] * S, 0, (K[0, 2] + 0.5) * S - 0.5], [0, K[1, 1] * S, (K[1, 2] + 0.5) * S - 0.5], [0, 0, 1]])
    W = size * S
    cols, rows = pattern[0] + 1, pattern[1] + 1
    px = 40
    tex = np.full(((rows + 2) * px, (cols + 2) * px), 255, np.uint8)
    if kind == "charuco":
        cols, rows = pattern
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        board = cv2.aruco.CharucoBoard((cols, rows), 1.0, 0.7, dictionary)
        tex = board.generateImage(((cols + 2) * px, (rows + 2) * px), marginSize=px)
    else:
        for r in range(rows):
            for c in range(cols):
                if (r + c) % 2 == 0:
                    tex[(r + 1) * px : (r + 2) * px, (c + 1) * px : (c + 2) * px] = 0
    files = []
    sq = 1.0  # board units: one square
    board_w = (cols + 2) * sq
    for i in range(count):
        ax = math.radians([-20, 15, 5][i % 3])
        ay = math.radians([10, -18, 25][i % 3])
        Rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
        Ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
        R = Ry @ Rx
        f = Kb[0, 0]
        z = f * board_w / (0.75 * W)
        t = np.array([0, 0, z]) - R @ np.array([board_w / 2, (rows + 2) * sq / 2, 0])
        H = Kb @ np.column_stack([R[:, 0], R[:, 1], t]) @ np.diag([sq / px, sq / px, 1])
        img = cv2.warpPerspective(tex, H, (W, W), flags=cv2.INTER_AREA, borderValue=180)
        name = f"board/{kind}_{i:02d}.png"
        (folder / "board").mkdir(parents=True, exist_ok=True)
        jcap.write_image(folder / name, np.repeat(img[:, :, None], 3, axis=2))
        files.append(name)
    if kind == "charuco":
        return {
            "board": "charuco",
            "images": files,
            "squares": list(pattern),
            "square": 1.0,
            "marker": 0.7,
            "dictionary": "DICT_4X4_50",
        }
    return {"board": "chessboard", "images": files, "pattern": list(pattern), "square": 1.0}
