# SPDX-License-Identifier: GPL-3.0-or-later
"""The preview's inputs, checked before Blender starts, and aligned in time.

* The video must exist and decode (:class:`~jewel_mirror.tracking.video.VideoReader`), the
  anchors must validate (:func:`~jewel_mirror.tracking.anchors.read_anchors`) and be for a
  video of the same frame size (else: anchors for another video, refused).
* **Time.** The preview's timeline is the video's: scene frame ``frame_start + i`` shows video
  frame ``i``. Anchor records are matched to video frames by time (``record.time`` against
  ``i / video_fps``), nearest record within half a video frame; so anchors at another frame rate
  are resampled (nearest in time, no interpolation of poses), and a video frame no anchor record
  covers (anchors shorter than the video) counts as *lost*. Anchors longer than the video are cut.
  A mismatch of more than ``max_fps_ratio`` (default 4x) is refused as a mistake.
* **Lost frames.** A lost frame holds the last good pose and hides the jewel (keyframed
  ``hide_render``/``hide_viewport`` on the anchor Empty *and* the jewel's objects: hiding a
  parent does not hide its children in Blender). Before the first good frame the jewel is hidden
  at the first good pose.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..domain.errors import JewelError


@dataclass
class Inputs:
    video: str
    anchors_path: str
    doc: dict
    width: int
    height: int
    fps: float
    video_frames: int
    records: list
    """Per video frame (after :func:`align`): the anchor record, or None (lost/uncovered)."""
    notes: list[str] = field(default_factory=list)


def parse_frames(text: str | None, total: int) -> range:
    """``A:B`` (0-based video frames, B exclusive, either may be empty) -> a range."""
    if not text:
        return range(total)
    try:
        a, _, b = str(text).partition(":")
        start = int(a) if a.strip() else 0
        stop = int(b) if b.strip() else total
    except ValueError:
        raise JewelError("--frames", text, "A:B with integer frame numbers, e.g. 0:24") from None
    if _ not in (":",):
        raise JewelError("--frames", text, "A:B with integer frame numbers, e.g. 0:24")
    start, stop = max(0, start), min(total, stop)
    if stop <= start:
        raise JewelError("--frames", text, f"a non-empty range inside 0:{total}")
    return range(start, stop)


def count_frames(path: str) -> tuple[int, float, int, int]:
    """(frames, fps, width, height) of a video, decoding it (container counts may lie)."""
    from ..tracking.video import VideoReader

    reader = VideoReader(path)
    n = 0
    for _f in reader:
        n += 1
    return n, reader.fps, reader.width, reader.height


def align(doc: dict, video_fps: float, video_frames: int, max_fps_ratio: float = 4.0):
    """Anchor records per video frame (None where lost or not covered) and notes."""
    notes = []
    a_fps = float(doc.get("fps") or video_fps)
    ratio = max(a_fps, video_fps) / max(min(a_fps, video_fps), 1e-9)
    if ratio > max_fps_ratio:
        raise JewelError(
            "anchors.fps",
            a_fps,
            f"a frame rate within {max_fps_ratio:g}x of the "
            f"video's {video_fps:g} fps (these anchors are for another video?)",
        )
    frames = doc["frames"]
    times = np.array([float(f.get("time", f["index"] / a_fps)) for f in frames])
    if abs(a_fps - video_fps) > 1e-3 * video_fps:
        notes.append(
            f"anchors at {a_fps:g} fps, video at {video_fps:g} fps: anchors resampled "
            "to the video's frames (nearest in time)"
        )
    out = []
    half = 0.5 / video_fps + 1e-6
    tol = max(half, 0.5 / a_fps + 1e-6)
    uncovered = 0
    for i in range(video_frames):
        t = i / video_fps
        k = int(np.argmin(np.abs(times - t))) if len(times) else -1
        if k < 0 or abs(times[k] - t) > tol:
            uncovered += 1
            out.append(None)
            continue
        rec = frames[k]
        out.append(None if rec.get("lost") else rec)
    if uncovered:
        notes.append(
            f"video has {video_frames} frames, anchors cover {video_frames - uncovered}: "
            f"the other {uncovered} count as lost (jewel hidden)"
        )
    extra = sum(1 for t in times if t > (video_frames - 1) / video_fps + half)
    if extra:
        notes.append(f"anchors have {extra} records past the video's end: ignored")
    return out, notes


def anchor_name(path: str) -> str:
    """The name of the anchor of an ANCHORS.json: its file name without ``.json`` and without a
    trailing ``ANCHORS`` (``left.ANCHORS.json`` -> ``left``; ``ANCHORS.json`` -> ``anchor``)."""
    stem = os.path.basename(os.fspath(path))
    if stem.lower().endswith(".json"):
        stem = stem[:-5]
    if stem.lower().endswith("anchors"):
        stem = stem[:-7]
    return stem.rstrip("._- ") or "anchor"


def split_named(text: str) -> tuple[str, str]:
    """``NAME=PATH`` -> (NAME, PATH); a plain path is named by :func:`anchor_name`."""
    text = os.fspath(text)
    if "=" in text and not os.path.exists(text):
        name, path = text.split("=", 1)
        if name.strip():
            return name.strip(), path
    return anchor_name(text), text


def check_anchor(field_name: str, name, anchors) -> None:
    """A :class:`JewelError` naming ``field_name`` unless ``name`` is one of ``anchors`` (the
    names of an anchor set, :func:`load_anchor_set`)."""
    if name not in anchors:
        raise JewelError(field_name, name, f"one of the anchors given: {', '.join(anchors)}")


def load_anchor_set(video, anchors, frames: str | None = None) -> tuple[dict, range]:
    """Several anchors tracked in one video (one ANCHORS.json each, ``NAME=PATH`` or a path
    named by :func:`anchor_name`): ``({name: Inputs}, frames)``, in the order given (the first
    is the default anchor). The video is decoded once; every file is checked as in
    :func:`load_inputs`."""
    anchors = [anchors] if isinstance(anchors, (str, os.PathLike)) else list(anchors)
    if not anchors:
        raise JewelError("anchors", None, "at least one ANCHORS.json")
    video = os.fspath(video)
    counted = count_frames(video)
    out: dict[str, Inputs] = {}
    for text in anchors:
        name, path = split_named(text)
        if name in out:
            raise JewelError(
                "anchors", text, f"distinct anchor names ({name!r} is given twice; " "name them NAME=PATH)"
            )
        out[name] = _inputs(video, path, counted)
    first = next(iter(out.values()))
    for name, inp in out.items():
        if not np.allclose(inp.doc["intrinsics"], first.doc["intrinsics"], rtol=1e-6, atol=1e-6):
            first.notes.append(
                f"anchor {name}: other intrinsics than the first anchor's; the " "camera uses the first's"
            )
    return out, parse_frames(frames, first.video_frames)


def load_inputs(video, anchors, frames: str | None = None) -> tuple[Inputs, range]:
    """Check the video and the anchors (clear :class:`JewelError` otherwise) and align them."""
    video, anchors = os.fspath(video), os.fspath(anchors)
    inputs = _inputs(video, anchors, None)
    return inputs, parse_frames(frames, inputs.video_frames)


def _inputs(video: str, anchors: str, counted) -> Inputs:
    from ..tracking.anchors import read_anchors

    anchors = os.fspath(anchors)
    doc = read_anchors(anchors)
    n, fps, w, h = counted if counted is not None else count_frames(video)
    fw, fh = (int(v) for v in doc["frame_size"])
    if (fw, fh) != (w, h):
        raise JewelError(
            "anchors.frame_size", [fw, fh], f"the video's frame size [{w}, {h}] (anchors for another video?)", anchors
        )
    if not all(math.isfinite(v) for row in doc["intrinsics"] for v in row):
        raise JewelError("anchors.intrinsics", "...", "finite numbers", anchors)
    records, notes = align(doc, fps, n)
    return Inputs(video, anchors, doc, w, h, fps, n, records, notes)


def read_frame_rgb(path: str, index: int, cache: dict | None = None) -> np.ndarray:
    """Video frame ``index`` as RGB uint8; sequential reads reuse an open capture, a jump seeks.
    A frame that does not decode is black (and noted in ``cache['failed']``)."""
    import cv2

    cache = cache if cache is not None else {}
    cap = cache.get("cap")
    if cap is None or cache.get("path") != path:
        if cap is not None:
            cap.release()
        cap = cv2.VideoCapture(path)
        cache.update(cap=cap, path=path, next=0)
    if cache.get("next") != index:
        cap.set(cv2.CAP_PROP_POS_FRAMES, index)
    ok, f = cap.read()
    cache["next"] = index + 1
    if not ok or f is None:
        cache["failed"] = cache.get("failed", 0) + 1
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) or 1
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) or 1
        return np.zeros((h, w, 3), np.uint8)
    if f.ndim == 2:
        f = np.dstack([f] * 3)
    return np.ascontiguousarray(f[..., ::-1])
