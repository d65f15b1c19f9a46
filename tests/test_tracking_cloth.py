# SPDX-License-Identifier: GPL-3.0-or-later
"""Cloth tracker: the anchor follows a bend shorter than the region, "lost" means the cloth is
not visible (a real clip, a mesh pushed hard on a clean image, a cut to another scene), stiff
regions (24 px, at the frame border, texture-less), the peers the benchmark measures."""

import argparse
import os

import numpy as np
import pytest

from jewel_mirror.tracking import cli
from jewel_mirror.tracking.cloth import ClothTracker, NotEnoughTexture, TrackerOptions
from jewel_mirror.tracking.peers import EccPatchTracker, LkPointTracker
from jewel_mirror.tracking.synthetic import Wrinkle, make_sequence, wave_motion, write_video


def track(seq, cls=ClothTracker, frames=None, **kw):
    frames = seq.frames if frames is None else frames
    tr = cls(frames[0], seq.region, seq.anchor, seq.K, **kw)
    return tr, [tr.first] + [tr.step(f) for f in frames[1:]]


def errors(res, seq):
    return np.array([np.linalg.norm(r.anchor - a) if not r.lost else np.nan for r, a in zip(res, seq.anchors)])


def sane(res):
    for r in res:
        if r.lost:
            assert r.anchor is None and r.rotation is None and r.confidence == 0.0
        else:
            assert np.all(np.isfinite(r.anchor)) and 0.0 <= r.confidence <= 1.0
            if r.rotation is not None:
                assert np.allclose(r.rotation @ r.rotation.T, np.eye(3), atol=1e-6)


def wave_sequence(width, height, n, image):
    """A travelling wave of half the region's width, 0-6 px, over a swaying print of ``image``
    (noise 2, exposure drifting by 20 %)."""
    return make_sequence(
        width,
        height,
        n,
        image=image,
        motion=wave_motion(6, amplitude_period=n),
        wavelength=0.5,
        noise=2.0,
        exposure=0.2,
        seed=2,
    )


@pytest.fixture(scope="module")
def wave():
    """The travelling wave over a photograph, 640x480."""
    return wave_sequence(640, 480, 45, "astronaut")


def never_lost(seq, **kw):
    """The anchor's error per frame (px) of a run that is never lost."""
    _, res = track(seq, **kw)
    sane(res)
    e = errors(res, seq)
    assert not np.isnan(e).any()
    return e


def test_anchor_follows_a_bend_shorter_than_the_region(wave):
    e = never_lost(wave)
    assert e.mean() < 0.3 and e.max() < 1.0
    # the mesh vertex alone follows the sway, not the bend: several times the error
    _, mesh_only = track(wave, options=TrackerOptions(patch_radius=0))
    assert np.nanmean(errors(mesh_only, wave)) > 3 * e.mean()


def test_an_anchor_on_a_highlight_that_saturates_is_placed_by_the_texture_around_it():
    """The anchor on a cup's white rim: as the exposure rises the rim and the anchor's whole
    neighbourhood clip to white, every rung of the ladder is starved, and the reserve patch
    (twice as wide) places the anchor from the texture above and below the rim."""
    s = wave_sequence(1280, 720, 40, "coffee")
    e = never_lost(s)
    # measured: 0.27 mean, 0.72 max; without the reserve (the mesh's anchor while the rungs
    # are starved) 0.56 and 1.12
    assert e.mean() < 0.35 and e.max() < 0.9
    _, without = track(s, options=TrackerOptions(patch_reserve=0))
    assert np.nanmean(errors(without, s)) > 1.5 * e.mean()


def test_orientation_follows_the_local_motion(wave):
    from jewel_mirror.tracking.cloth import local_homography
    from jewel_mirror.tracking.homography import rotation_angle_deg, rotation_from_homography

    _, res = track(wave)
    lin = np.linspace(-11.2, 11.2, 5)
    gx, gy = np.meshgrid(lin, lin)
    P = np.asarray(wave.anchor) + np.c_[gx.ravel(), gy.ravel()]
    local, plane = [], []
    for t in range(0, 45, 4):
        truth = rotation_from_homography(local_homography(wave.homographies[t], P, wave.forward(P, float(t))), wave.K)
        local.append(rotation_angle_deg(res[t].rotation, truth))
        plane.append(rotation_angle_deg(truth, wave.rotations[t]))
    # the bend turns the neighbourhood by several degrees; the estimate is nearer to that
    # local rotation than the plane's rotation is (measured: 2.4 against 3.0 deg mean)
    assert max(plane) > 4.0 and np.mean(local) < 0.9 * np.mean(plane)


def test_mesh_pushed_hard_on_a_clean_image_is_not_lost():
    s = make_sequence(320, 240, 24, seed=1)
    tr = ClothTracker(s.frames[0], s.region, s.anchor, s.K)
    res = [tr.first]
    rng = np.random.default_rng(0)
    for i, f in enumerate(s.frames[1:], 1):
        if i in (6, 14):  # fold the mesh: vertices thrown by up to +-12 px
            tr.V = tr.V + rng.uniform(-12, 12, tr.V.shape)
        res.append(tr.step(f))
    sane(res)
    assert not any(r.lost for r in res)
    e = errors(res, s)
    assert np.max(e[8:14]) < 0.5 and np.max(e[16:]) < 0.5


def test_a_mesh_thrown_off_the_cloth_is_found_again_in_the_same_frame():
    s = make_sequence(320, 240, 16, seed=2)
    tr = ClothTracker(s.frames[0], s.region, s.anchor, s.K)
    res = [tr.first]
    for i, f in enumerate(s.frames[1:], 1):
        if i == 8:  # the whole mesh a region's width away: nothing there agrees
            tr.V = tr.V + [0.8 * (s.region[2] - s.region[0]), 0.0]
        res.append(tr.step(f))
    sane(res)
    assert not any(r.lost for r in res), [r.note for r in res]
    assert "found again" in res[8].note
    assert np.max(errors(res, s)[8:]) < 0.5


def benchmark_sequence(name: str, n: int):
    """The tracking benchmark's sequence ``name`` (benchmarks/bench_tracking.py), ``n`` frames."""
    import sys
    from pathlib import Path

    bench = str(Path(__file__).resolve().parents[1] / "benchmarks")
    sys.path.insert(0, bench)
    try:
        import bench_tracking
    finally:
        sys.path.remove(bench)
    return next(build for nm, _, _, build in bench_tracking.SEQUENCES if nm == name)(n)


def test_a_print_washed_out_after_an_occluder_is_not_turned_by_a_few_vertices():
    """The benchmark's bright cell print: a textured occluder crosses the anchor, then a 30 %
    exposure drift washes the print out, and only a few vertices' flow can be trusted. The
    mesh must go on as the cloth moved, not turn with those few (it drifted 9 px before)."""
    s = benchmark_sequence("tissue+hand", 120)
    _, res = track(s)
    sane(res)
    seen = np.asarray(s.visible)
    assert not any(r.lost for r, v in zip(res, seen) if v)
    e = errors(res, s)[seen]
    assert np.nanmax(e[-30:]) < 1.0 and np.nanmean(e) < 0.3


def test_folds_and_shading_never_read_as_lost():
    s = make_sequence(
        320, 240, 40, wrinkles=(Wrinkle((0.2, 0.0), 30, 8, 30, 4, 40), Wrinkle((-0.3, 0.2), 120, 6, 20, 3, 30)), seed=3
    )
    _, res = track(s, options=TrackerOptions(smoothness=0.002))  # a soft, easily folded mesh
    sane(res)
    assert not any(r.lost for r in res)


def real_clip():
    """The one real video inside the installed packages: scikit-image's GIF of a person
    (14 x 25 pixels, 24 frames), enlarged 8 times; the region on the clothing."""
    import cv2
    import imageio.v3 as iio
    import skimage

    gif = os.path.join(os.path.dirname(skimage.__file__), "data", "no_time_for_that_tiny.gif")
    fr = iio.imread(gif, index=None)[..., :3][..., ::-1]
    return [
        cv2.resize(np.ascontiguousarray(f), (f.shape[1] * 8, f.shape[0] * 8), interpolation=cv2.INTER_CUBIC) for f in fr
    ]


def test_real_clip_is_never_lost_and_comes_back():
    frames = real_clip()
    region, anchor = (16, 80, 96, 160), (56.0, 120.0)
    tr = ClothTracker(frames[0], region, anchor)
    fwd = [tr.first] + [tr.step(f) for f in frames[1:]]
    sane(fwd)
    assert not any(r.lost for r in fwd), [r.note for r in fwd if r.lost]
    last = fwd[-1].anchor
    d = last - np.asarray(anchor)
    back = ClothTracker(
        frames[-1], (region[0] + d[0], region[1] + d[1], region[2] + d[0], min(region[3] + d[1], 200)), tuple(last)
    )
    bwd = [back.first] + [back.step(f) for f in frames[-2::-1]]
    assert not any(r.lost for r in bwd)
    assert np.linalg.norm(bwd[-1].anchor - np.asarray(anchor)) < 1.0  # 1/8 of a GIF pixel


def test_cut_to_another_scene_is_lost_then_redetected():
    s = make_sequence(320, 240, 40, cut=(12, 21), seed=4)
    _, res = track(s)
    sane(res)
    lost = np.array([r.lost for r in res])
    assert lost[12:22].all() and not lost[:12].any()
    assert not lost[24:].any()  # the cloth is found again within a few frames
    assert np.nanmax(errors(res, s)[24:]) < 0.5


@pytest.mark.parametrize("where", ["small", "border"])
def test_stiff_regions(where):
    if where == "small":  # 24 x 24 pixels
        s = make_sequence(320, 240, 30, region=(150, 110, 174, 134), anchor=(162, 122), seed=5)
    else:  # touching the left and top frame borders
        s = make_sequence(320, 240, 30, region=(0, 0, 100, 80), anchor=(30, 30), seed=6)
    _, res = track(s)
    sane(res)
    e = errors(res, s)
    assert not np.isnan(e).any() and e.max() < 1.5


def test_texture_less_region_is_refused_at_the_start(tmp_path, capsys):
    s = make_sequence(320, 240, 4, image="flat", noise=2.0)
    with pytest.raises(NotEnoughTexture, match="cannot track: not enough texture"):
        ClothTracker(s.frames[0], s.region, s.anchor, s.K)
    path = write_video(s.frames, str(tmp_path / "flat.avi"))
    out = tmp_path / "ANCHORS.json"
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    reg = ",".join(str(int(v)) for v in s.region)
    args = p.parse_args(
        [path, "--region", reg, "--anchor", f"{s.anchor[0]},{s.anchor[1]}", "--out", str(out), "--quiet"]
    )
    assert cli.run(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --region: cannot track")
    assert not out.exists()


def test_low_contrast_print_is_tracked_not_refused():
    s = make_sequence(320, 240, 20, image="low:astronaut", seed=7)
    _, res = track(s)
    assert np.nanmax(errors(res, s)) < 0.6


@pytest.mark.parametrize("cls", [EccPatchTracker, LkPointTracker])
def test_peers_track_a_gentle_sequence(cls):
    s = make_sequence(320, 240, 20, seed=8)
    _, res = track(s, cls)
    e = errors(res, s)
    assert not np.isnan(e).any() and e.mean() < 1.0
