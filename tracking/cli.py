# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror track``: track a jewel anchor through a mirror video.

Cloth (brooch)::

    python -m jewel_mirror track VIDEO --region X0,Y0,X1,Y1 --anchor X,Y \\
        [--intrinsics K.json] --out ANCHORS.json

Rigid wrist or neck (bracelet, necklace): the region marks the wrist/neck across its full
width on the first frame (its width is the cylinder's diameter), the anchor is where the jewel
sits on its surface::

    python -m jewel_mirror track VIDEO --rigid cylinder --radius 30 \\
        --region X0,Y0,X1,Y1 --anchor X,Y --out ANCHORS.json

Coordinates are pixels of the first frame as stored in the video (not mirrored). Without
``--intrinsics`` the camera is focal = 1.2 * max(width, height) pixels, principal point at the
frame centre. ``--intrinsics`` takes a JSON file holding a 3x3 matrix, ``{"K": [[...]]}`` or
``{"fx":..,"fy":..,"cx":..,"cy":..}`` (or a ``.npy`` 3x3 array). Progress (frames done, fps,
lost frames) goes to stderr. Bad input: one message, exit code 2, no ANCHORS file written.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from ..domain.errors import JewelError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("video", help="the recorded mirror video (.mp4, .avi, ...)")
    parser.add_argument(
        "--region", required=True, metavar="X0,Y0,X1,Y1", help="tracked region on the first frame, pixels"
    )
    parser.add_argument(
        "--anchor", required=True, metavar="X,Y", help="jewel anchor on the first frame, pixels, inside the region"
    )
    parser.add_argument(
        "--intrinsics", metavar="FILE", help="camera matrix (JSON or .npy); default focal 1.2*max(w,h), centred"
    )
    parser.add_argument("--out", required=True, metavar="ANCHORS.json", help="output file")
    parser.add_argument(
        "--rigid", choices=["cylinder"], help="rigid wrist/neck tracker with a cylinder model instead of cloth"
    )
    parser.add_argument(
        "--radius", type=float, default=30.0, help="cylinder radius in mm for --rigid (default 30, a wrist)"
    )
    parser.add_argument(
        "--cells", type=int, default=8, help="mesh cells along the longer region side (cloth; default 8)"
    )
    parser.add_argument(
        "--flow",
        choices=["lk", "dis", "farneback", "none"],
        default="lk",
        help="prediction flow method (cloth; default lk)",
    )
    parser.add_argument("--levels", type=int, default=3, help="pyramid levels (default 3)")
    parser.add_argument("--max-frames", type=int, default=0, help="stop after N frames (0: all)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def _pair(text, field, n):
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise JewelError(field, text, f"{n} comma-separated numbers")
    return vals


def parse_region(text, width, height):
    from .cloth import MIN_REGION

    x0, y0, x1, y1 = _pair(text, "--region", 4)
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise JewelError("--region", text, f"X0<X1, Y0<Y1 inside the first frame (0..{width}, 0..{height})")
    if x1 - x0 < MIN_REGION or y1 - y0 < MIN_REGION:
        raise JewelError("--region", text, f"at least {MIN_REGION}x{MIN_REGION} pixels")
    return (x0, y0, x1, y1)


def parse_anchor(text, region):
    ax, ay = _pair(text, "--anchor", 2)
    x0, y0, x1, y1 = region
    if not (x0 <= ax <= x1 and y0 <= ay <= y1):
        raise JewelError("--anchor", text, f"a point inside the region {x0:g},{y0:g},{x1:g},{y1:g}")
    return (ax, ay)


def load_intrinsics(path, width, height):
    """3x3 camera matrix from ``path``; :class:`JewelError` for anything else."""
    if not os.path.isfile(path):
        raise JewelError("--intrinsics", path, "an existing JSON or .npy file")
    try:
        if path.lower().endswith(".npy"):
            data = np.load(path, allow_pickle=False)
        else:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
            if isinstance(data, dict):
                if "K" in data:
                    data = data["K"]
                elif {"fx", "fy", "cx", "cy"} <= set(data):
                    data = [[data["fx"], 0, data["cx"]], [0, data["fy"], data["cy"]], [0, 0, 1]]
        K = np.asarray(data, dtype=float)
    except (OSError, ValueError, TypeError, json.JSONDecodeError) as e:
        raise JewelError("--intrinsics", path, f"a 3x3 camera matrix ({e})") from None
    if K.shape != (3, 3):
        raise JewelError("--intrinsics", f"shape {K.shape}", "a 3x3 camera matrix", path)
    if (
        not np.all(np.isfinite(K))
        or K[0, 0] <= 0
        or K[1, 1] <= 0
        or not np.allclose(K[2], [0, 0, 1])
        or abs(K[1, 0]) > 1e-9
    ):
        raise JewelError("--intrinsics", K.tolist(), "[[fx,s,cx],[0,fy,cy],[0,0,1]] with fx, fy > 0", path)
    return K


class Progress:
    def __init__(self, quiet, total):
        self.quiet, self.total = quiet, total
        self.t0 = self.last = time.perf_counter()
        self.done = self.lost = 0

    def __call__(self, res):
        self.done += 1
        self.lost += bool(res.lost)
        now = time.perf_counter()
        if not self.quiet and (now - self.last > 1.0):
            self.last = now
            self.line()

    def line(self, final=False):
        if self.quiet:
            return
        el = max(time.perf_counter() - self.t0, 1e-9)
        tot = f"/{self.total}" if self.total else ""
        print(
            f"track: {self.done}{tot} frames, {self.done / el:.1f} fps, {self.lost} lost"
            + (" (done)" if final else ""),
            file=sys.stderr,
            flush=True,
        )


def run(args) -> int:
    try:
        return _run(args)
    except JewelError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


def _run(args) -> int:
    from .anchors import build_document, write_anchors
    from .homography import default_intrinsics
    from .video import VideoReader

    out = os.fspath(args.out)
    if not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise JewelError("--out", out, "a file in an existing folder")
    reader = VideoReader(args.video)
    try:
        w, h = reader.width, reader.height
        region = parse_region(args.region, w, h)
        anchor = parse_anchor(args.anchor, region)
        if args.intrinsics:
            K = load_intrinsics(args.intrinsics, w, h)
            source = os.path.basename(args.intrinsics)
        else:
            K = default_intrinsics(w, h)
            source = "default: focal = 1.2 * max(width, height) px, principal point at the centre"
        if args.rigid and not (args.radius > 0 and math.isfinite(args.radius)):
            raise JewelError("--radius", args.radius, "a positive radius in mm")
        if args.rigid:
            frames = reader.prefetch()
        else:  # the cloth tracker works on grey frames: converted on the decoding thread
            from .cloth import to_gray8

            frames = reader.prefetch(convert=to_gray8)
        if args.max_frames and args.max_frames > 0:
            frames = _take(frames, args.max_frames)
        prog = Progress(args.quiet, reader.frame_count)
        t0 = time.perf_counter()
        if args.rigid:
            from .rigid import CylinderTracker

            results = _loop(
                CylinderTracker,
                frames,
                prog,
                dict(region=region, anchor=anchor, K=K, radius_mm=args.radius, fps=reader.fps),
            )
            tracker, options = "rigid-cylinder", {"model": "cylinder"}
        else:
            from .cloth import ClothTracker, TrackerOptions

            opt = TrackerOptions(cells=max(1, args.cells), flow=args.flow, levels=max(1, min(args.levels, 5)))
            results = _loop(
                ClothTracker, frames, prog, dict(region=region, anchor=anchor, K=K, options=opt, fps=reader.fps)
            )
            tracker = "cloth"
            options = {"cells": opt.cells, "flow": opt.flow, "levels": opt.levels}
        prog.line(final=True)
        doc = build_document(
            results,
            tracker=tracker,
            video=args.video,
            frame_size=(w, h),
            fps=reader.fps,
            K=K,
            region=region,
            anchor=anchor,
            intrinsics_source=source,
            options=options,
            radius_mm=args.radius if args.rigid else None,
        )
        write_anchors(out, doc)
    finally:
        reader.close()
    if not args.quiet:
        print(f"track: wrote {out} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


def _take(it, n):
    try:
        for i, f in enumerate(it):
            if i >= n:
                break
            yield f
    finally:
        close = getattr(it, "close", None)
        if close:
            close()  # stops the prefetch thread before the capture is released


def _loop(cls, frames, prog, kwargs):
    """Run a tracker; a frame that raises unexpectedly is recorded as lost (with the reason)
    rather than aborting the run."""
    from .blas import one_thread

    with one_thread():  # once for the whole run, not once a frame
        return _loop_frames(cls, frames, prog, kwargs)


def _loop_frames(cls, frames, prog, kwargs):
    it = iter(frames)
    first = next(it)
    tr = cls(first, **kwargs)
    results = [tr.first]
    prog(tr.first)
    for f in it:
        try:
            res = tr.step(f)
        except Exception as e:  # noqa: BLE001 - the user gets a lost frame, not a traceback
            from .cloth import FrameResult

            tr.lost = True
            res = FrameResult(tr.index, tr.index / tr.fps, True, 0.0, note=f"internal error: {type(e).__name__}: {e}")
        results.append(res)
        prog(res)
    return results
