# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless frame loop of the mirror preview: one progress line per frame, a real video file.

Each frame: :func:`.setup.update_frame` (video image, live world, cloth passes), ``frame_set``
(the keyframed anchors), a render of the scene's view layers through its compositor tree to a
temporary PNG, appended to the video. The video is written to a temporary file beside the
output (``.NAME.partial.mp4``) and moved into place with ``os.replace`` only when every frame
is done: a failed or interrupted run leaves no file that looks complete.

Writer: imageio-ffmpeg (H.264, yuv420p) when importable, else OpenCV's ``mp4v``.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np

from ..addon.output import quiet_stdout
from ..domain.config import publish
from ..domain.errors import JewelError
from .dispersion import combine_channels, ior_sockets


class VideoOut:
    def __init__(self, path: str, width: int, height: int, fps: float, codec: str | None = None):
        self.path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(self.path)) or "."
        if not os.path.isdir(folder):
            raise JewelError("--out", self.path, "a file in an existing folder")
        base, ext = os.path.splitext(os.path.basename(self.path))
        ext = ext or ".mp4"
        fd, self.tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=f".partial{ext}", dir=folder)
        os.close(fd)
        self.size = (width, height)
        self.frames = 0
        self.backend = None
        self._w = None
        try:
            import imageio_ffmpeg

            if codec in (None, "ffmpeg") and ext.lower() in (".mp4", ".mkv", ".mov"):
                self._w = imageio_ffmpeg.write_frames(
                    self.tmp,
                    self.size,
                    fps=float(fps),
                    codec="libx264",
                    pix_fmt_in="rgb24",
                    pix_fmt_out="yuv420p",
                    quality=8,
                    macro_block_size=1,
                    output_params=["-loglevel", "error"],
                )
                self._w.send(None)
                self.backend = "imageio-ffmpeg libx264"
        except Exception:  # noqa: BLE001 - fall back to OpenCV
            self._w = None
        if self._w is None:
            import cv2

            fourcc = cv2.VideoWriter_fourcc(*("mp4v" if ext.lower() == ".mp4" else "MJPG"))
            self._cv = cv2.VideoWriter(self.tmp, fourcc, float(fps), self.size)
            if not self._cv.isOpened():
                self.abort()
                raise JewelError("--out", self.path, "a video file OpenCV can write (.mp4, .avi)")
            self.backend = "opencv mp4v"

    def write(self, rgb: np.ndarray) -> None:
        rgb = np.ascontiguousarray(rgb[..., :3].astype(np.uint8))
        if self._w is not None:
            self._w.send(rgb)
        else:
            self._cv.write(rgb[..., ::-1])
        self.frames += 1

    def close(self) -> str:
        if self._w is not None:
            self._w.close()
        else:
            self._cv.release()
        if not self.frames or not os.path.getsize(self.tmp):
            self.abort()
            raise JewelError("--out", self.path, "at least one rendered frame")
        publish(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        try:
            if self._w is not None:
                self._w.close()
        except Exception:  # noqa: BLE001
            pass
        if os.path.exists(self.tmp):
            os.unlink(self.tmp)


def render_frame(scene, frame: int, png: str) -> np.ndarray:
    """Render scene frame ``frame`` (all view layers, compositor) and return RGB uint8."""
    import bpy
    import cv2

    from . import setup

    setup.update_frame(scene, frame)
    scene.frame_set(frame)
    scene.render.filepath = png
    with quiet_stdout(), bpy.context.temp_override(scene=scene):
        bpy.ops.render.render(write_still=True, scene=scene.name)
    img = cv2.imread(png, cv2.IMREAD_COLOR)
    if img is None:
        raise RuntimeError(f"frame {frame}: the render wrote no picture")
    return np.ascontiguousarray(img[..., ::-1])


def render_channels(scene, frame: int, png: str, stones) -> np.ndarray:
    """One frame with the scene's engine as it is set: one render if ``stones`` is empty, else
    three renders with every stone of ``stones`` at its channel-``c`` IOR, channel ``c`` of
    render ``c`` kept (:func:`combine_channels`); the IORs are restored afterwards."""
    from .setup import state_of

    if not stones:
        return render_frame(scene, frame, png)
    saved = {m: [s.default_value for s in ior_sockets(m)] for m in stones}
    outs = []
    try:
        for c in range(3):
            for m, iors in stones.items():
                for s in ior_sockets(m):
                    s.default_value = iors[c]
            st = state_of(scene)
            if st is not None:
                st.last_frame = None
            outs.append(render_frame(scene, frame, png))
    finally:
        for m, values in saved.items():
            for s, v in zip(ior_sockets(m), values):
                s.default_value = v
    return combine_channels(outs)


def render_state_frame(scene, state, frame: int, png: str) -> np.ndarray:
    """A preview frame: :func:`render_frame`, or per channel for the dispersive stones the
    preview was built with (``dispersion``, :func:`render_channels`)."""
    stones = getattr(state, "dispersive", None)
    if stones:
        return render_channels(scene, frame, png, stones)
    return render_frame(scene, frame, png)


def render_video(scene, state, out: str, frames: range, progress=None, keep_frames: list | None = None):
    """Render ``frames`` (0-based video frames) to the video file ``out``, atomically.
    ``keep_frames``: a list that receives each RGB frame (tests, the benchmark)."""
    progress = progress or (lambda line: print(line, file=sys.stderr, flush=True))
    inputs = state.inputs
    writer = VideoOut(out, inputs.width, inputs.height, inputs.fps)
    tmpdir = tempfile.mkdtemp(prefix="jm-preview-")
    png = os.path.join(tmpdir, "frame.png")
    t0 = time.perf_counter()
    try:
        for k, i in enumerate(frames):
            t = time.perf_counter()
            rgb = render_state_frame(scene, state, state.frame_start + i, png)
            if not np.all(np.isfinite(rgb)):
                raise RuntimeError(f"frame {i}: non-finite pixels")
            writer.write(rgb)
            if keep_frames is not None:
                keep_frames.append(rgb)
            rec = inputs.records[i] if i < len(inputs.records) else None
            dt = time.perf_counter() - t
            progress(f"frame {i} ({k + 1}/{len(frames)}): {dt:.2f} s" f"{'' if rec else ', anchor lost: jewel hidden'}")
        path = writer.close()
    except BaseException:
        writer.abort()
        raise
    finally:
        if os.path.exists(png):
            os.unlink(png)
        os.rmdir(tmpdir)
    total = time.perf_counter() - t0
    progress(
        f"wrote {path}: {len(frames)} frames, {total:.1f} s "
        f"({total / max(len(frames), 1):.2f} s/frame, {writer.backend})"
    )
    return path
