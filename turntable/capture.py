# SPDX-License-Identifier: GPL-3.0-or-later
"""The capture folder and its ``manifest.json``.

Layout (paths inside the manifest are relative to the folder)::

    CAPTURE_DIR/
      manifest.json          the manifest below
      background.png         the empty turntable/backdrop, same camera, same size as the views
      views/view_+000.0.png  one image per capture angle (any names; listed in the manifest)
      board/board_00.png     optional calibration board photos (chessboard or ChArUco)
      heldout/...            optional views not used for reconstruction (evaluation)
      truth.npz              optional true mesh (vertices mm, faces) for evaluation

``manifest.json``::

    {
      "format": "jewel_mirror.turntable", "version": 1,
      "units": "mm",
      "axis": [0, 0, 1],                   turntable rotation axis in the jewel frame (Z only now)
      "angles_unit": "deg",
      "views": [{"file": "views/v0.png", "angle": -90.0}, ...],   strictly increasing angles
      "background": "background.png",
      "intrinsics": {"fx": .., "fy": .., "cx": .., "cy": ..},     pixels, OpenCV convention
         or
      "calibration": {"board": "chessboard" | "charuco", "images": ["board/b0.png", ..],
                      "pattern": [cols, rows], "square": mm, "marker": mm, "dictionary": "DICT_4X4_50"},
      "camera": {"distance": mm, "elevation": deg, "offset": [x, y], "roll": deg},
      "volume": {"center": [x, y, z], "size": mm},               optional carving box
      "heldout": [{"file": .., "angle": ..}],                      optional
      "tilted": [{"file": .., "angle": .., "tilt": ..}],           optional, see below
      "second_backdrop": {"background": .., "views": [{"file": .., "angle": ..}]},  optional
      "truth": "truth.npz"                                         optional
    }

Angle convention: at capture angle ``a`` the jewel is turned by ``+a`` degrees about ``axis``
(right-handed); the camera stays put. ``camera`` describes the fixed camera relative to the
turntable: it looks at the axis from ``distance`` mm, raised by ``elevation`` degrees, from the
jewel's -Y side at angle 0; ``offset`` (camera-frame mm) and ``roll`` are small corrections that
calibration refines. Angles must be strictly increasing (a duplicated angle is an error); uneven
steps are allowed, a missing view is just an absent angle.

A second rotation axis: ``tilted`` views were taken with the jewel first tilted by ``tilt``
degrees about the turntable's X axis (right-handed, towards the camera for a positive tilt at
angle 0), then turned by ``angle`` (the pose is composed in
:func:`jewel_mirror.turntable.camera.view_pose`): rings of views from above or below, in
any order, each (angle, tilt) once. They carve the visual hull with the views (a single ring
never looks along what lies beside a stone on a plate); the view-dependent blending, the
textures and the export use the ``views`` ring.

A second known backdrop: ``second_backdrop`` holds the empty rig and every view of ``views``
photographed again in front of another backdrop (another colour, the jewel and the camera not
moved): one entry per view, in the same order, at the same angles, images of the same size.
Two backdrops give each pixel's opacity (triangulation matting, Smith and Blinn 1996), so a
transparent stone through which the backdrop shows is still jewel in the silhouette
(:func:`jewel_mirror.turntable.silhouettes.segment_matted`). A set that does not match the views
(count, angles, size) is refused with the file named.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..domain.errors import JewelError

FORMAT = "jewel_mirror.turntable"
MANIFEST = "manifest.json"


@dataclass
class Capture:
    folder: Path
    angles: np.ndarray  # (N,) degrees, strictly increasing
    images: list[np.ndarray]  # N x (H, W, 3) uint8 RGB
    files: list[str]
    background: np.ndarray  # (H, W, 3) uint8 RGB
    K: np.ndarray | None  # 3x3 or None (then from the calibration board)
    camera: dict
    axis: np.ndarray
    calibration: dict | None = None
    volume: dict | None = None
    heldout: list[tuple[float, np.ndarray, str]] = field(default_factory=list)
    truth: str | None = None
    manifest: dict = field(default_factory=dict)
    tilted: list[tuple[float, float, np.ndarray, str]] = field(default_factory=list)
    """Views of a second rotation axis: (angle, tilt, image, file), for the visual hull."""
    second: tuple[np.ndarray, list[np.ndarray]] | None = None
    """The second backdrop: (its empty background, the views in front of it, one per view)."""

    @property
    def size(self) -> tuple[int, int]:
        h, w = self.background.shape[:2]
        return w, h


def read_image(path: Path, field_name: str, manifest: str) -> np.ndarray:
    """An RGB uint8 image; JewelError naming the file when it is missing or unreadable."""
    import cv2

    if not path.is_file():
        raise JewelError(field_name, str(path), "an existing image file", manifest)
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise JewelError(field_name, str(path), "a readable image (PNG, JPEG, ...)", str(path))
    return np.ascontiguousarray(img[:, :, ::-1])


def _number(value, field_name, file):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise JewelError(field_name, value, "a number", file) from None
    if not math.isfinite(x):
        raise JewelError(field_name, value, "a finite number", file)
    return x


def parse_intrinsics(value, field_name: str, file: str) -> np.ndarray:
    if isinstance(value, dict) and "K" in value:
        value = value["K"]
    if isinstance(value, dict):
        fx, fy, cx, cy = (_number(value.get(k), f"{field_name}.{k}", file) for k in ("fx", "fy", "cx", "cy"))
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    else:
        try:
            K = np.array(value, dtype=float).reshape(3, 3)
        except (TypeError, ValueError):
            raise JewelError(field_name, value, "{fx, fy, cx, cy} or a 3x3 matrix", file) from None
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise JewelError(field_name, value, "positive finite focal lengths", file)
    return K


def _views(entries, field_name, folder, file):
    if not isinstance(entries, list):
        raise JewelError(field_name, entries, "a list of {file, angle}", file)
    out = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or "file" not in e or "angle" not in e:
            raise JewelError(f"{field_name}[{i}]", e, "an object {file, angle}", file)
        out.append((str(e["file"]), _number(e["angle"], f"{field_name}[{i}].angle", file)))
    return out


def load_manifest(folder: str | Path) -> tuple[Path, dict]:
    folder = Path(folder)
    path = folder / MANIFEST
    if not folder.is_dir():
        raise JewelError("capture", str(folder), "a capture folder", str(folder))
    if not path.is_file():
        raise JewelError("manifest", str(path), f"a {MANIFEST} in the capture folder", str(path))
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise JewelError("manifest", str(err), "valid JSON", str(path)) from None
    if not isinstance(m, dict) or m.get("format") != FORMAT:
        raise JewelError("format", m.get("format") if isinstance(m, dict) else m, repr(FORMAT), str(path))
    return path, m


def load(folder: str | Path, with_heldout: bool = True) -> Capture:
    """Read and check a capture folder (see the module docstring)."""
    path, m = load_manifest(folder)
    folder, file = path.parent, str(path)
    axis = np.array(m.get("axis", [0, 0, 1]), dtype=float)
    if axis.shape != (3,) or not np.allclose(axis / max(np.linalg.norm(axis), 1e-12), [0, 0, 1]):
        raise JewelError("axis", m.get("axis"), "[0, 0, 1] (the vertical turntable axis)", file)
    if m.get("angles_unit", "deg") != "deg":
        raise JewelError("angles_unit", m.get("angles_unit"), '"deg"', file)
    views = _views(m.get("views"), "views", folder, file)
    if len(views) < 2:
        raise JewelError("views", len(views), "at least 2 views", file)
    angles = np.array([a for _, a in views])
    names = [f for f, _ in views]
    for i in range(1, len(views)):
        if angles[i] == angles[i - 1]:
            raise JewelError(
                f"views[{i}].angle",
                angles[i],
                f"an angle different from views[{i-1}] " f"({names[i-1]}): duplicated view {names[i]}",
                file,
            )
        if angles[i] < angles[i - 1]:
            raise JewelError(
                f"views[{i}].angle",
                angles[i],
                f"strictly increasing angles " f"(after {angles[i-1]:g} of {names[i-1]}): {names[i]} is out of order",
                file,
            )
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise JewelError("views", dup, "each image file listed once (duplicated view)", file)
    if angles[-1] - angles[0] >= 360:
        raise JewelError("views", f"{angles[0]:g}..{angles[-1]:g}", "a range below 360 degrees", file)
    if "background" not in m:
        raise JewelError("background", None, "the empty background image", file)
    background = read_image(folder / m["background"], "background", file)
    h, w = background.shape[:2]

    def view_image(name: str, field_name: str) -> np.ndarray:
        img = read_image(folder / name, field_name, file)
        if img.shape[:2] != (h, w):
            raise JewelError(
                field_name,
                str(folder / name),
                f"an image of {w}x{h} like the background (got {img.shape[1]}x{img.shape[0]})",
                str(folder / name),
            )
        return img

    images = [view_image(name, f"views[{i}].file") for i, name in enumerate(names)]
    K = parse_intrinsics(m["intrinsics"], "intrinsics", file) if "intrinsics" in m else None
    calib = m.get("calibration")
    if K is None and not isinstance(calib, dict):
        raise JewelError("intrinsics", None, "intrinsics or a calibration board spec", file)
    camera = dict(m.get("camera") or {})
    for key in ("distance", "elevation"):
        if key not in camera:
            raise JewelError(f"camera.{key}", None, "a number (the turntable rig)", file)
        camera[key] = _number(camera[key], f"camera.{key}", file)
    if camera["distance"] <= 0:
        raise JewelError("camera.distance", camera["distance"], "a positive distance in mm", file)
    tilted, seen = [], set(names)
    entries = m.get("tilted", [])
    for i, (name, a) in enumerate(_views(entries, "tilted", folder, file)):
        if "tilt" not in entries[i]:
            raise JewelError(f"tilted[{i}].tilt", None, "the tilt in degrees about the X axis", file)
        tilt = _number(entries[i]["tilt"], f"tilted[{i}].tilt", file)
        if not -90.0 <= tilt <= 90.0:
            raise JewelError(f"tilted[{i}].tilt", tilt, "a tilt from -90 to 90 degrees", file)
        if name in seen:
            raise JewelError(f"tilted[{i}].file", name, "an image file listed once (duplicated view)", file)
        if any(a == a2 and tilt == t2 for a2, t2, _, _ in tilted):
            raise JewelError(
                f"tilted[{i}]", {"angle": a, "tilt": tilt}, f"each angle and tilt once: duplicated view {name}", file
            )
        seen.add(name)
        tilted.append((a, tilt, view_image(name, f"tilted[{i}].file"), name))
    second = None
    if "second_backdrop" in m:
        second = _second_backdrop(m["second_backdrop"], angles, folder, file, view_image)
    heldout = []
    if with_heldout:
        for i, (name, a) in enumerate(_views(m.get("heldout", []), "heldout", folder, file)):
            heldout.append((a, view_image(name, f"heldout[{i}].file"), name))
    return Capture(
        folder,
        angles,
        images,
        names,
        background,
        K,
        camera,
        axis,
        calib,
        m.get("volume"),
        heldout,
        m.get("truth"),
        m,
        tilted,
        second,
    )


def _second_backdrop(sb, angles, folder, file, view_image):
    """The ``second_backdrop`` set, checked against the views: (background, images)."""
    if not isinstance(sb, dict) or "background" not in sb or "views" not in sb:
        raise JewelError("second_backdrop", sb, "an object {background, views}", file)
    entries = _views(sb["views"], "second_backdrop.views", folder, file)
    if len(entries) != len(angles):
        raise JewelError(
            "second_backdrop.views",
            f"{len(entries)} views",
            f"one view per capture view ({len(angles)}, the same angles in the same order)",
            file,
        )
    for i, ((name, a), a0) in enumerate(zip(entries, angles)):
        if abs(a - float(a0)) > 1e-6:
            raise JewelError(
                f"second_backdrop.views[{i}].angle",
                a,
                f"{float(a0):g}, the angle of views[{i}] ({name} must show the same view)",
                file,
            )
    background = view_image(str(sb["background"]), "second_backdrop.background")
    images = [view_image(name, f"second_backdrop.views[{i}].file") for i, (name, _) in enumerate(entries)]
    return background, images


def write_manifest(folder: Path, manifest: dict) -> Path:
    from ..domain.config import write_atomic

    manifest = {"format": FORMAT, "version": 1, "units": "mm", "angles_unit": "deg", **manifest}
    path = Path(folder) / MANIFEST
    write_atomic(path, json.dumps(manifest, indent=1))
    return path


def write_image(path: Path, rgb: np.ndarray) -> None:
    """An RGB (or RGBA) uint8 image as PNG, atomically."""
    import cv2

    from ..domain.config import write_atomic

    bgr = rgb[:, :, [2, 1, 0, 3][: rgb.shape[2]]]  # OpenCV's channel order; alpha stays last
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(bgr))
    assert ok
    write_atomic(path, buf.tobytes())


def subset(cap: Capture, keep: np.ndarray, tilted: bool = True) -> Capture:
    """The capture restricted to the views ``keep`` (indices), with its tilted views or not."""
    keep = list(keep)
    return Capture(
        cap.folder,
        cap.angles[keep],
        [cap.images[i] for i in keep],
        [cap.files[i] for i in keep],
        cap.background,
        cap.K,
        cap.camera,
        cap.axis,
        cap.calibration,
        cap.volume,
        cap.heldout,
        cap.truth,
        cap.manifest,
        list(cap.tilted) if tilted else [],
        None if cap.second is None else (cap.second[0], [cap.second[1][i] for i in keep]),
    )
