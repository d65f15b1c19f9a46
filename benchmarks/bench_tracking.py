# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the cloth tracker against two strong simple peers, on sequences it was and was
not tuned on, on real clips (forward-backward), end to end at 1280x720; rigid wrist rows.

    .venv/bin/python benchmarks/bench_tracking.py [--split tuning|"held-out (seen)"|held-out|all]
        [--only NAME,NAME] [--quick] [--out benchmarks/out] [--no-readme] [--report-only]

Every sequence has exact ground truth (see ``SEQUENCES``): photographs and textures warped by
known perspective sway, travelling bends of several wavelengths and amplitudes, local
wrinkles, stretching, fast motion with motion blur, exposure drift, occluders
(:mod:`jewel_mirror.tracking.synthetic`), and cloths simulated and rendered by Blender
(:func:`jewel_mirror.tracking.blender_sequence.render_cloth_simulation`). Sequences marked
``held-out`` were never run while the tracker was changed; they are reported in a table of
their own. ``held-out (seen)`` ones were held out once and have been looked at since. On
every sequence, in the same run: the cloth tracker, the first-frame ECC patch (affine, 33 px)
and pyramidal LK on the anchor alone (:mod:`jewel_mirror.tracking.peers`).

Per tracker: anchor error mean / max (px) over the frames where the anchor is visible (not
under an occluder, not a black frame or another scene), frames reported lost while the anchor
is visible, drift (mean error of the last 20 frames over that of frames 20-40), the local
orientation error (deg; the rotation of the homography of the anchor's neighbourhood against
the same construction from exact positions) and the median milliseconds per frame (tracking
alone, this run). Real clips (no ground truth; shipped inside scikit-image): forward-backward
consistency (track forward, then backward from the last frame's estimate; mean distance
between the two passes over the clip, and at its first frame). The tables go to stdout; a full
run saves its results as ``benchmarks/out/bench_tracking.json`` and writes its section of
``benchmarks/README.md`` from them (``benchmarks/readme.py``; ``--report-only`` writes the
section again from the saved results); the plot (error against ms/frame, and the
error along the 1280x720 travelling-wave sequence) to ``OUT/bench_tracking.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny systems: BLAS threads only contend

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))  # the folder holding jewel_mirror

from jewel_mirror.tracking.cloth import ClothTracker, local_homography  # noqa: E402
from jewel_mirror.tracking.homography import (  # noqa: E402
    DegenerateHomography,
    rotation_angle_deg,
    rotation_from_homography,
)
from jewel_mirror.tracking.peers import EccPatchTracker, LkPointTracker  # noqa: E402
from jewel_mirror.tracking.synthetic import (  # noqa: E402
    Occluder,
    Wrinkle,
    fast_motion,
    make_sequence,
    smooth_motion,
    wave_motion,
    write_video,
)

SECTION = "bench_tracking"
TRACKERS = [("cloth", ClothTracker), ("ECC patch", EccPatchTracker), ("LK point", LkPointTracker)]
GOAL_MEAN, GOAL_MAX, GOAL_DRIFT = 0.3, 1.5, 1.5
DRIFT_FLOOR = 0.1
"""Below this mean error (px) in the last 20 frames drift is not judged (noise floor)."""


def _blender(seed, image, push, wind):
    def build():
        from jewel_mirror.tracking.blender_sequence import render_cloth_simulation

        d = tempfile.mkdtemp(prefix="jm-cloth-sim-")
        sys.stdout.flush()
        saved = os.dup(1)  # Blender's render log would bury the table
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
        try:
            return render_cloth_simulation(
                d, 480, 360, 90, samples=4, image=image, seed=seed, push=push, wind=wind, progress=_progress("render")
            )
        finally:
            os.dup2(saved, 1)
            os.close(saved)

    return build


W1 = (Wrinkle((0.25, 0.0), 20, 16, 40, 4, 80), Wrinkle((-0.3, 0.3), 100, 14, 30, 3, 50))
W2 = (Wrinkle((0.3, -0.2), 60, 14, 50, 3.5, 70), Wrinkle((0.1, 0.35), 150, 12, 35, 3, 45))
W3 = (
    Wrinkle((0.15, 0.1), 110, 12, 45, 3.5, 60),
    Wrinkle((-0.2, -0.3), 35, 18, 60, 4, 100),
    Wrinkle((0.45, 0.4), 160, 10, 25, 2.5, 40),
)
W5 = (Wrinkle((0.2, 0.25), 40, 14, 40, 3.0, 75), Wrinkle((-0.35, -0.1), 95, 16, 50, 3.5, 110))
W4 = (Wrinkle((-0.1, 0.15), 75, 15, 45, 3.5, 90), Wrinkle((0.35, -0.25), 130, 13, 35, 3, 55))
W6 = (Wrinkle((0.3, 0.05), 15, 13, 40, 3.5, 85), Wrinkle((-0.25, -0.2), 120, 15, 45, 3.0, 60))
# (name, split, what, builder): held-out rows were never run while parameters were chosen
SEQUENCES = [
    (
        "sway+bend",
        "tuning",
        "astronaut 640x480, tilt/roll/zoom, bend 0.8 region, stretch",
        lambda n: make_sequence(640, 480, n, noise=1.0),
    ),
    (
        "wave 1/2 720p",
        "tuning",
        "coffee 1280x720, travelling wave 0.5 region 0-6 px, " "exposure, noise 2, occluder",
        lambda n: make_sequence(
            1280,
            720,
            2 * n,
            image="coffee",
            motion=wave_motion(6),
            wavelength=0.5,
            noise=2,
            exposure=0.2,
            occluder=(2 * n // 3, 2 * n // 3 + 40, False),
            seed=2,
        ),
    ),
    (
        "wave 1",
        "tuning",
        "chelsea 640x480, wave 1.0 region 0-4 px",
        lambda n: make_sequence(640, 480, n, image="chelsea", motion=wave_motion(4), wavelength=1.0, seed=3),
    ),
    (
        "wrinkles",
        "tuning",
        "astronaut 640x480, two shaded folds, mild bend",
        lambda n: make_sequence(640, 480, n, motion=smooth_motion(bend=1.0), wrinkles=W1, seed=4),
    ),
    (
        "fast+blur",
        "tuning",
        "gravel 640x480, up to 15 px/frame, 1-frame motion blur",
        lambda n: make_sequence(640, 480, n, image="gravel", motion=fast_motion(15), blur=1.0, seed=6),
    ),
    (
        "weave",
        "tuning",
        "fine weave over coffee 640x480, wave 0.5 region 0-4 px",
        lambda n: make_sequence(640, 480, n, image="weave:coffee", motion=wave_motion(4), wavelength=0.5, seed=7),
    ),
    (
        "low texture",
        "tuning",
        "astronaut at 10 % contrast 640x480, sway+bend",
        lambda n: make_sequence(640, 480, n, image="low:astronaut", seed=5),
    ),
    (
        "exposure+noise",
        "tuning",
        "retina 640x480, gain +-40 %, noise 3",
        lambda n: make_sequence(640, 480, n, image="retina", noise=3.0, exposure=0.4, seed=8),
    ),
    (
        "Blender cloth A",
        "tuning",
        "simulated cloth 480x360 (sphere push, wind), astronaut, lit",
        lambda n: _blender(0, "astronaut", 0.5, 60.0)(),
    ),
    (
        "wave 0.35+occl.",
        "held-out (seen)",
        "rocket 640x480, wave 0.35 region 0-5 px, exposure, " "occluder",
        lambda n: make_sequence(
            640,
            480,
            n,
            image="rocket",
            motion=wave_motion(5, speed=0.15),
            wavelength=0.35,
            exposure=0.25,
            noise=1.5,
            occluder=(n // 2, n // 2 + 30, False),
            seed=11,
        ),
    ),
    (
        "weave wrinkles",
        "held-out (seen)",
        "fine weave over astronaut 640x480, folds + wave 0.6",
        lambda n: make_sequence(
            640, 480, n, image="weave:astronaut", motion=wave_motion(3), wavelength=0.6, wrinkles=W2, seed=12
        ),
    ),
    (
        "fast brick",
        "held-out (seen)",
        "brick 640x480, up to 12 px/frame, blur, exposure",
        lambda n: make_sequence(
            640, 480, n, image="brick", motion=fast_motion(12, period=50), blur=1.0, exposure=0.2, seed=13
        ),
    ),
    (
        "low moon wave",
        "held-out (seen)",
        "moon (low contrast) 640x480, wave 0.6 region 0-4 px",
        lambda n: make_sequence(640, 480, n, image="moon", motion=wave_motion(4), wavelength=0.6, noise=1.5, seed=14),
    ),
    (
        "stretch",
        "held-out (seen)",
        "camera 640x480, 10 % stretch, strong tilts",
        lambda n: make_sequence(640, 480, n, image="camera", motion=smooth_motion(1.3, bend=2.0, stretch=0.1), seed=15),
    ),
    (
        "Blender cloth B",
        "held-out (seen)",
        "simulated cloth 480x360, coffee, harder push and wind",
        lambda n: _blender(3, "coffee", 0.7, 90.0)(),
    ),
    # written before the last choices of parameters and never run while they were made
    (
        "tissue+hand",
        "held-out (seen)",
        "immunohistochemistry 640x480, wave 0.7 region 0-5 px, "
        "exposure, noise 2, textured occluder (coins) crossing the anchor diagonally",
        lambda n: make_sequence(
            640,
            480,
            n,
            image="immunohistochemistry",
            motion=wave_motion(5, sway=1.2, speed=0.2),
            wavelength=0.7,
            noise=2.0,
            exposure=0.3,
            occluder=Occluder(n // 3, n // 3 + 40, (-1.6, -1.4), (1.4, 1.6), 0.4, "coins"),
            seed=21,
        ),
    ),
    (
        "page 720p+hand",
        "held-out (seen)",
        "printed page 1280x720, wave 0.4 region 0-4 px, noise 2, "
        "a large flat occluder rising over the region's left half",
        lambda n: make_sequence(
            1280,
            720,
            n,
            image="page",
            motion=wave_motion(4, speed=0.1),
            wavelength=0.4,
            noise=2.0,
            occluder=Occluder(n // 2, n // 2 + 35, (-0.7, 2.0), (-0.7, -2.0), 0.55),
            seed=22,
        ),
    ),
    (
        "coins folds",
        "held-out (seen)",
        "coins 640x480, three shaded folds, stretch, sway",
        lambda n: make_sequence(
            640, 480, n, image="coins", motion=smooth_motion(0.8, bend=1.5), wrinkles=W3, noise=1.5, seed=23
        ),
    ),
    (
        "weave camera fast",
        "held-out (seen)",
        "fine weave over camera 640x480, up to 10 px/frame, " "half-frame blur",
        lambda n: make_sequence(
            640, 480, n, image="weave:camera", motion=fast_motion(10, period=60), blur=0.5, seed=24
        ),
    ),
    (
        "low page wave",
        "held-out (seen)",
        "printed page at 10 % contrast 640x480, wave 0.45 region " "0-3 px, noise 1.5",
        lambda n: make_sequence(
            640, 480, n, image="low:page", motion=wave_motion(3, speed=0.16), wavelength=0.45, noise=1.5, seed=25
        ),
    ),
    (
        "cell exposure",
        "held-out (seen)",
        "cell 640x480, gain +-35 %, noise 2.5, tilts and bend",
        lambda n: make_sequence(
            640, 480, n, image="cell", noise=2.5, exposure=0.35, motion=smooth_motion(1.1, bend=2.5), seed=26
        ),
    ),
    (
        "Blender cloth C",
        "held-out (seen)",
        "simulated cloth 480x360, immunohistochemistry, push " "and wind of other strengths, another path",
        lambda n: _blender(7, "immunohistochemistry", 0.6, 75.0)(),
    ),
    # three more, written after the last choice of parameters and before any run of them
    (
        "chelsea 720p+hand",
        "held-out (seen)",
        "chelsea 1280x720, wave 0.6 region 0-5 px, exposure, " "noise 2, a flat occluder crossing below the anchor",
        lambda n: make_sequence(
            1280,
            720,
            n,
            image="chelsea",
            motion=wave_motion(5, speed=0.14),
            wavelength=0.6,
            noise=2.0,
            exposure=0.25,
            occluder=Occluder(n // 3, n // 3 + 45, (-1.8, 0.5), (1.8, 0.3), 0.4),
            seed=41,
        ),
    ),
    (
        "gravel folds fast",
        "held-out (seen)",
        "gravel 640x480, up to 8 px/frame, half-frame blur, " "two shaded folds",
        lambda n: make_sequence(
            640, 480, n, image="gravel", motion=fast_motion(8, period=70), blur=0.5, wrinkles=W4, seed=42
        ),
    ),
    (
        "retina stretch",
        "held-out (seen)",
        "retina 640x480, 8 % stretch, tilts, bend, gain +-30 %, " "noise 2",
        lambda n: make_sequence(
            640,
            480,
            n,
            image="retina",
            noise=2.0,
            exposure=0.3,
            motion=smooth_motion(1.2, bend=2.0, stretch=0.08),
            seed=43,
        ),
    ),
    # two more, written after the held-out rows above had been run once (Blender cloth C then
    # showed a frame lost in plain view, which led to the search of the same frame before a
    # loss) and before that change was run on anything
    (
        "Blender cloth D",
        "held-out (seen)",
        "simulated cloth 480x360, chelsea, push and wind of other " "strengths, another path",
        lambda n: _blender(11, "chelsea", 0.55, 70.0)(),
    ),
    (
        "rocket folds exposure",
        "held-out (seen)",
        "rocket 640x480, two shaded folds, gain +-30 %, " "noise 2, tilts and bend",
        lambda n: make_sequence(
            640,
            480,
            n,
            image="rocket",
            motion=smooth_motion(1.0, bend=1.5),
            wrinkles=W5,
            exposure=0.3,
            noise=2.0,
            seed=51,
        ),
    ),
    # four more, written before any change to the tracker that followed the runs above, and
    # never run while those changes were made (new textures, wavelength, folds, paths)
    (
        "grass wave 0.3",
        "held-out",
        "grass 640x480, wave 0.3 region 0-4 px, noise 1.5",
        lambda n: make_sequence(
            640, 480, n, image="grass", motion=wave_motion(4, sway=0.9, speed=0.18), wavelength=0.3, noise=1.5, seed=61
        ),
    ),
    (
        "text folds exposure",
        "held-out",
        "printed text 640x480, two shaded folds, gain +-30 %, " "noise 2, tilts and bend",
        lambda n: make_sequence(
            640,
            480,
            n,
            image="text",
            motion=smooth_motion(0.9, bend=1.2),
            wrinkles=W6,
            exposure=0.3,
            noise=2.0,
            seed=62,
        ),
    ),
    (
        "low chelsea fast",
        "held-out",
        "chelsea at 10 % contrast 640x480, up to 9 px/frame, " "half-frame blur",
        lambda n: make_sequence(640, 480, n, image="low:chelsea", motion=fast_motion(9, period=55), blur=0.5, seed=63),
    ),
    (
        "astronaut 720p exposure",
        "held-out",
        "astronaut 1280x720, wave 0.55 region 0-5 px, " "gain +-30 %, noise 2",
        lambda n: make_sequence(
            1280,
            720,
            n,
            image="astronaut",
            motion=wave_motion(5, speed=0.13),
            wavelength=0.55,
            noise=2.0,
            exposure=0.3,
            seed=64,
        ),
    ),
]


def _progress(what):
    t0 = time.perf_counter()

    def report(i, n):
        if i % 30 == 0 or i == n:
            print(f"  {what}: {i}/{n} frames, {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

    return report


def track(cls, frames, region, anchor, K):
    tr = cls(frames[0], region, anchor, K)
    res, times = [tr.first], []
    for f in frames[1:]:
        t0 = time.perf_counter()
        res.append(tr.step(f))
        times.append(time.perf_counter() - t0)
    return tr, res, 1000 * float(np.median(times)) if times else 0.0


def local_truth(seq, t, radius=16.0, k=5):
    """Rotation of the anchor's neighbourhood from exact positions (plane homography composed
    with the affine motion of a k x k grid around the anchor)."""
    lin = np.linspace(-0.7, 0.7, k) * radius
    gx, gy = np.meshgrid(lin, lin)
    P = np.asarray(seq.anchor) + np.c_[gx.ravel(), gy.ravel()]
    H = local_homography(seq.homographies[t], P, seq.forward(P, float(t)))
    return rotation_from_homography(H, seq.K)


def score(seq, res):
    vis = np.asarray(seq.visible if seq.visible is not None else np.ones(len(res), bool))
    e = np.array([np.linalg.norm(r.anchor - a) if not r.lost else np.nan for r, a in zip(res, seq.anchors)])
    ev = e[vis]
    n = len(e)
    late, early = np.nanmean(e[max(n - 20, 0) :]), np.nanmean(e[20:40]) if n > 40 else np.nan
    return dict(
        mean=float(np.nanmean(ev)) if np.any(np.isfinite(ev)) else np.nan,
        max=float(np.nanmax(ev)) if np.any(np.isfinite(ev)) else np.nan,
        lost_visible=int(sum(r.lost for r, v in zip(res, vis) if v)),
        lost=int(sum(r.lost for r in res)),
        drift=float(late / max(early, 1e-9)),
        late=float(late),
        err=e,
    )


def run_sequence(name, split, what, build, n):
    t0 = time.perf_counter()
    print(f"{name} ({split}): rendering", file=sys.stderr, flush=True)
    seq = build(n)
    print(
        f"{name}: {len(seq.frames)} frames in {time.perf_counter() - t0:.0f} s; tracking", file=sys.stderr, flush=True
    )
    row = dict(
        name=name,
        split=split,
        what=what,
        frames=len(seq.frames),
        size=f"{seq.frames[0].shape[1]}x{seq.frames[0].shape[0]}",
    )
    for label, cls in TRACKERS:
        tr, res, ms = track(cls, seq.frames, seq.region, seq.anchor, seq.K)
        sc = score(seq, res)
        sc["ms"] = ms
        if label == "cloth" and getattr(seq, "forward", None) is not None:
            ang = []
            for t, r in enumerate(res):
                if r.lost or r.rotation is None:
                    continue
                try:
                    ang.append(rotation_angle_deg(r.rotation, local_truth(seq, t)))
                except DegenerateHomography:
                    pass
            sc["deg"] = (float(np.mean(ang)), float(np.max(ang))) if ang else (np.nan, np.nan)
            sc["radius"] = tr.patch.radius if tr.patch is not None else 0.0
        row[label] = sc
    return row, seq


def real_clips():
    """(name, frames, region, anchor): real footage that ships with installed packages."""
    import cv2
    import imageio.v3 as iio
    import skimage
    from skimage import data

    clips = []
    gif = os.path.join(os.path.dirname(skimage.__file__), "data", "no_time_for_that_tiny.gif")
    if os.path.isfile(gif):
        fr = iio.imread(gif, index=None)[..., :3][..., ::-1]
        up = [
            cv2.resize(np.ascontiguousarray(f), (f.shape[1] * 8, f.shape[0] * 8), interpolation=cv2.INTER_CUBIC)
            for f in fr
        ]
        clips.append(("person (GIF, 14x25 x8)", up, (16, 80, 96, 160), (56.0, 120.0)))
    left, right, _ = data.stereo_motorcycle()
    pair = [np.ascontiguousarray(left[..., ::-1]), np.ascontiguousarray(right[..., ::-1])]
    clips.append(("motorcycle stereo pair", pair, (360, 170, 520, 330), (440.0, 250.0)))
    return clips


def forward_backward(cls, frames, region, anchor):
    from jewel_mirror.tracking.homography import default_intrinsics

    h, w = frames[0].shape[:2]
    K = default_intrinsics(w, h)
    _, fwd, ms = track(cls, frames, region, anchor, K)
    last = fwd[-1]
    lost = sum(r.lost for r in fwd)
    if last.lost:
        return dict(fb=np.nan, fb0=np.nan, lost=lost, ms=ms)
    dx, dy = last.anchor - np.asarray(anchor)
    x0, y0, x1, y1 = region
    reg = (max(x0 + dx, 0), max(y0 + dy, 0), min(x1 + dx, w), min(y1 + dy, h))
    try:
        _, bwd, _ = track(cls, frames[::-1], reg, tuple(last.anchor), K)
    except Exception as e:  # noqa: BLE001 - reported in the table
        return dict(fb=np.nan, fb0=np.nan, lost=lost, ms=ms, note=str(e))
    bwd = bwd[::-1]
    lost += sum(r.lost for r in bwd)
    d = [np.linalg.norm(f.anchor - b.anchor) for f, b in zip(fwd, bwd) if not f.lost and not b.lost]
    fb0 = np.linalg.norm(bwd[0].anchor - np.asarray(anchor)) if not bwd[0].lost else np.nan
    return dict(fb=float(np.mean(d)) if d else np.nan, fb0=float(fb0), lost=lost, ms=ms)


def end_to_end(seq, vid=None):
    """The command line on an mp4 file: decode (prefetch thread) + track + write, frames/s."""
    from jewel_mirror.tracking import cli

    d = tempfile.mkdtemp()
    vid = vid or write_video(seq.frames, os.path.join(d, "clip.mp4"))
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    reg = ",".join(str(int(v)) for v in seq.region)
    args = p.parse_args(
        [
            vid,
            "--region",
            reg,
            "--anchor",
            f"{seq.anchor[0]},{seq.anchor[1]}",
            "--out",
            os.path.join(d, "A.json"),
            "--quiet",
        ]
    )
    t0 = time.perf_counter()
    rc = cli.run(args)
    el = time.perf_counter() - t0
    return len(seq.frames) / el, rc, len(seq.frames)


STAGES = [
    "prediction (Lucas-Kanade flow of the vertices)",
    "mesh refinement (analysis by synthesis)",
    "anchor patches (local refinement)",
    "orientation (homography, rotation)",
    "tracker start (first frame)",
    "writing ANCHORS.json (document, check, file)",
]
"""The stages :func:`stage_times` clocks; the first four make up a frame."""


def stage_times(seq, repeat=1):
    """Where a frame's time goes on the command line at 1280x720 (:func:`end_to_end`, the
    same code, with a clock around each stage): ms per frame and share of the whole run.
    Decoding and the grey conversion run on the prefetch thread (timed apart, alone)."""
    import jewel_mirror.tracking.anchors as anchors_mod
    import jewel_mirror.tracking.cloth as cloth_mod
    import jewel_mirror.tracking.local as local_mod
    from jewel_mirror.tracking.video import VideoReader

    d = tempfile.mkdtemp()
    vid = write_video(seq.frames, os.path.join(d, "clip.mp4"))
    n = len(seq.frames)
    t0 = time.perf_counter()
    with VideoReader(vid) as r:
        for f in r:
            cloth_mod.to_gray8(f)
    decode = time.perf_counter() - t0
    spent, cpu = {}, {}
    saved = []

    def clock(owner, name, label):
        f = getattr(owner, name)
        saved.append((owner, name, f))

        def timed(*a, **k):
            t, c = time.perf_counter(), time.thread_time()
            try:
                return f(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t
                cpu[label] = cpu.get(label, 0.0) + time.thread_time() - c

        setattr(owner, name, timed)

    clock(cloth_mod.ClothTracker, "_predict", STAGES[0])
    clock(cloth_mod.ClothTracker, "_refine", STAGES[1])
    clock(local_mod.PatchLadder, "refine", STAGES[2])
    clock(cloth_mod.ClothTracker, "_result", STAGES[3])
    clock(cloth_mod.ClothTracker, "__init__", STAGES[4])
    clock(cloth_mod.ClothTracker, "step", "a frame")
    clock(anchors_mod, "write_anchors", STAGES[5])
    clock(anchors_mod, "build_document", STAGES[5])
    try:
        best = None
        for _ in range(repeat):
            spent.clear()
            cpu.clear()
            c0 = time.process_time()
            fps, rc, _ = end_to_end(seq, vid)
            used = time.process_time() - c0
            if best is None or fps > best[0]:
                best = (fps, rc, dict(spent), dict(cpu), used)
    finally:
        for owner, name, f in reversed(saved):
            setattr(owner, name, f)
    fps, rc, spent, cpu, used = best
    whole = n / fps

    def table(t, total):
        frame = t.get("a frame", 0.0)
        parts = sum(t.get(k, 0.0) for k in STAGES[:4])
        once = sum(t.get(k, 0.0) for k in STAGES[4:])
        rows = [t.get(k, 0.0) for k in STAGES[:4]] + [frame - parts] + [t.get(k, 0.0) for k in STAGES[4:]]
        return rows + [total - frame - once, total]

    names = STAGES[:4] + ["rest of a frame (blank test, fold test, bookkeeping)"] + STAGES[4:]
    names += ["rest of the run (opening the video, waiting for frames; CPU: the decoding thread)", "whole run"]
    lines = [
        f"1280x720, {n} frames, end to end {fps:.1f} frames/s (exit code {rc}), the fastest of {repeat} "
        f"run(s); decoding + grey alone {1000 * decode / n:.2f} ms a frame (on the prefetch thread)",
        "",
        "| stage | ms a frame (wall) | share | ms a frame (CPU) | share |",
        "|---|---|---|---|---|",
    ]
    for k, w, c in zip(names, table(spent, whole), table(cpu, used)):
        lines.append(
            f"| {k} | {1000 * w / n:.2f} | {100 * w / whole:.0f} % | {1000 * c / n:.2f} | {100 * c / used:.0f} % |"
        )
    return "\n".join(lines)


def rigid_rows(n):
    """The rigid wrist tracker (cylinder): points + silhouette, on the tuned synthetic wrist and
    on a held-out wrist (other radius, twist, tilt, noise and texture phase)."""
    from jewel_mirror.tracking.rigid import CylinderTracker
    from jewel_mirror.tracking.synthetic import make_cylinder_sequence

    rows = []
    cases = [
        ("wrist 320x240", "tuning", dict(width=320, height=240)),
        ("wrist 640x480", "tuning", dict(width=640, height=480)),
        (
            "wrist 640x480 r35 twist 35",
            "held-out (seen)",
            dict(width=640, height=480, radius=35.0, twist=35.0, tilt=12.0, noise=2.0, seed=9, depth=450.0),
        ),
        (
            "wrist 480x360 r28 twist 30",
            "held-out (seen)",
            dict(width=480, height=360, radius=28.0, twist=30.0, tilt=15.0, noise=2.5, seed=31, depth=380.0),
        ),
        (
            "wrist 400x300 r32 twist 40",
            "held-out",
            dict(width=400, height=300, radius=32.0, twist=40.0, tilt=10.0, noise=1.5, seed=71, depth=420.0),
        ),
    ]
    for name, split, kw in cases:
        s = make_cylinder_sequence(n_frames=n, **kw)
        for sil in (False, True):
            tr = CylinderTracker(s.frames[0], s.region, s.anchor, s.K, s.radius, silhouette=sil)
            res, times = [tr.first], []
            for f in s.frames[1:]:
                t0 = time.perf_counter()
                res.append(tr.step(f))
                times.append(time.perf_counter() - t0)
            err = np.array([np.linalg.norm(r.anchor - a) if not r.lost else np.nan for r, a in zip(res, s.anchors)])
            ang = np.array(
                [rotation_angle_deg(r.rotation, R) if not r.lost else np.nan for r, R in zip(res, s.rotations)]
            )
            rows.append(
                (
                    name,
                    split,
                    "points+silhouette" if sil else "points only",
                    np.nanmean(err),
                    np.nanmax(err),
                    np.nanmean(ang),
                    np.nanmax(ang),
                    1000 * np.median(times),
                    sum(r.lost for r in res),
                )
            )
            print(
                f"rigid {name} {rows[-1][2]}: {rows[-1][3]:.3f}/{rows[-1][4]:.3f} px, "
                f"{rows[-1][5]:.2f}/{rows[-1][6]:.2f} deg",
                file=sys.stderr,
                flush=True,
            )
    return rows


def _f(v, nd=2):
    return "-" if v is None or not np.isfinite(v) else f"{v:.{nd}f}"


def _row(r) -> str:
    c, e, k = r["cloth"], r["ECC patch"], r["LK point"]
    drift_ok = c["drift"] <= GOAL_DRIFT or c["late"] <= DRIFT_FLOOR
    goals = [c["mean"] <= GOAL_MEAN, c["max"] <= GOAL_MAX, drift_ok, c["lost_visible"] == 0]
    worse = [f"{lb} {m}" for lb, p in (("ECC", e), ("LK", k)) for m in ("mean", "max") if not c[m] < p[m]]
    miss = [w for w, ok in zip(("mean", "max", "drift", "lost"), goals) if not ok]
    deg = c.get("deg") or (None, None)
    return (
        f"| {r['name']} ({r['size']}) | {r['split']} | {r['frames']} | "
        f"{_f(c['mean'], 3)} / {_f(c['max'])} | {c['lost_visible']} | "
        f"{_f(c['drift'])} | {_f(deg[0], 1)} / {_f(deg[1], 1)} | "
        f"{_f(e['mean'], 3)} / {_f(e['max'])} ({e['lost_visible']} lost) | "
        f"{_f(k['mean'], 3)} / {_f(k['max'])} ({k['lost_visible']} lost) | "
        f"{_f(c['ms'], 1)} / {_f(e['ms'], 1)} / {_f(k['ms'], 1)} | "
        f"{'met' if not miss else 'missed: ' + ', '.join(miss)} | "
        f"{'yes' if not worse else 'no: ' + ', '.join(worse)} |"
    )


HEAD = (
    "| sequence | split | frames | cloth mean / max | lost | drift | deg | ECC patch "
    "mean / max | LK point mean / max | ms cloth / ECC / LK | goals | beats peers |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def render_section(results) -> str:
    """The README section of a run's results (:func:`publish`): the sequences the tracker was
    tuned on or that were looked at while it was (``held-out (seen)``), then, in a table of
    their own, the held-out sequences never run while it was tuned; the real clips, the end
    to end figure, the rigid wrist."""
    rows, real = results.get("rows", []), results.get("real", [])
    e2e, rigid = results.get("e2e"), results.get("rigid", [])
    fresh = [r for r in rows if r["split"] == "held-out"]
    out = [
        f"`{results.get('command', 'benchmarks/bench_tracking.py')}`; " f"{results.get('machine', '')}",
        "",
        "Anchor error in pixels over the frames where the anchor is visible (mean / max); "
        "*lost* = frames reported lost while the anchor is visible; *drift* = mean error of "
        "the last 20 frames / frames 20-40 (not judged below "
        f"{DRIFT_FLOOR} px); *deg* = local orientation error mean / max; ms = median per "
        "frame, tracking alone, this run. Goals (cloth): mean <= "
        f"{GOAL_MEAN}, max <= {GOAL_MAX}, drift <= {GOAL_DRIFT}, no lost visible frame; "
        "*beats* = lower mean and lower max than both peers (else the peer and the figure that "
        "is not beaten; why: `docs/tracking.md`, where it fails). *held-out (seen)*: held out "
        "once, since looked at while the tracker was changed.",
        "",
        HEAD,
    ]
    out += [_row(r) for r in rows if r["split"] != "held-out"]
    if fresh:
        out += [
            "",
            "Held-out sequences, never run while the tracker was changed (reported " "apart; same columns):",
            "",
            HEAD,
        ] + [_row(r) for r in fresh]
    if real:
        out += [
            "",
            "Real clips (shipped inside scikit-image; no ground truth): forward-backward "
            "distance in pixels of the clip as tracked (mean over the clip / at its first "
            "frame), and lost frames over both passes. Goal (cloth): mean <= 0.5, no lost "
            "frame.",
            "",
            "| clip | frames | cloth FB mean / first | lost | ECC patch FB mean / first | lost "
            "| LK point FB mean / first | lost |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, nf, res in real:
            res = dict(res)
            cells = " | ".join(
                f"{_f(res[lb]['fb'], 3)} / {_f(res[lb]['fb0'], 3)} | {res[lb]['lost']}" for lb, _ in TRACKERS
            )
            out.append(f"| {name} | {nf} | {cells} |")
    if e2e:
        out += [
            "",
            f"End to end at 1280x720 (the command line on an mp4 file: decode in a "
            f"prefetch thread, track, write ANCHORS.json), 2 cores: **{e2e[0]:.1f} "
            f"frames/s** (goal >= 30; exit code {e2e[1]}; {e2e[2]} frames).",
        ]
    if rigid:
        out += [
            "",
            "Rigid wrist (cylinder tracker), anchor px and rotation deg, mean / max:",
            "",
            "| wrist | split | model | anchor mean / max | rotation mean / max | ms " "| lost |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in rigid:
            out.append(
                f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.3f} / {r[4]:.3f} | "
                f"{r[5]:.2f} / {r[6]:.2f} | {r[7]:.1f} | {r[8]} |"
            )
    return "\n".join(out)


def plot(rows, path, wave):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no plot")
        return
    fig, ax = plt.subplots(1, 2, figsize=(13, 5))
    colours = {"cloth": "tab:red", "ECC patch": "tab:blue", "LK point": "tab:green"}
    for r in rows:
        for lb, _ in TRACKERS:
            c = r[lb]
            ax[0].scatter(
                c["ms"], max(c["mean"], 1e-3), color=colours[lb], marker="o" if r["split"] == "tuning" else "*", s=30
            )
        ax[0].annotate(r["name"], (r["cloth"]["ms"], max(r["cloth"]["mean"], 1e-3)), fontsize=6)
    for lb, c in colours.items():
        ax[0].scatter([], [], color=c, label=lb)
    ax[0].scatter([], [], color="k", marker="*", label="held-out")
    ax[0].axhline(GOAL_MEAN, color="grey", ls="--")
    ax[0].set_xscale("log")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("ms / frame (median, tracking alone)")
    ax[0].set_ylabel("mean anchor error (px, visible frames)")
    ax[0].set_title("error against time, every sequence")
    ax[0].legend(fontsize=7)
    if wave is not None:
        for lb, _ in TRACKERS:
            ax[1].plot(wave[lb], color=colours[lb], label=lb, lw=0.8)
        ax[1].set_yscale("log")
        ax[1].set_xlabel("frame")
        ax[1].set_ylabel("anchor error (px)")
        ax[1].set_title("1280x720 travelling wave (0.5 region, 0-6 px)")
        ax[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print("plot:", path)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--split",
        choices=["tuning", "held-out (seen)", "held-out", "all"],
        default="all",
        help="only the sequences of this split (held-out: those " "never run while the tracker was changed)",
    )
    ap.add_argument("--quick", action="store_true", help="fewer frames (no README update)")
    ap.add_argument("--only", default="", help="comma-separated sequence names")
    ap.add_argument("--out", default=os.path.join(HERE, "out"))
    ap.add_argument("--no-readme", action="store_true")
    ap.add_argument("--report-only", action="store_true", help="write the README section again from the saved results")
    ap.add_argument(
        "--stages",
        type=int,
        default=0,
        metavar="RUNS",
        help="only where a 1280x720 frame's time goes end to end (the fastest of RUNS runs; no README update)",
    )
    a = ap.parse_args(argv)
    if a.stages:
        build = next(b for name, _, _, b in SEQUENCES if name == "wave 1/2 720p")
        print(stage_times(build(60 if a.quick else 150), a.stages))
        return 0
    if a.report_only:
        from readme import report_only

        return report_only(SECTION, render_section)
    os.makedirs(a.out, exist_ok=True)
    n = 60 if a.quick else 150
    rows, wave = [], None
    e2e = None
    only = {s.strip() for s in a.only.split(",") if s.strip()}
    for name, split, what, build in SEQUENCES:
        if (a.split != "all" and split != a.split) or (only and name not in only):
            continue
        row, seq = run_sequence(name, split, what, build, n)
        rows.append(row)
        c = row["cloth"]
        print(
            f"{name:18} {split:8} cloth {c['mean']:.3f}/{c['max']:.2f} "
            f"lost {c['lost_visible']} drift {c['drift']:.2f} | ECC "
            f"{row['ECC patch']['mean']:.3f}/{row['ECC patch']['max']:.2f} | LK "
            f"{row['LK point']['mean']:.3f}/{row['LK point']['max']:.2f} | ms "
            f"{c['ms']:.1f}",
            flush=True,
        )
        if name == "wave 1/2 720p":
            wave = {lb: [float(v) for v in row[lb]["err"]] for lb, _ in TRACKERS}
            print("end to end at 1280x720", file=sys.stderr, flush=True)
            e2e = end_to_end(seq)
        for lb, _ in TRACKERS:
            row[lb].pop("err")
        del seq
    real = []
    if a.split in ("all", "held-out") and not only:
        for name, frames, region, anchor in real_clips():
            res = {lb: forward_backward(cls, frames, region, anchor) for lb, cls in TRACKERS}
            real.append((name, len(frames), res))
            print(
                f"real {name}: "
                + ", ".join(
                    f"{lb} FB {_f(r['fb'], 3)}/{_f(r['fb0'], 3)} " f"lost {r['lost']}" for lb, r in res.items()
                ),
                flush=True,
            )
    rigid = rigid_rows(30 if a.quick else 90) if a.split == "all" and not only else []
    results = dict(
        command="nice -n 10 .venv/bin/python benchmarks/bench_tracking.py",
        rows=rows,
        real=real,
        e2e=e2e,
        rigid=rigid,
        wave=wave,
    )
    plot(rows, os.path.join(a.out, "bench_tracking.png"), wave)
    if a.split == "all" and not a.quick and not only and not a.no_readme:
        from readme import publish

        print("\n" + publish(SECTION, results, render_section))
    else:
        print("\n" + render_section(json.loads(json.dumps(results, default=float))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
