# SPDX-License-Identifier: GPL-3.0-or-later
"""The turntable camera: the rig's pose for each view angle and the projections through it
(OpenCV camera axes, x right, y down, z forward; millimetres). See :mod:`.calibration` for how
the rig and the intrinsics are found."""

from __future__ import annotations

import math

import numpy as np


def rz(deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rig_pose(camera: dict) -> np.ndarray:
    """4x4 world(jewel at angle 0)->camera matrix of the fixed camera."""
    d = float(camera["distance"])
    e = math.radians(float(camera.get("elevation", 0.0)))
    C = d * np.array([0.0, -math.cos(e), math.sin(e)])
    fwd = -C / np.linalg.norm(C)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])
    r = math.radians(float(camera.get("roll", 0.0)))
    Rr = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    R = Rr @ R
    o = np.array(list(camera.get("offset", [0.0, 0.0])) + [0.0], dtype=float)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ C + o
    return T


def view_pose(camera: dict, angle: float, tilt: float = 0.0) -> np.ndarray:
    """4x4 jewel->camera matrix of the view at turntable ``angle`` (degrees), the jewel first
    tilted by ``tilt`` degrees about X (the second axis; 0 for the turntable's own ring)."""
    T = np.eye(4)
    T[:3, :3] = rz(angle)
    if tilt:
        t = math.radians(tilt)
        T[:3, :3] = T[:3, :3] @ np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])
    return rig_pose(camera) @ T


def scaled_intrinsics(K: np.ndarray, scale: float) -> np.ndarray:
    """``K`` of the same camera with ``scale`` times the pixels along each side (pixel centres
    at integers: the principal point moves by ``(scale - 1) / 2``)."""
    K = np.array(K, float)
    K[:2] *= scale
    K[:2, 2] += (scale - 1) / 2
    return K


def projections(K: np.ndarray, camera: dict, angles, tilts=None) -> np.ndarray:
    """(N, 3, 4) projection matrices (``tilts``: one per angle, see :func:`view_pose`)."""
    tilts = np.zeros(len(angles)) if tilts is None else tilts
    return np.stack([K @ view_pose(camera, a, t)[:3] for a, t in zip(angles, tilts)])


def project(P: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (M, 2) and depths (M,) of points X (M, 3) by a 3x4 P."""
    h = X @ P[:, :3].T + P[:, 3]
    z = h[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = h[:, :2] / z[:, None]
    return uv, z
