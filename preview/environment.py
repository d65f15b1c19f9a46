# SPDX-License-Identifier: GPL-3.0-or-later
"""The environment cube map of the paper's Fig. 3, as numpy images.

Faces are named as in the pass graph (``x+ x- y+ y- z+ z-``, mirror frame: ``y-`` lies behind
the jewel as the camera sees it, ``z+`` is up). In the preview scene the camera sits at the
origin looking down Blender's ``-Z`` with ``+Y`` up, so the faces map to world directions:

    y- -> -Z (behind the jewel: the live mirrored video)   y+ -> +Z (behind the camera: the room,
    z+ -> +Y (ceiling)   z- -> -Y (floor)                   part of it the live video)
    x+ -> +X (screen right)   x- -> -X

Fixed shots (floor, ceiling, sides, the back of the room) are images; the bundled default set is
generated procedurally (:func:`default_shots`, written once to ``data/preview_env/`` by
:func:`ensure_default_shots`) and can be replaced by any PNGs of the same names.

The live video is not pasted as a flat picture: a direction ``d`` of the ``-Z`` hemisphere is
looked up in the (mirrored) frame through the camera intrinsics, ``pixel = K' d``, so a ray that
leaves a stone undeviated sees exactly the video pixel behind it; outside the frame the border is
extended. On ``y+`` the live part (the face's ``live_fraction`` of its area, centred) shows the
user as seen from the jewel: the same lookup with ``x`` reflected.

:class:`EquirectBuilder` precomputes, once per size, which face/pixel every equirectangular texel
reads (Blender's world convention: ``u = -atan2(y, x) / 2pi + 0.5``,
``v = atan2(z, hypot(x, y)) / pi + 0.5``, rows bottom-up) so a per-frame rebuild is a few
``cv2.remap`` calls.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

FACES = ("x+", "x-", "y+", "y-", "z+", "z-")
SHOT_FACES = ("x+", "x-", "y+", "z+", "z-")
DEFAULT_DIR = Path(__file__).resolve().parent.parent / "data" / "preview_env"
SHOT_NAME = "{face}.png"


def _file_face(face: str) -> str:
    return face.replace("+", "p").replace("-", "m")


def default_shots(size: int = 128) -> dict[str, np.ndarray]:
    """A procedural room (uint8 RGB, row 0 at the top of the face as seen from inside): warm
    wooden floor, a ceiling with two bright light panels, side walls with a bright window (the
    highlights of metal and facets), the back wall with a door."""
    s = size
    yy, xx = np.mgrid[0:s, 0:s].astype(np.float32) / max(s - 1, 1)
    out = {}
    wall = np.stack([0.62 + 0.08 * yy, 0.58 + 0.06 * yy, 0.52 + 0.04 * yy], -1)
    for face, wx in (("x+", 0.3), ("x-", 0.55)):
        img = wall.copy()
        win = (abs(xx - wx) < 0.18) & (yy > 0.2) & (yy < 0.6)
        img[win] = (0.98, 0.98, 1.0)
        frame = (abs(xx - wx) < 0.2) & (yy > 0.18) & (yy < 0.62) & ~win
        img[frame] = (0.25, 0.2, 0.16)
        out[face] = img
    floor = np.stack([0.45 + 0.05 * np.sin(40 * xx), 0.3 + 0.03 * np.sin(40 * xx), 0.17 + 0.02 * np.sin(40 * xx)], -1)
    out["z-"] = floor
    ceil = np.full((s, s, 3), 0.85, np.float32)
    for cx in (0.3, 0.7):
        ceil[(abs(xx - cx) < 0.1) & (abs(yy - 0.5) < 0.3)] = (1.0, 1.0, 0.97)
    out["z+"] = ceil
    back = wall.copy() * 0.9
    back[(abs(xx - 0.75) < 0.12) & (yy > 0.3)] = (0.35, 0.25, 0.18)
    out["y+"] = back
    return {f: (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8) for f, img in out.items()}


def ensure_default_shots(folder: Path | str = DEFAULT_DIR, size: int = 128) -> Path:
    """Write the default shots as PNGs (``xp.png``, ``xm.png``, ...) unless present."""
    import cv2

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shots = None
    for face in SHOT_FACES:
        path = folder / SHOT_NAME.format(face=_file_face(face))
        if not path.exists():
            shots = shots or default_shots(size)
            tmp = path.with_suffix(".tmp.png")
            cv2.imwrite(str(tmp), shots[face][..., ::-1])
            os.replace(tmp, path)
    return folder


def load_shots(folder: Path | str | None = None, size: int = 128) -> dict[str, np.ndarray]:
    """The fixed shots (RGB uint8) from ``folder`` (default: the bundled set, generated on first
    use). A missing file falls back to the default shot of that face."""
    import cv2

    folder = Path(folder) if folder else ensure_default_shots()
    out, defaults = {}, None
    for face in SHOT_FACES:
        img = cv2.imread(str(folder / SHOT_NAME.format(face=_file_face(face))), cv2.IMREAD_COLOR)
        if img is None:
            defaults = defaults or default_shots(size)
            img = defaults[face][..., ::-1]
        out[face] = np.ascontiguousarray(img[..., ::-1])
    return out


class EquirectBuilder:
    """Compose the equirectangular world image from the fixed shots and the live frame."""

    def __init__(
        self,
        width: int,
        height: int,
        K_mirrored: np.ndarray,
        frame_size,
        shots: dict[str, np.ndarray],
        live: dict[str, float] | None = None,
        faces: tuple[str, ...] = FACES,
    ):
        self.width, self.height = int(width), int(height)
        self.live = dict(live or {})
        self.faces = tuple(faces)
        W, H = int(frame_size[0]), int(frame_size[1])
        self.frame_size = (W, H)
        u = (np.arange(self.width, dtype=np.float64) + 0.5) / self.width
        v = (np.arange(self.height, dtype=np.float64) + 0.5) / self.height
        uu, vv = np.meshgrid(u, v)  # row 0 = bottom (Blender image rows)
        phi = (0.5 - uu) * 2 * np.pi
        theta = (vv - 0.5) * np.pi
        d = np.stack([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)], -1)
        x, y, z = d[..., 0], d[..., 1], d[..., 2]
        ax = np.abs(d).argmax(-1)
        # face of each texel, in world terms -> paper names
        face = np.where(ax == 0, np.where(x > 0, 0, 1), np.where(ax == 1, np.where(y > 0, 4, 5), np.where(z > 0, 2, 3)))
        self.face_index = face  # 0 x+ 1 x- 2 y+ 3 y- 4 z+ 5 z-
        K = np.asarray(K_mirrored, np.float64)
        self.maps = {}
        self.static = np.zeros((self.height, self.width, 3), np.float32)
        # fixed shots: per face, (s, t) in [0, 1] with t = 0 the top of the face
        eps = 1e-9

        def st(a, b, m):
            return 0.5 * (a / (m + eps) + 1), 0.5 * (1 - b / (m + eps))

        coords = {
            0: st(-z, y, np.abs(x)),  # x+: looking +X, right = +Z (camera), up = +Y
            1: st(z, y, np.abs(x)),
            2: st(-x, y, np.abs(z)),  # y+: looking +Z (behind camera)
            3: st(x, y, np.abs(z)),  # y-: looking -Z, right = +X, up = +Y
            4: st(x, z, np.abs(y)),  # z+ ceiling
            5: st(x, -z, np.abs(y)),  # z- floor
        }
        import cv2

        for i, name in enumerate(FACES):
            sel = face == i
            if name not in shots or not sel.any():
                continue
            img = shots[name].astype(np.float32) / 255.0
            s_, t_ = coords[i]
            mx = (s_ * img.shape[1] - 0.5).astype(np.float32)
            my = (t_ * img.shape[0] - 0.5).astype(np.float32)
            samp = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            self.static[sel] = samp[sel]
        # live lookups: d (Blender camera axes) -> OpenCV (x, -y, -z) -> pixel = K d
        self.live_sel = np.zeros((self.height, self.width), bool)
        self.live_mx = np.zeros((self.height, self.width), np.float32)
        self.live_my = np.zeros((self.height, self.width), np.float32)
        back = (face == 3) if self.live.get("y-", 0) > 0 else np.zeros_like(face, bool)
        zz = np.where(np.abs(z) < eps, -eps, z)
        if back.any():
            px = K[0, 0] * (x / -zz) + K[0, 1] * (-y / -zz) + K[0, 2]
            py = K[1, 1] * (-y / -zz) + K[1, 2]
            self.live_sel |= back
            self.live_mx[back], self.live_my[back] = px[back], py[back]
        f_front = self.live.get("y+", 0.0)
        if f_front > 0:
            half = np.sqrt(min(f_front, 1.0))
            s_, t_ = coords[2]
            front = (face == 2) & (np.abs(s_ - 0.5) <= half / 2) & (np.abs(t_ - 0.5) <= half / 2)
            px = K[0, 0] * (-x / zz) + K[0, 1] * (-y / zz) + K[0, 2]
            py = K[1, 1] * (-y / zz) + K[1, 2]
            self.live_sel |= front
            self.live_mx[front], self.live_my[front] = px[front], py[front]
        self.live_mx = np.clip(self.live_mx, 0, W - 1)
        self.live_my = np.clip(self.live_my, 0, H - 1)
        self.has_live = bool(self.live_sel.any())

    def compose(self, frame_rgb_mirrored: np.ndarray | None) -> np.ndarray:
        """(height, width, 3) float32 in [0, 1], sRGB-encoded, rows bottom-up."""
        import cv2

        out = self.static.copy()
        if self.has_live and frame_rgb_mirrored is not None:
            img = frame_rgb_mirrored.astype(np.float32) / 255.0
            samp = cv2.remap(img, self.live_mx, self.live_my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            out[self.live_sel] = samp[self.live_sel]
        return np.nan_to_num(np.clip(out, 0.0, 1.0))
