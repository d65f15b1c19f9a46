# SPDX-License-Identifier: GPL-3.0-or-later
"""Rigid wrist tracker: the silhouette (occluding contour) term against points only.

Measured on the synthetic wrist (``make_cylinder_sequence(320, 240, 90)``, this machine):
points only: anchor 0.63 px mean / 1.02 px max, rotation 3.69 deg mean / 7.47 deg max;
points + silhouette: anchor 0.56 / 0.95 px, rotation 1.52 / 2.92 deg (59 % lower mean).
The test asserts at least 30 % lower.
"""

import cv2
import numpy as np
import pytest

from jewel_mirror.tracking.homography import rotation_angle_deg
from jewel_mirror.tracking.rigid import (
    CylinderTracker,
    SilhouetteOptions,
    backproject_cylinder,
    cylinder_contours,
)
from jewel_mirror.tracking.synthetic import make_cylinder_sequence, rot


@pytest.fixture(scope="module")
def wrist():
    return make_cylinder_sequence(320, 240, 90)


def run(s, frames=None, **kw):
    frames = s.frames if frames is None else frames
    tr = CylinderTracker(frames[0], s.region, s.anchor, s.K, s.radius, **kw)
    return tr, [tr.first] + [tr.step(f) for f in frames[1:]]


def scores(res, s):
    e = np.array([np.linalg.norm(r.anchor - a) for r, a in zip(res, s.anchors) if not r.lost])
    ang = np.array([rotation_angle_deg(r.rotation, R) for r, R in zip(res, s.rotations) if not r.lost])
    return e, ang


def sane(res):
    for r in res:
        assert 0.0 <= r.confidence <= 1.0
        if not r.lost:
            assert np.all(np.isfinite(r.anchor)) and np.all(np.isfinite(r.rotation))
            assert np.all(np.isfinite(r.position))
            assert np.allclose(r.rotation @ r.rotation.T, np.eye(3), atol=1e-6)


def test_contours_are_tangent_lines():
    K = np.array([[384.0, 0, 160], [0, 384, 120], [0, 0, 1]])
    R, t, r = rot(0.2, 0.4, -0.1), np.array([15.0, -10.0, 380.0]), 30.0
    lines = cylinder_contours(K, R, t, r, -60.0, 60.0)
    assert lines.shape == (2, 2, 2) and lines[0, :, 0].mean() < lines[1, :, 0].mean()
    o = -R.T @ t
    for side in range(2):
        for u in np.linspace(0, 1, 5):
            p = lines[side, 0] + u * (lines[side, 1] - lines[side, 0])
            d = np.linalg.solve(K, [p[0], p[1], 1.0]) @ R  # the ray in the model frame
            # a tangent ray: its distance to the axis (model y) is exactly the radius
            dxz = np.array([d[0], d[2]])
            oxz = np.array([o[0], o[2]])
            dist = abs(oxz[0] * dxz[1] - oxz[1] * dxz[0]) / np.linalg.norm(dxz)
            assert dist == pytest.approx(r, rel=1e-9)
            # just inside the line the ray hits the cylinder, just outside it misses
            c = lines.mean((0, 1))
            inward = (c - p) / np.linalg.norm(c - p)
            assert np.isfinite(backproject_cylinder([p + 0.5 * inward], K, R, t, r)).all()
            assert np.isnan(backproject_cylinder([p - 0.5 * inward], K, R, t, r)).all()
    assert cylinder_contours(K, np.eye(3), np.array([0.0, 0.0, 20.0]), r, -1, 1) is None


def test_silhouette_reduces_rotation_error(wrist):
    s = wrist
    _, pts = run(s, silhouette=False)
    _, sil = run(s)
    sane(pts)
    sane(sil)
    assert not any(r.lost for r in pts + sil)
    e0, a0 = scores(pts, s)
    e1, a1 = scores(sil, s)
    used = sum(r.note == "points+silhouette" for r in sil[1:])
    assert used >= 0.9 * (len(sil) - 1)
    # points only: ~3.7 deg mean / 7.5 max; with the silhouette: ~1.5 / 2.9
    assert a1.mean() <= 0.7 * a0.mean()
    assert a1.max() < a0.max()
    assert e1.mean() <= e0.mean() + 0.05 and e1.mean() < 0.8
    assert all("silhouette" not in r.note for r in pts)


def _hide_silhouette(frame, tr):
    """The frame with everything beside the limb (outside its predicted contour lines, row by
    row) replaced by the limb's own texture tiled from its middle: no occluding edge left."""
    R = cv2.Rodrigues(tr.rvec)[0]
    lines = cylinder_contours(tr.K, R, tr.tvec.ravel(), tr.r, *tr.y_range)
    cx = int(round(lines[:, :, 0].mean()))
    strip = frame[:, cx - 8 : cx + 8]
    tiled = np.tile(strip, (1, frame.shape[1] // strip.shape[1] + 1, 1))[:, : frame.shape[1]]
    out = frame.copy()
    xs = np.arange(frame.shape[1])
    for y in range(frame.shape[0]):
        a, b = (ln[0, 0] + (y - ln[0, 1]) * (ln[1, 0] - ln[0, 0]) / (ln[1, 1] - ln[0, 1]) for ln in lines)
        side = (xs < a - 1) | (xs > b + 1)
        out[y, side] = tiled[y, side]
    return out


def test_missing_silhouette_falls_back_to_points(wrist):
    s = wrist
    frames = list(s.frames[:20])
    tr = CylinderTracker(frames[0], s.region, s.anchor, s.K, s.radius)
    res = [tr.first]
    for i, f in enumerate(frames[1:], 1):
        res.append(tr.step(_hide_silhouette(f, tr) if i == 10 else f))
    sane(res)
    assert not res[10].lost
    assert res[10].note.startswith("points only (silhouette unreliable")
    assert res[10].confidence <= 0.9
    assert res[9].note == res[11].note == "points+silhouette"
    e, a = scores(res, s)
    assert e.max() < 1.5 and a.max() < 5.0


def test_lost_frames_flagged_and_recovered(wrist):
    s = wrist
    frames = list(s.frames[:24])
    frames[12] = np.zeros_like(frames[12])
    tr, res = run(s, frames)
    sane(res)
    assert res[12].lost and res[12].anchor is None
    assert sum(r.lost for r in res) == 1
    assert "recovered" in res[13].note
    assert res[15].note == "points+silhouette"
    e, a = scores(res, s)
    assert e.max() < 2.0 and a.max() < 6.0


def test_grey_and_resized_frames(wrist):
    s = wrist
    frames = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in s.frames[:10]]
    frames[5] = cv2.resize(frames[5], (400, 300))
    _, res = run(s, frames)
    sane(res)
    assert not any(r.lost for r in res)
    assert "resized" in res[5].note
    e, _ = scores(res, s)
    assert e.max() < 1.5


def test_unreliable_colour_model_is_reported():
    s = make_cylinder_sequence(320, 240, 4)
    # a region touching both image borders leaves no background to learn
    region = (0.0, s.region[1], 319.0, s.region[3])
    tr = CylinderTracker(s.frames[0], region, s.anchor, s.K, s.radius, silhouette=SilhouetteOptions(band=0.5))
    assert not tr.sil.ok
    r = tr.step(s.frames[1])
    assert "silhouette unreliable" in r.note or r.lost
