# SPDX-License-Identifier: GPL-3.0-or-later
"""Camera calibration for a turntable.

* **Intrinsics** from photos of a chessboard (``cv2.findChessboardCorners``) or a ChArUco board
  (``cv2.aruco.CharucoDetector``) with ``cv2.calibrateCamera`` (no distortion model: zero
  tangential, k1..k3 estimated but only K is used), or given in the manifest. Board photos of
  another size than the views (e.g. full-resolution photos, downscaled views) scale K.
* **Extrinsics** from the known angles: the camera is fixed, the jewel turns by ``a`` about the
  Z axis of the jewel frame, so view ``a`` has ``x_cam = R_c (Rz(a) X - C) + o`` with the rig
  ``(distance, elevation, offset, roll)``: camera centre ``C = d (0, -cos e, sin e)``, looking at
  the origin, ``o`` a small camera-frame offset of the axis, ``roll`` about the optical axis.
  OpenCV camera axes (x right, y down, z forward); millimetres.
* **Refinement**: the rig parameters (elevation, offset x/y, roll, distance) minimise the mismatch
  between the silhouettes of the carved hull and the real ones (|projection XOR silhouette| /
  silhouette area), Nelder-Mead on a tight carving of 12 views at 64 voxels - P. Eisert, ICIP 2004,
  in spirit. Only elevation and the horizontal axis offset are free by default (vertical
  offset, roll and distance are nearly degenerate with them at these sizes: measured, a free
  vertical offset drifts by 1.7 mm); a result is kept only when it lowers the mismatch by 20 %
(``min_gain``: on the Cycles brooch with its exact rig the search finds spurious gains of
10-13 % - segmentation takes in partly covered edge pixels, the centre-test hull is
blocky - and moved the elevation from 20 to 14 degrees and the axis by 0.3 mm, costing 0.04
IoU; a rig 3 degrees and 0.5 mm off gains 30 %),
and a parameter whose own change lowers it by less than 1 % (``flat``) keeps its given value:
measured, for a compact jewel seen from 20 degrees the mismatch is flat in the elevation
(0.0732 at the true value, 0.0716..0.0733 over -2..+6 degrees), and an unconstrained search
drifts 5 degrees along that valley.
"""

from __future__ import annotations

import numpy as np

from ..domain.errors import JewelError
from .camera import project, projections, rig_pose, rz, scaled_intrinsics, view_pose

__all__ = ["project", "projections", "rig_pose", "rz", "scaled_intrinsics", "view_pose"]


# --- intrinsics ---------------------------------------------------------------------------
def _gray(img):
    import cv2

    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img


def board_points(spec: dict) -> tuple[int, int, float]:
    cols, rows = (int(v) for v in spec.get("pattern", (0, 0)))
    if cols < 3 or rows < 3:
        raise JewelError("calibration.pattern", spec.get("pattern"), "[cols, rows] of at least 3 inner corners")
    return cols, rows, float(spec.get("square", 1.0))


def intrinsics_from_board(
    images: list[np.ndarray], spec: dict, view_size: tuple[int, int], files: list[str] | None = None
) -> tuple[np.ndarray, float]:
    """K (for images of ``view_size`` = (w, h)) and the RMS reprojection error in pixels."""
    import cv2

    files = files or [f"board image {i}" for i in range(len(images))]
    kind = spec.get("board", "chessboard")
    obj_pts, img_pts = [], []
    if kind == "chessboard":
        cols, rows, sq = board_points(spec)
        grid = np.zeros((cols * rows, 3), np.float32)
        grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * sq
        for img, name in zip(images, files):
            g = _gray(img)
            ok, corners = cv2.findChessboardCorners(
                g, (cols, rows), cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
            )
            if not ok:
                raise JewelError(
                    "calibration.images", name, f"a photo showing the {cols}x{rows} " "chessboard corners", name
                )
            corners = cv2.cornerSubPix(
                g, corners, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
            )
            obj_pts.append(grid)
            img_pts.append(corners)
    elif kind == "charuco":
        aruco = cv2.aruco
        cols, rows = (int(v) for v in spec.get("squares", spec.get("pattern", (0, 0))))
        dictionary = aruco.getPredefinedDictionary(getattr(aruco, spec.get("dictionary", "DICT_4X4_50")))
        board = aruco.CharucoBoard(
            (cols, rows), float(spec.get("square", 1.0)), float(spec.get("marker", 0.7)), dictionary
        )
        detector = aruco.CharucoDetector(board)
        for img, name in zip(images, files):
            ch_corners, ch_ids, _, _ = detector.detectBoard(_gray(img))
            if ch_ids is None or len(ch_ids) < 6:
                raise JewelError("calibration.images", name, "a photo showing at least 6 ChArUco corners", name)
            op, ip = board.matchImagePoints(ch_corners, ch_ids)
            obj_pts.append(op.astype(np.float32))
            img_pts.append(ip.astype(np.float32))
    else:
        raise JewelError("calibration.board", kind, '"chessboard" or "charuco"')
    h, w = _gray(images[0]).shape[:2]
    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    if len(images) < 3:
        flags |= cv2.CALIB_FIX_PRINCIPAL_POINT | cv2.CALIB_FIX_ASPECT_RATIO
    K0 = np.array([[1.2 * max(w, h), 0, (w - 1) / 2], [0, 1.2 * max(w, h), (h - 1) / 2], [0, 0, 1]])
    rms, K, _dist, _r, _t = cv2.calibrateCamera(
        obj_pts, img_pts, (w, h), K0, None, flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS
    )
    sx, sy = view_size[0] / w, view_size[1] / h
    S = np.array([[sx, 0, 0.5 * sx - 0.5], [0, sy, 0.5 * sy - 0.5], [0, 0, 1]])
    return S @ K, float(rms)


def intrinsics(cap) -> tuple[np.ndarray, str]:
    """K of a capture: given, or calibrated from its board photos."""
    from . import capture as jcap

    if cap.K is not None:
        return cap.K, "given"
    spec = cap.calibration
    files = [str(cap.folder / f) for f in spec.get("images", [])]
    if not files:
        raise JewelError("calibration.images", [], "board photos", str(cap.folder / jcap.MANIFEST))
    imgs = [
        jcap.read_image(cap.folder / f, f"calibration.images[{i}]", str(cap.folder / jcap.MANIFEST))
        for i, f in enumerate(spec["images"])
    ]
    K, rms = intrinsics_from_board(imgs, spec, cap.size, files)
    return K, f"{spec.get('board', 'chessboard')} ({len(imgs)} photos, rms {rms:.3f} px)"


# --- refinement ---------------------------------------------------------------------------
def silhouette_mismatch(sils, K, camera, angles, volume, resolution=64) -> float:
    """Mean over views of |projected hull XOR silhouette| / silhouette area, with the tight
    (centre-test) carving: a conservative hull would hide pose errors below a voxel."""
    from . import hull as jhull

    grid = jhull.carve(sils, projections(K, camera, angles), volume, resolution, conservative=False)
    if not grid.occupancy.any():
        return 2.0
    masks = jhull.project_occupancy(grid, projections(K, camera, angles), sils[0].shape)
    total = 0.0
    for s, m in zip(sils, masks):
        a = max(int(s.sum()), 1)
        total += (np.count_nonzero(s & ~m) + np.count_nonzero(m & ~s)) / a
    return total / len(sils)


PARAMS = ("elevation", "offset_x", "offset_y", "roll", "distance")


def refine_camera(
    sils,
    K,
    camera: dict,
    angles,
    volume,
    resolution=64,
    max_views=12,
    iterations=120,
    params=("elevation", "offset_x"),
    min_gain=0.2,
    flat=0.01,
) -> tuple[dict, float, float]:
    """The rig parameters minimising :func:`silhouette_mismatch`; (camera, before, after)."""
    from scipy.optimize import minimize

    idx = np.unique(np.linspace(0, len(angles) - 1, min(max_views, len(angles))).round().astype(int))
    sils = [sils[i] for i in idx]
    angles = np.asarray(angles)[idx]
    d0 = float(camera["distance"])
    scale = np.array([1.0, 0.01 * d0, 0.01 * d0, 1.0, 0.02 * d0])  # deg, mm, mm, deg, mm

    def cam_of(x):
        v = x * scale
        c = dict(camera)
        c["elevation"] = float(camera.get("elevation", 0.0)) + v[0]
        off = camera.get("offset", [0.0, 0.0])
        c["offset"] = [float(off[0]) + v[1], float(off[1]) + v[2]]
        c["roll"] = float(camera.get("roll", 0.0)) + v[3]
        c["distance"] = d0 + v[4]
        return c

    def f(x):
        return silhouette_mismatch(sils, K, cam_of(x), angles, volume, resolution)

    free = [PARAMS.index(p) for p in params]

    def g(y):
        x = np.zeros(5)
        x[free] = y
        return f(x)

    before = g(np.zeros(len(free)))
    res = minimize(
        g,
        np.zeros(len(free)),
        method="Nelder-Mead",
        options={
            "maxfev": iterations,
            "xatol": 0.02,
            "fatol": 1e-4,
            "initial_simplex": np.vstack([np.zeros(len(free)), np.eye(len(free)) * 1.5]),
        },
    )
    if res.fun < (1 - min_gain) * before:  # only a clear improvement moves the rig
        y, best = np.array(res.x, float), float(res.fun)
        for k in range(len(free)):  # a parameter the mismatch hardly sees keeps its given value
            y0 = y.copy()
            y0[k] = 0.0
            f0 = g(y0)
            if f0 <= best * (1 + flat):
                y, best = y0, min(best, f0)
        x = np.zeros(5)
        x[free] = y
        return cam_of(x), before, best
    return dict(camera), before, before
