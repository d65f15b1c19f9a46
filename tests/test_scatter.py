# SPDX-License-Identifier: GPL-3.0-or-later
"""Pavé / scatter: counts, gaps, frames, capacity errors, spacing checks."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jewel_mirror.domain import mesh
from jewel_mirror.domain.errors import JewelError
from jewel_mirror.domain.mounts import shank
from jewel_mirror.domain.scatter import (
    PARAMS,
    along_curve,
    around_band,
    centres,
    over_surface,
    prong_points,
    shared_prongs,
    spacing_violations,
)


def _frames_ok(pl):
    assert pl.ndim == 3 and pl.shape[1:] == (4, 4)
    assert np.isfinite(pl).all()
    rot = pl[:, :3, :3]
    assert np.allclose(np.einsum("nij,nik->njk", rot, rot), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(rot), 1.0)
    assert np.allclose(pl[:, 3], [0, 0, 0, 1])


def _gaps_ok(pl, diameter, gap):
    assert len(spacing_violations(centres(pl), diameter / 2, gap, 1e-7)) == 0
    # the brute-force truth for moderate sizes
    c = centres(pl)
    if len(c) <= 1500:
        d = np.linalg.norm(c[:, None] - c[None], axis=2)
        np.fill_diagonal(d, np.inf)
        assert d.min() >= diameter + gap - 1e-7


def test_spacing_violations_finds_planted_overlaps():
    rng = np.random.default_rng(1)
    grid = np.stack(np.meshgrid(np.arange(40), np.arange(40), [0.0]), -1).reshape(-1, 3) * 1.2
    radii = np.full(len(grid), 0.5)
    assert spacing_violations(grid, radii, 0.2 - 1e-6).shape == (0, 2)  # gap 0.2 exactly kept
    assert len(spacing_violations(grid, radii, 0.25)) == 2 * 39 * 40  # every neighbour
    bad = grid.copy()
    interior = np.nonzero(grid[:, 0] < 39 * 1.2 - 1e-9)[0]  # each has a +x neighbour
    planted = rng.choice(interior, 5, replace=False)
    bad[planted] += [0.5, 0.0, 0.0]  # closer to the +x neighbour
    found = spacing_violations(bad, radii, 0.1)
    assert set(planted) <= set(found.ravel())
    assert (found[:, 0] < found[:, 1]).all()
    # per-stone radii
    c = np.array([[0, 0, 0], [2.0, 0, 0], [5.0, 0, 0]])
    assert spacing_violations(c, [0.5, 1.6, 0.5], 0.0).tolist() == [[0, 1]]
    assert spacing_violations(c, [0.5, 1.6, 0.5], 1.0).tolist() == [[0, 1], [1, 2]]
    assert spacing_violations(c[:1], 0.5, 0.1).shape == (0, 2)


def test_pave_1000_stones_along_band():
    pl = around_band(outer_radius=30.0, width=8.0, diameter=1.0, gap=0.1, count=1000)
    assert len(pl) == 1000
    _frames_ok(pl)
    _gaps_ok(pl, 1.0, 0.1)
    c = centres(pl)
    assert np.allclose(np.hypot(c[:, 0], c[:, 2]), 30.0)  # on the outer surface
    assert np.allclose(pl[:, :3, 2], np.c_[c[:, 0], 0 * c[:, 0], c[:, 2]] / 30.0)  # +Z radial
    assert np.abs(c[:, 1]).max() <= 4.0 - 0.5 + 1e-9


def test_band_on_a_shank_and_capacity_error():
    band = shank(inner_diameter=17.32, width=4.0, thickness=1.8, profile="flat")
    outer = 17.32 / 2 + 1.8
    pl = around_band(outer_radius=outer, width=4.0, diameter=1.3, gap=0.1)
    _frames_ok(pl)
    _gaps_ok(pl, 1.3, 0.1)
    most = len(pl)
    assert most > 60
    with pytest.raises(JewelError) as e:
        around_band(outer_radius=outer, width=4.0, diameter=1.3, gap=0.1, count=most + 1)
    assert e.value.field == "count" and f"at most {most}" in e.value.expected
    half = around_band(outer_radius=outer, width=4.0, diameter=1.3, gap=0.1, start_angle=-60, end_angle=60)
    _gaps_ok(half, 1.3, 0.1)
    angles = np.degrees(np.arctan2(centres(half)[:, 0], centres(half)[:, 2]))
    assert angles.min() >= -60 and angles.max() <= 60
    assert mesh.check(band).ok


def test_along_curve_open_closed_rows():
    a = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)
    ring = np.stack([10 * np.sin(a), 0 * a, 10 * np.cos(a)], axis=1)
    pl = along_curve(ring, diameter=1.5, gap=0.2, closed=True, normals=ring / 10)
    _frames_ok(pl)
    _gaps_ok(pl, 1.5, 0.2)
    chord = 2 * 10 * math.sin(math.pi / len(pl))
    assert chord >= 1.7 - 1e-6 and 2 * 10 * math.sin(math.pi / (len(pl) + 1)) < 1.7 + 0.02
    three = along_curve(ring, diameter=1.5, gap=0.2, closed=True, normals=ring / 10, rows=3)
    _gaps_ok(three, 1.5, 0.2)
    assert len(three) == 3 * len(pl) or len(three) >= 3 * len(pl) - 3
    line = np.array([[0.0, 0, 0], [10.0, 0, 0], [20.0, 5, 0]])
    pl = along_curve(line, diameter=2.0, gap=0.5, count=6)
    _gaps_ok(pl, 2.0, 0.5)
    assert len(pl) == 6
    most = len(along_curve(line, diameter=2.0, gap=0.5))
    with pytest.raises(JewelError) as e:
        along_curve(line, diameter=2.0, gap=0.5, count=most + 1)
    assert e.value.field == "count" and f"at most {most} for this curve" == e.value.expected
    # girdles stay within an open curve's ends
    c = centres(along_curve(np.array([[0.0, 0, 0], [10.0, 0, 0]]), diameter=1.0, gap=0.0))
    assert c[:, 0].min() >= 0.5 - 1e-9 and c[:, 0].max() <= 9.5 + 1e-9 and len(c) == 10


def test_over_surface_poisson():
    band = shank(inner_diameter=30.0, width=15.0, thickness=3.0, profile="flat")
    pl = over_surface(band, diameter=1.0, gap=0.1, count=1000)
    assert len(pl) == 1000
    _frames_ok(pl)
    _gaps_ok(pl, 1.0, 0.1)
    # only the outer surface (faces whose normal points away from the Y axis)
    n = band.face_normals()
    centre = band.vertices[band.faces].mean(axis=1)
    outer = np.einsum("ij,ij->i", n, centre * [1, 0, 1]) > 0.9 * np.hypot(centre[:, 0], centre[:, 2])
    full = over_surface(band, diameter=1.0, gap=0.1, faces=outer)
    _gaps_ok(full, 1.0, 0.1)
    r = np.hypot(centres(full)[:, 0], centres(full)[:, 2])
    assert (r > 17.9).all()
    normals = full[:, :3, 2]
    radial = centres(full) * [1, 0, 1] / r[:, None]
    assert (np.einsum("ij,ij->i", normals, radial) > 0.95).all()
    with pytest.raises(JewelError) as e:
        over_surface(band, diameter=1.0, gap=0.1, faces=outer, count=len(full) + 1)
    assert e.value.field == "count" and "for this surface" in e.value.expected


def test_shared_prongs():
    pl = around_band(outer_radius=10.0, width=3.0, diameter=1.2, gap=0.15)
    beads = shared_prongs(pl, diameter=1.2, gap=0.15, prong_diameter=0.4)
    report = mesh.check(beads)
    assert report.ok
    pts, normals = prong_points(pl, 1.2, 0.15, 0.5, 0.4)
    assert report.shells == len(pts) > len(pl)
    # beads sit in the gaps: no bead centre inside a girdle disc
    d = np.linalg.norm(pts[:, None] - centres(pl)[None], axis=2)
    assert d.min() >= 0.6 + 0.075 - 1e-6
    assert shared_prongs(pl[:1]).faces.shape == (0, 3)


def _strategy(p):
    if p.type == "float":
        span = p.maximum - p.minimum
        s = st.floats(p.minimum - 0.3 * span, p.maximum + 0.3 * span) | st.just(float("nan"))
        return s | st.none() if p.optional else s
    if p.type == "int":
        s = st.integers(p.minimum - 2, min(p.maximum, 3000) + 2)
        return s | st.none() if p.optional else s
    return st.booleans() | st.just("x")


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(kw=st.fixed_dictionaries({}, optional={n: _strategy(p) for n, p in PARAMS["pave_band"].items()}))
def test_hypothesis_band(kw):
    try:
        pl = around_band(**kw)
    except JewelError as e:
        assert e.field in PARAMS["pave_band"], e
        return
    _frames_ok(pl) if len(pl) else None
    d = kw.get("diameter", 1.3)
    g = kw.get("gap", 0.1)
    assert len(spacing_violations(centres(pl), d / 2, g, 1e-7)) == 0 if len(pl) else True
    if kw.get("count") is not None:
        assert len(pl) == kw["count"]


_CURVE = {n: _strategy(p) for n, p in PARAMS["pave_curve"].items()}
_CURVE["rows"] = st.integers(-1, 6) | st.just(51)  # keep the sweep fast


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    kw=st.fixed_dictionaries({}, optional=_CURVE),
    closed=st.booleans(),
    n_pts=st.integers(2, 50),
    length=st.floats(0.5, 80.0),
)
def test_hypothesis_curve(kw, closed, n_pts, length):
    t = np.linspace(0, 1.5 * np.pi, n_pts)
    pts = np.stack([length / 5 * np.cos(t), length / 5 * np.sin(t), t], axis=1)
    try:
        pl = along_curve(pts, closed=closed, **kw)
    except JewelError as e:
        assert e.field in PARAMS["pave_curve"] or e.field in ("points", "normals"), e
        return
    d, g = kw.get("diameter", 1.3), kw.get("gap", 0.1)
    if len(pl):
        _frames_ok(pl)
        assert len(spacing_violations(centres(pl), d / 2, g, 1e-7)) == 0


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(
    kw=st.fixed_dictionaries(
        {}, optional={n: _strategy(p) for n, p in PARAMS["pave_surface"].items() if n != "candidates"}
    )
)
def test_hypothesis_surface(kw):
    band = shank(inner_diameter=12.0, width=3.0, thickness=1.0, segments=48)
    try:
        pl = over_surface(band, **kw)
    except JewelError as e:
        assert e.field in PARAMS["pave_surface"], e
        return
    d, g = kw.get("diameter", 1.3), kw.get("gap", 0.1)
    _frames_ok(pl)
    assert len(spacing_violations(centres(pl), d / 2, g, 1e-7)) == 0


def test_params_match_signatures():
    import inspect

    funcs = {
        "pave_curve": along_curve,
        "pave_band": around_band,
        "pave_surface": over_surface,
        "shared_prongs": shared_prongs,
    }
    for kind, f in funcs.items():
        sig = inspect.signature(f).parameters
        for name, p in PARAMS[kind].items():
            assert name in sig and sig[name].default == p.default, (kind, name)
            if p.type in ("float", "int"):
                assert p.minimum < p.maximum
