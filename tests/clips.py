# SPDX-License-Identifier: GPL-3.0-or-later
"""Generated inputs for the tests: mirror recordings (a textured cloth moving: the tracking
module's synthetic sequences, exact ground truth, written as a real video, with its ANCHORS.json
from the ground truth, no tracking run) and image-based jewels reconstructed from a capture."""

from __future__ import annotations

import os


def make_clip(
    folder,
    n=4,
    lost=(),
    fps=30.0,
    anchor_fps=None,
    anchor_frames=None,
    w=64,
    h=48,
    frames_override=None,
    anchor_shift=(0.0, 0.0),
    name="clip",
):
    """(video, ANCHORS.json) of a generated clip: ``n`` frames of ``w`` x ``h`` at ``fps``; the
    anchors at ``anchor_fps`` for ``anchor_frames`` records, ``lost`` ones lost."""
    from jewel_mirror.tracking import synthetic

    seq = synthetic.make_sequence(
        w, h, n, image="coffee", noise=0.5, fps=fps, region=(int(w * 0.3), int(h * 0.3), int(w * 0.7), int(h * 0.7))
    )
    frames = seq.frames if frames_override is None else frames_override(seq.frames)
    video = os.path.join(folder, f"{name}.avi")
    synthetic.write_video(frames, video, fps)
    anchors = seq.write_anchors(
        os.path.join(folder, f"{name}.ANCHORS.json"),
        video,
        lost=lost,
        fps=anchor_fps,
        records=anchor_frames,
        shift=anchor_shift,
    )
    return video, anchors


def second_anchors(anchors, shift, name):
    """Another anchor of the same video: the first anchor's track, shifted by ``shift`` px
    (lost frames stay lost)."""
    from jewel_mirror.tracking.anchors import read_anchors, write_anchors

    doc = read_anchors(anchors)
    doc["anchor"] = [doc["anchor"][0] + shift[0], doc["anchor"][1] + shift[1]]
    for f in doc["frames"]:
        if f["anchor"] is not None:
            f["anchor"] = [f["anchor"][0] + shift[0], f["anchor"][1] + shift[1]]
    path = os.path.join(os.path.dirname(anchors), f"{name}.ANCHORS.json")
    write_anchors(path, doc)
    return path


def reconstruct(capture, out, *options, timeout=600):
    """``python -m jewel_mirror turntable CAPTURE --out OUT`` at the tests' small sizes (32 voxels,
    a 64 px atlas) and ``options``: the finished process, its output captured."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "jewel_mirror", "turntable", str(capture), "--out", str(out)]
    cmd += [*options, "--resolution", "32", "--atlas", "64"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
