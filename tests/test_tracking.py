# SPDX-License-Identifier: GPL-3.0-or-later
"""Tracking: accuracy on short synthetic sequences, stiff cases, ANCHORS.json, CLI errors."""

import argparse
import json
import os

import cv2
import numpy as np
import pytest

from jewel_mirror.domain.errors import JewelError
from jewel_mirror.tracking import cli
from jewel_mirror.tracking.anchors import read_anchors, validate
from jewel_mirror.tracking.cloth import TrackerOptions, track_frames
from jewel_mirror.tracking.homography import (
    DegenerateHomography,
    fit_homography,
    quaternion_from_matrix,
    rotation_angle_deg,
    rotation_from_homography,
)
from jewel_mirror.tracking.synthetic import (
    fast_motion,
    make_cylinder_sequence,
    make_sequence,
    roll_motion,
    rot,
    write_video,
    zoom_motion,
)

W, H = 320, 240


def errors(res, seq):
    e = np.array([np.linalg.norm(r.anchor - a) if not r.lost else np.nan for r, a in zip(res, seq.anchors)])
    return e


def assert_sane(res):
    for r in res:
        if r.lost:
            assert r.anchor is None and r.rotation is None and r.confidence == 0.0
        else:
            assert np.all(np.isfinite(r.anchor))
            assert 0.0 <= r.confidence <= 1.0
            if r.rotation is not None:
                assert np.all(np.isfinite(r.rotation))
                assert np.allclose(r.rotation @ r.rotation.T, np.eye(3), atol=1e-6)


@pytest.fixture(scope="module")
def clean():
    return make_sequence(W, H, 40, noise=1.0)


def test_clean_sequence_subpixel_and_orientation(clean):
    res = track_frames(clean.frames, clean.region, clean.anchor, clean.K)
    assert_sane(res)
    e = errors(res, clean)
    assert not np.isnan(e).any()
    assert e.mean() < 0.5 and e.max() < 1.0
    # the orientation follows the anchor's neighbourhood (bent with the cloth): its truth is
    # the plane's perspective with the neighbourhood's exact in-plane motion
    from jewel_mirror.tracking.cloth import local_homography

    lin = np.linspace(-8.4, 8.4, 5)
    gx, gy = np.meshgrid(lin, lin)
    P = np.asarray(clean.anchor) + np.c_[gx.ravel(), gy.ravel()]
    ang = [
        rotation_angle_deg(
            r.rotation,
            rotation_from_homography(local_homography(clean.homographies[t], P, clean.forward(P, float(t))), clean.K),
        )
        for t, r in enumerate(res)
    ]
    assert np.mean(ang) < 1.5


def test_analysis_by_synthesis_beats_frame_to_frame(clean):
    a = errors(track_frames(clean.frames, clean.region, clean.anchor, clean.K), clean)
    b = errors(
        track_frames(clean.frames, clean.region, clean.anchor, clean.K, TrackerOptions(analysis_by_synthesis=False)),
        clean,
    )
    assert np.nanmean(a) < np.nanmean(b)


def test_exposure_noise_blur_do_not_break_it():
    s = make_sequence(W, H, 30, noise=3.0, exposure=0.3, blur=1.0, seed=3)
    res = track_frames(s.frames, s.region, s.anchor, s.K)
    assert_sane(res)
    e = errors(res, s)
    assert np.nanmean(e) < 0.5 and not np.isnan(e).any()


def test_synthetic_motion_blur_is_a_streak():
    # a camera integrates the motion over the exposure: at 12 px/frame a blurred frame is the
    # mean of the sharp frames at every instant of it, not of a few copies 3 px apart
    motion = fast_motion(12, width=W, period=40)
    k = 20  # peak speed

    def sharp(dt):
        return (
            make_sequence(W, H, k + 1, image="brick", noise=0.0, seed=0, motion=lambda t: motion(t + dt))
            .frames[k]
            .astype(float)
        )

    blurred = (
        make_sequence(W, H, k + 1, image="brick", noise=0.0, blur=1.0, seed=0, motion=motion).frames[k].astype(float)
    )
    dense = np.mean([sharp(dt) for dt in np.linspace(-0.5, 0.5, 25)], axis=0)
    ghosts = np.mean([sharp(dt) for dt in np.linspace(-0.5, 0.5, 5)], axis=0)
    inner = (slice(20, -20), slice(20, -20))
    err = np.abs(blurred - dense)[inner].mean()
    assert err < 1.0
    assert np.abs(ghosts - dense)[inner].mean() > 2 * err


@pytest.mark.parametrize("flow", ["dis", "farneback", "none"])
def test_other_flow_methods(flow):
    s = make_sequence(W, H, 12, seed=1)
    res = track_frames(s.frames, s.region, s.anchor, s.K, TrackerOptions(flow=flow))
    assert np.nanmean(errors(res, s)) < 0.5


# ---------------------------------------------------------------- homography
def test_homography_exact_and_rotation():
    K = np.array([[500.0, 0, 160], [0, 500, 120], [0, 0, 1]])
    R = rot(0.2, -0.15, 0.3)
    C = np.linalg.inv(K) @ [160, 120, 1]
    Hgt = K @ (R @ np.linalg.inv(K) + np.outer(C - R @ C, [0, 0, 1]))
    src = np.random.default_rng(0).uniform(100, 220, (30, 2))
    dst = np.c_[src, np.ones(30)] @ Hgt.T
    dst = dst[:, :2] / dst[:, 2:]
    fit = fit_homography(src, dst)
    assert np.allclose(fit.H, Hgt / Hgt[2, 2], atol=1e-6)
    assert 1 < fit.condition < 1e5
    assert rotation_angle_deg(rotation_from_homography(fit.H, K), R) < 1e-4
    q = quaternion_from_matrix(R)
    assert abs(np.linalg.norm(q) - 1) < 1e-12 and q[0] >= 0


def test_homography_outliers_robust():
    rng = np.random.default_rng(1)
    src = rng.uniform(0, 100, (40, 2))
    dst = src * 1.1 + 5
    dst[:6] += rng.uniform(20, 40, (6, 2))
    fit = fit_homography(src, dst, ransac=True)
    assert np.allclose(fit.H, [[1.1, 0, 5], [0, 1.1, 5], [0, 0, 1]], atol=1e-3)
    assert not fit.inliers[:6].any()


@pytest.mark.parametrize(
    "pts",
    [
        np.c_[np.linspace(0, 100, 10), np.linspace(0, 50, 10)],  # collinear
        np.c_[np.linspace(0, 100, 10), np.linspace(0, 50, 10) + 1e-9 * np.arange(10) ** 2],
        np.full((8, 2), 5.0),  # coincident
        np.array([[0.0, 0], [1, 0], [0, 1]]),  # too few
        np.array([[0.0, 0], [1, 0], [0, np.nan], [1, 1]]),  # NaN
    ],
)
def test_degenerate_homography_is_refused(pts):
    with pytest.raises(DegenerateHomography):
        fit_homography(pts, pts + 1.0)


# ---------------------------------------------------------------- stiff cases
def test_tiny_region_tracks_without_nan():
    s = make_sequence(W, H, 15, region=(150, 110, 158, 118), anchor=(154, 114))
    res = track_frames(s.frames, s.region, s.anchor, s.K)
    assert_sane(res)
    e = errors(res, s)
    assert np.nanmax(e) < 2.0


def test_scale_change_10x_tracks_or_flags_lost():
    s = make_sequence(W, H, 30, motion=zoom_motion(10, 28), region=(100, 70, 220, 170), anchor=(160, 120))
    res = track_frames(s.frames, s.region, s.anchor, s.K)
    assert_sane(res)
    e = errors(res, s)
    assert not np.isnan(e).any()  # scale-adapted pyramid: tracked down to 1/10
    assert np.nanmax(e) < 1.0


def test_in_plane_rotation_90_degrees():
    s = make_sequence(W, H, 50, motion=roll_motion(90, 45), region=(110, 80, 210, 160), anchor=(160, 120))
    res = track_frames(s.frames, s.region, s.anchor, s.K)
    e = errors(res, s)
    assert not np.isnan(e).any() and e.max() < 0.5
    assert abs(rotation_angle_deg(res[-1].rotation, np.eye(3)) - 90) < 1.0


def test_thirty_fully_occluded_frames_then_recovery():
    s = make_sequence(W, H, 60, occluder=(15, 44, True))
    res = track_frames(s.frames, s.region, s.anchor, s.K)
    assert_sane(res)
    lost = [r.lost for r in res]
    assert all(lost[15:45])
    assert not any(lost[:15])
    assert not any(lost[48:])  # recovered within a few frames
    assert np.nanmax(errors(res, s)[48:]) < 0.5


def test_black_frame():
    s = make_sequence(W, H, 16, black_frames=(8,))
    res = track_frames(s.frames, s.region, s.anchor, s.K)
    assert res[8].lost and not any(r.lost for r in res[9:])
    assert np.nanmax(errors(res, s)) < 0.5


def test_frame_size_change_is_rescaled():
    s = make_sequence(W, H, 16)
    frames = [
        f if i < 8 else cv2.resize(f, (W // 2, H // 2), interpolation=cv2.INTER_AREA) for i, f in enumerate(s.frames)
    ]
    res = track_frames(frames, s.region, s.anchor, s.K)
    assert_sane(res)
    assert "resized" in res[10].note
    assert np.nanmax(errors(res, s)) < 1.0


def test_rigid_cylinder_tracks_wrist():
    from jewel_mirror.tracking.rigid import CylinderTracker

    s = make_cylinder_sequence(320, 240, 30)
    tr = CylinderTracker(s.frames[0], s.region, s.anchor, s.K, s.radius)
    res = [tr.first] + [tr.step(f) for f in s.frames[1:]]
    assert_sane(res)
    assert not any(r.lost for r in res)
    e = errors(res, s)
    assert e.mean() < 1.5
    ang = [rotation_angle_deg(r.rotation, R) for r, R in zip(res, s.rotations)]
    assert np.mean(ang) < 8.0


# ---------------------------------------------------------------- CLI and ANCHORS.json
def parse(argv):
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    return p.parse_args(argv)


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    d = tmp_path_factory.mktemp("vid")
    s = make_sequence(W, H, 12, occluder=(6, 8, True))
    return s, write_video(s.frames, str(d / "clip.avi"), 30)


def region_arg(s):
    return ",".join(str(int(v)) for v in s.region), f"{s.anchor[0]},{s.anchor[1]}"


def test_cli_writes_valid_anchors(video, tmp_path, capsys):
    s, path = video
    reg, anc = region_arg(s)
    out = tmp_path / "ANCHORS.json"
    assert cli.run(parse([path, "--region", reg, "--anchor", anc, "--out", str(out)])) == 0
    doc = read_anchors(out)
    assert doc["frame_count"] == 12 and doc["frame_size"] == [W, H] and doc["fps"] == 30
    f0 = doc["frames"][0]
    assert f0["anchor"] == [s.anchor[0], s.anchor[1]] and f0["rotation"]["quaternion"][0] == 1
    assert doc["frames"][7]["lost"] and doc["frames"][7]["anchor"] is None
    good = [f for f in doc["frames"] if not f["lost"]]
    err = [np.hypot(f["anchor"][0] - s.anchors[f["index"]][0], f["anchor"][1] - s.anchors[f["index"]][1]) for f in good]
    assert max(err) < 1.5  # through MJPG compression
    assert "frames" in capsys.readouterr().err
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's private 0600


def test_cli_rigid(tmp_path):
    s = make_cylinder_sequence(320, 240, 8)
    path = write_video(s.frames, str(tmp_path / "wrist.avi"))
    out = tmp_path / "a.json"
    reg = ",".join(f"{v:.1f}" for v in s.region)
    assert (
        cli.run(
            parse(
                [
                    path,
                    "--rigid",
                    "cylinder",
                    "--radius",
                    "30",
                    "--region",
                    reg,
                    "--anchor",
                    f"{s.anchor[0]},{s.anchor[1]}",
                    "--out",
                    str(out),
                    "--quiet",
                ]
            )
        )
        == 0
    )
    doc = read_anchors(out)
    assert doc["tracker"] == "rigid-cylinder" and doc["radius_mm"] == 30
    assert len(doc["frames"][3]["position_mm"]) == 3


def test_one_frame_video(tmp_path):
    s = make_sequence(W, H, 1)
    path = write_video(s.frames, str(tmp_path / "one.mp4"))
    out = tmp_path / "a.json"
    reg, anc = region_arg(s)
    assert cli.run(parse([path, "--region", reg, "--anchor", anc, "--out", str(out)])) == 0
    doc = read_anchors(out)
    assert doc["frame_count"] == 1 and not doc["frames"][0]["lost"]


@pytest.mark.parametrize(
    "case", ["missing", "garbage", "region_out", "region_tiny", "anchor_out", "bad_k", "k_text", "region_text"]
)
def test_cli_bad_input(case, video, tmp_path, capsys):
    s, path = video
    reg, anc = region_arg(s)
    out = tmp_path / "ANCHORS.json"
    argv = [path, "--region", reg, "--anchor", anc, "--out", str(out)]
    if case == "missing":
        argv[0] = str(tmp_path / "nope.mp4")
    elif case == "garbage":
        bad = tmp_path / "bad.mp4"
        bad.write_bytes(b"not a video" * 100)
        argv[0] = str(bad)
    elif case == "region_out":
        argv[2] = "100,100,400,200"
    elif case == "region_tiny":
        argv[2], argv[4] = "150,110,153,113", "151,111"
    elif case == "anchor_out":
        argv[4] = "5,5"
    elif case == "region_text":
        argv[2] = "1,2,three"
    elif case in ("bad_k", "k_text"):
        k = tmp_path / "K.json"
        k.write_text(json.dumps([[500, 0, 160], [0, 500, 120]]) if case == "bad_k" else "{{")
        argv += ["--intrinsics", str(k)]
    assert cli.run(parse(argv)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in err[0]
    assert not out.exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".anchors-")]


def test_intrinsics_file_forms(tmp_path):
    for i, data in enumerate(
        [
            [[500, 0, 160], [0, 500, 120], [0, 0, 1]],
            {"K": [[500, 0, 160], [0, 500, 120], [0, 0, 1]]},
            {"fx": 500, "fy": 500, "cx": 160, "cy": 120},
        ]
    ):
        p = tmp_path / f"k{i}.json"
        p.write_text(json.dumps(data))
        assert cli.load_intrinsics(str(p), W, H)[0, 0] == 500
    np.save(tmp_path / "k.npy", np.eye(3))
    assert cli.load_intrinsics(str(tmp_path / "k.npy"), W, H).shape == (3, 3)


def test_validate_rejects_lost_with_pose():
    doc = {
        "frames": [
            {
                "index": 0,
                "time": 0,
                "lost": True,
                "confidence": 0,
                "anchor": [1, 2],
                "homography": None,
                "rotation": None,
            }
        ]
    }
    with pytest.raises(JewelError):
        validate(doc)


def test_cli_unwritable_out_is_one_message(video, tmp_path, capsys):
    s, path = video
    reg, anc = region_arg(s)
    out = tmp_path / "ANCHORS.json"
    out.mkdir()  # a folder where the file should go
    assert cli.run(parse([path, "--region", reg, "--anchor", anc, "--out", str(out), "--quiet"])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --out")
    assert out.is_dir() and not [p for p in os.listdir(tmp_path) if p.startswith(".anchors-")]


def test_closing_a_reader_while_its_prefetch_thread_decodes_does_not_crash(tmp_path):
    """The tracker's caller closes the video (its `finally`) while the prefetching generator is
    still open, as when a texture-less region is refused after two frames: the decoding thread
    finishes its frame and stops; nothing is freed under it (a segmentation fault before).
    In a child process, so that a crash fails this test instead of the whole run."""
    import subprocess
    import sys

    path = tmp_path / "noise.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480))
    rng = np.random.default_rng(0)
    for _ in range(120):
        writer.write(rng.integers(0, 255, (480, 640, 3), np.uint8))
    writer.release()
    code = (
        "from jewel_mirror.tracking.video import VideoReader\n"
        "keep = []\n"
        "for _ in range(40):\n"
        f"    r = VideoReader({str(path)!r})\n"
        "    it = r.prefetch()\n"
        "    next(it); next(it)\n"
        "    r.close()\n"
        "    keep.append(it)\n"
        "print('closed 40 times')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert "closed 40 times" in proc.stdout


def test_the_command_line_tracks_what_the_tracker_tracks_on_the_decoded_frames(video, tmp_path):
    """The command line converts frames to grey on its decoding thread and switches BLAS to one
    thread once a run: the anchors it writes are those of the tracker on the very frames."""
    s, path = video
    reg, anc = region_arg(s)
    out = tmp_path / "A.json"
    assert cli.run(parse([path, "--region", reg, "--anchor", anc, "--out", str(out), "--quiet"])) == 0
    cap = cv2.VideoCapture(path)
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    ref = track_frames(frames, s.region, s.anchor)
    doc = read_anchors(out)
    assert [f["lost"] for f in doc["frames"]] == [r.lost for r in ref]
    for f, r in zip(doc["frames"], ref):
        if not r.lost:
            assert np.abs(np.array(f["anchor"]) - r.anchor).max() < 1e-3  # the file's rounding


def test_anchors_check_names_the_field_the_schema_names():
    """ANCHORS.json is checked with the schema's references written out: every broken field is
    reported as the schema itself reports it."""
    import copy

    import jsonschema

    from jewel_mirror.tracking.anchors import SCHEMA_PATH, build_document
    from jewel_mirror.tracking.homography import default_intrinsics

    s = make_sequence(W, H, 3)
    res = track_frames(s.frames, s.region, s.anchor)
    doc = build_document(
        res,
        tracker="cloth",
        video="clip.avi",
        frame_size=(W, H),
        fps=30.0,
        K=default_intrinsics(W, H),
        region=s.region,
        anchor=s.anchor,
        intrinsics_source="default",
        options={},
    )
    validate(copy.deepcopy(doc))
    plain = jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text()))
    breaks = [
        lambda d: d["frames"][1].__setitem__("anchor", [1.0]),
        lambda d: d["frames"][2]["rotation"].__setitem__("matrix", [[1, 0, 0]]),
        lambda d: d["frames"][1]["rotation"].__setitem__("quaternion", [2, 0, 0, 0]),
        lambda d: d["frames"][2].__setitem__("homography", "x"),
        lambda d: d.__setitem__("frame_size", [0, 3]),
        lambda d: d.__setitem__("intrinsics", [[1, 0, 0], [0, 1]]),
        lambda d: d["frames"][1].__setitem__("lost", True),
    ]
    for k, brk in enumerate(breaks):
        d = copy.deepcopy(doc)
        brk(d)
        first = sorted(plain.iter_errors(d), key=lambda e: list(e.path))[0]
        with pytest.raises(JewelError) as e:
            validate(d)
        assert e.value.field == ".".join(str(p) for p in first.path), k
        assert first.message[:160] in str(e.value), k
