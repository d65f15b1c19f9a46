# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading video robustly: one clear :class:`JewelError` for a missing or unreadable file,
a sane frame rate when the container lies, and iteration that stops cleanly on a corrupt tail."""

from __future__ import annotations

import math
import os
import threading

import numpy as np

from ..domain.errors import JewelError


class VideoReader:
    """Frames of a video file as BGR uint8 arrays. The first frame is read on opening."""

    def __init__(self, path, default_fps: float = 30.0):
        import cv2

        self.path = os.fspath(path)
        if not os.path.isfile(self.path):
            raise JewelError("video", self.path, "an existing video file")
        cap = cv2.VideoCapture(self.path)
        if not cap.isOpened():
            raise JewelError("video", self.path, "a video file OpenCV can decode (e.g. .mp4, .avi)")
        ok, first = cap.read()
        if not ok or first is None or first.size == 0:
            cap.release()
            raise JewelError("video", self.path, "a video with at least one decodable frame")
        self._cap = cap
        self.first = first
        self.height, self.width = first.shape[:2]
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if fps and math.isfinite(fps) and 0 < fps < 1000 else default_fps
        n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.frame_count = int(n) if n and math.isfinite(n) and n > 0 else None
        self.failed_reads = 0
        self._lock = threading.Lock()
        """Held while a frame is decoded: :meth:`close` never frees the capture under a read."""
        self._stop: threading.Event | None = None
        """Set by :meth:`close`: a :meth:`prefetch` thread stops."""

    def __iter__(self):
        """Yield every frame, starting with the first (until the end or :meth:`close`)."""
        yield self.first
        while True:
            with self._lock:
                if self._cap is None:  # closed meanwhile (by another thread)
                    return
                ok, f = self._cap.read()
            if not ok or f is None:
                break
            if f.ndim == 2:
                f = np.dstack([f] * 3)
            yield f
        self.close()

    def prefetch(self, depth: int = 4, convert=None):
        """Like iterating, but decoding runs in a background thread (OpenCV releases the GIL
        while decoding), overlapping with tracking on a second core; ``convert`` (a function of
        a frame, e.g. to grey) runs there too."""
        import queue
        import threading

        q: queue.Queue = queue.Queue(maxsize=depth)
        stop = self._stop = threading.Event()
        end = object()

        def work():
            try:
                for f in self:
                    if convert is not None:
                        f = convert(f)
                    while not stop.is_set():
                        try:
                            q.put(f, timeout=0.1)
                            break
                        except queue.Full:
                            continue
                    if stop.is_set():
                        break
            finally:
                q.put(end)

        th = threading.Thread(target=work, name="video-prefetch", daemon=True)
        th.start()
        try:
            while True:
                f = q.get()
                if f is end:
                    break
                yield f
        finally:
            stop.set()
            while th.is_alive():
                try:
                    q.get_nowait()
                except queue.Empty:
                    th.join(0.05)

    def close(self):
        """Free the capture: a prefetch thread still decoding finishes its frame first, and
        stops (a caller may close the reader before the generator it iterated is closed)."""
        if self._stop is not None:
            self._stop.set()
        with self._lock:
            if self._cap is not None:
                self._cap.release()
                self._cap = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
