# SPDX-License-Identifier: GPL-3.0-or-later
"""Strong simple peers of the cloth tracker, measured beside it by the benchmark.

* :class:`EccPatchTracker` — a square patch around the anchor on the first frame, tracked
  against that first-frame patch with OpenCV's ``findTransformECC`` (affine motion, each frame
  started from the previous frame's warp). No mesh, no prior, no re-detection.
* :class:`LkPointTracker` — pyramidal Lucas-Kanade on the anchor point alone, frame to frame.

Both follow the :class:`~.cloth.ClothTracker` protocol (``first``, ``step(frame)`` returning a
:class:`~.cloth.FrameResult`); they estimate no orientation.
"""

from __future__ import annotations

import numpy as np

from .cloth import FrameResult, to_gray8


class EccPatchTracker:
    """First-frame patch of ``2 * radius + 1`` pixels around the anchor, affine ECC."""

    def __init__(self, first_frame, region, anchor, K=None, radius: int = 16, fps: float = 30.0, iterations: int = 50):
        import cv2

        g = to_gray8(first_frame).astype(np.float32)
        h, w = g.shape
        ax, ay = float(anchor[0]), float(anchor[1])
        r = int(radius)
        x0, y0 = int(round(ax)) - r, int(round(ay)) - r
        xs = np.clip(np.arange(x0, x0 + 2 * r + 1), 0, w - 1)
        ys = np.clip(np.arange(y0, y0 + 2 * r + 1), 0, h - 1)
        self.template = np.ascontiguousarray(g[np.ix_(ys, xs)])
        self.centre = np.array([ax - x0, ay - y0])  # the anchor in patch coordinates
        self.W = np.array([[1.0, 0.0, x0], [0.0, 1.0, y0]], np.float32)
        self.criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iterations, 1e-4)
        self.fps, self.index, self.lost = fps, 0, False
        self.first = FrameResult(0, 0.0, False, 1.0, np.array([ax, ay]), note="first frame")

    def step(self, frame) -> FrameResult:
        import cv2

        self.index += 1
        g = to_gray8(frame).astype(np.float32)
        W = self.W.copy()
        try:
            cc, W = cv2.findTransformECC(self.template, g, W, cv2.MOTION_AFFINE, self.criteria, None, 5)
        except cv2.error:
            self.lost = True
            return FrameResult(self.index, self.index / self.fps, True, 0.0, note="ECC failed")
        if not np.all(np.isfinite(W)):
            self.lost = True
            return FrameResult(self.index, self.index / self.fps, True, 0.0, note="ECC diverged")
        self.W, self.lost = W, False
        a = W[:, :2].astype(float) @ self.centre + W[:, 2]
        return FrameResult(self.index, self.index / self.fps, False, float(np.clip(cc, 0, 1)), a)


class LkPointTracker:
    """Pyramidal Lucas-Kanade (21 x 21 window, 4 levels) on the anchor, frame to frame."""

    def __init__(self, first_frame, region, anchor, K=None, fps: float = 30.0, window: int = 21, levels: int = 3):
        self.prev = to_gray8(first_frame)
        self.p = np.array([[anchor]], np.float32)
        self.window, self.levels = window, levels
        self.fps, self.index, self.lost = fps, 0, False
        self.first = FrameResult(0, 0.0, False, 1.0, np.array(anchor, float), note="first frame")

    def step(self, frame) -> FrameResult:
        import cv2

        self.index += 1
        g = to_gray8(frame)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(
            self.prev,
            g,
            self.p,
            None,
            winSize=(self.window, self.window),
            maxLevel=self.levels,
            criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01),
        )
        self.prev = g
        if st is None or not st.ravel()[0] or not np.all(np.isfinite(nxt)):
            self.lost = True
            return FrameResult(self.index, self.index / self.fps, True, 0.0, note="LK failed")
        self.p, self.lost = nxt, False
        return FrameResult(self.index, self.index / self.fps, False, 1.0, nxt.reshape(2).astype(float))
