# SPDX-License-Identifier: GPL-3.0-or-later
"""Mount generators: healthy closed solids at defaults and at the ends of every range."""

import math

import manifold3d
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jewel_mirror.domain import mesh
from jewel_mirror.domain.errors import JewelError
from jewel_mirror.domain.mounts import (
    CLAWS,
    GENERATORS,
    NEEDS_SEAT,
    PARAMS,
    SHANK_PROFILES,
    Seat,
    _check_seat,
    bezel,
    channel,
    channel_placements,
    prong_head,
    prong_positions,
    shank,
    validate,
)


def _ellipse(a, b, n=48):
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([a * np.cos(t), b * np.sin(t)], axis=1)


def _marquise(length, width, n=24):
    # two circular arcs meeting in points on the Y axis
    half_l, half_w = length / 2, width / 2
    big_r = (half_l**2 + half_w**2) / (2 * half_w)
    a = math.asin(half_l / big_r)
    t = np.linspace(-a, a, n, endpoint=False)
    right = np.stack([big_r * np.cos(t) - (big_r - half_w), big_r * np.sin(t)], axis=1)
    return np.vstack([right, -right])


SEATS = {
    "round": Seat.round(6.5),
    "small_round": Seat.round(1.0, 24),
    "square": Seat(np.array([[-2.5, -2.5], [2.5, -2.5], [2.5, 2.5], [-2.5, 2.5]]), 0.05, -0.05, 1.0, -2.2),
    "emerald": Seat(
        np.array([[-2, -3], [-1.6, -3.4], [1.6, -3.4], [2, -3], [2, 3], [1.6, 3.4], [-1.6, 3.4], [-2, 3]], float),
        0.06,
        -0.06,
        1.0,
        -2.5,
    ),
    "oval": Seat(_ellipse(3.0, 2.0), 0.05, -0.05, 0.9, -1.8),
    "marquise": Seat(_marquise(10.0, 5.0), 0.05, -0.05, 1.0, -2.2),
    "knife_girdle": Seat(mesh.circle(2.0, 32), 0.0, 0.0, 0.7, -1.7),
}


def _healthy(m):
    report = mesh.check(m)
    assert report.ok, report.problems()
    assert np.isfinite(m.vertices).all()
    assert report.volume > 0
    return report


def _manifold_ok(m):
    man = manifold3d.Manifold(
        manifold3d.Mesh(vert_properties=m.vertices.astype(np.float32), tri_verts=m.faces.astype(np.uint32))
    )
    assert man.status() == manifold3d.Error.NoError
    return man


def _make(kind, seat=None, **kw):
    g = GENERATORS[kind]
    return g(seat, **kw) if kind in NEEDS_SEAT else g(**kw)


# --- PARAMS ---------------------------------------------------------------------------------
def test_params_complete_and_consistent():
    import inspect

    for kind, table in PARAMS.items():
        sig = inspect.signature(GENERATORS[kind])
        names = [n for n in sig.parameters if n != "seat"]
        assert set(names) == set(table), kind
        for name, p in table.items():
            assert p.name == name and p.description and p.type in ("float", "int", "choice", "bool")
            assert sig.parameters[name].default == p.default, (kind, name)
            if p.type in ("float", "int"):
                assert p.minimum < p.maximum
                assert p.default is None and p.optional or p.minimum <= p.default <= p.maximum
            if p.type == "choice":
                assert p.default in p.choices
        validate(kind, {})  # defaults are valid


def _range_cases():
    for kind, table in PARAMS.items():
        for name, p in table.items():
            if p.type in ("float", "int"):
                for value in (p.minimum, p.maximum):
                    yield kind, name, value
            elif p.type == "choice":
                for value in p.choices:
                    yield kind, name, value
            else:
                for value in (True, False):
                    yield kind, name, value


@pytest.mark.parametrize("kind", sorted(PARAMS))
def test_defaults_healthy(kind):
    seats = SEATS.values() if kind in NEEDS_SEAT else [None]
    for seat in seats:
        m = _make(kind, seat)
        _healthy(m)
        _manifold_ok(m)


@pytest.mark.parametrize("kind,name,value", list(_range_cases()))
def test_range_ends_healthy_or_clear_error(kind, name, value):
    seat = SEATS["round"] if kind in NEEDS_SEAT else None
    kw = {name: value}
    if kind == "brooch_base" and name in ("width", "pin_length"):
        kw = (
            {"width": 80.0, "length": 80.0, "pin_length": 5.0}
            if value == 5.0 or name == "width"
            else {"width": 80.0, "length": 80.0, "pin_length": 75.0}
        )
        if name == "width":
            kw["width"] = value
            kw["pin_length"] = 5.0 if value < 20 else 25.0
    if kind == "brooch_base" and name == "corner_radius":
        kw = {"shape": "rectangle", "corner_radius": value, "width": 60.0, "length": 45.0}
    if kind == "channel" and name == "arc_radius" and value > 0:
        kw["count"] = 5
    try:
        m = _make(kind, seat, **kw)
    except JewelError as e:  # only allowed for documented cross-parameter limits
        assert e.field in PARAMS[kind], e
        assert "at most" in e.expected or "at least" in e.expected, e
        return
    _healthy(m)
    _manifold_ok(m)


def test_cross_parameter_errors_are_named():
    with pytest.raises(JewelError) as e:
        GENERATORS["brooch_base"](width=20.0, pin_length=30.0)
    assert e.value.field == "pin_length" and "at most" in e.value.expected
    _healthy(bezel(SEATS["small_round"], ledge=0.25))  # the ledge scales with the stone
    with pytest.raises(JewelError) as e:  # nothing is clamped: out of range is refused
        bezel(SEATS["small_round"], ledge=2.0)
    assert e.value.field == "ledge"
    with pytest.raises(JewelError) as e:
        GENERATORS["signet"](width=8.0, length=8.0, thickness=1.0, bevel=1.0)
    assert e.value.field == "bevel" and "at most" in e.value.expected
    with pytest.raises(JewelError) as e:
        channel(SEATS["round"], count=60, arc_radius=8.0)
    assert e.value.field in ("count", "arc_radius")


def test_out_of_range_raise_with_field():
    for kind, table in PARAMS.items():
        seat = SEATS["round"] if kind in NEEDS_SEAT else None
        for name, p in table.items():
            bad = {
                "float": [
                    p.minimum - 1e-3 if p.minimum is not None else None,
                    (p.maximum or 0) + 1.0,
                    float("nan"),
                    "x",
                ],
                "int": [(p.minimum or 0) - 1, (p.maximum or 0) + 1, 2.5],
                "choice": ["nope", 3],
                "bool": ["yes", 2],
            }[p.type]
            for value in bad:
                if value is None:
                    continue
                with pytest.raises(JewelError) as e:
                    _make(kind, seat, **{name: value})
                assert e.value.field == name


# --- shank --------------------------------------------------------------------------------
@pytest.mark.parametrize("profile", SHANK_PROFILES)
def test_shank_profiles_and_frame(profile):
    m = shank(inner_diameter=17.32, width=3.0, thickness=2.0, profile=profile)
    _healthy(m)
    lo, hi = m.bounds()
    assert hi[2] == pytest.approx(17.32 / 2 + 2.0, abs=1e-6)  # top of the ring at +Z
    assert hi[1] - lo[1] == pytest.approx(3.0, abs=1e-6)  # width along Y
    # narrowest inner radius is the inner diameter
    radial = np.hypot(m.vertices[:, 0], m.vertices[:, 2])
    assert radial.min() == pytest.approx(17.32 / 2, rel=1e-3)


def test_shank_taper():
    m = shank(width=6.0, thickness=2.5, bottom_width=2.0, bottom_thickness=1.2, profile="court")
    _healthy(m)
    on_axis = np.abs(m.vertices[:, 0]) < 1e-9
    bottom = m.vertices[on_axis & (m.vertices[:, 2] < 0)]
    top = m.vertices[on_axis & (m.vertices[:, 2] > 0)]
    assert np.ptp(bottom[:, 1]) == pytest.approx(2.0) and np.ptp(top[:, 1]) == pytest.approx(6.0)
    assert m.bounds()[0][2] == pytest.approx(-(17.32 / 2 + 1.2), abs=1e-6)


# --- prong head -----------------------------------------------------------------------------
@pytest.mark.parametrize("claw", CLAWS)
@pytest.mark.parametrize("prongs", [3, 4, 5, 6, 8])
def test_prong_counts_and_claws(claw, prongs):
    for name in ("round", "square", "marquise"):
        m = prong_head(SEATS[name], prongs=prongs, claw=claw)
        report = _healthy(m)
        assert report.shells == prongs + 2  # prongs + gallery + base ring
        _manifold_ok(m)
    m = prong_head(SEATS["oval"], prongs=prongs, claw=claw, gallery=False)
    assert _healthy(m).shells == prongs


def test_four_prongs_at_square_corners():
    ol = _check_seat(SEATS["square"])
    pos, normals = prong_positions(ol, 4)
    assert np.allclose(np.sort(np.abs(pos), axis=0), 2.5)
    assert np.allclose(np.abs(normals), math.sqrt(0.5))
    ol = _check_seat(SEATS["emerald"])
    pos, _ = prong_positions(ol, 4)
    assert np.allclose(np.abs(pos), [2.0, 3.4], atol=0.45)  # on the cut corners


def test_prongs_lean_inward_over_the_crown():
    seat = SEATS["round"]
    m = prong_head(seat, prongs=6, rake=30.0, tip_height=1.0, gallery=False, claw="flat")
    top = m.vertices[m.vertices[:, 2] > seat.girdle_top + 0.9]
    assert np.hypot(top[:, 0], top[:, 1]).min() < 3.25  # tips reach over the girdle
    z = m.vertices[:, 2]
    girdle = m.vertices[(z >= seat.girdle_bottom - 1e-9) & (z <= seat.girdle_top + 1e-9)]
    assert np.hypot(girdle[:, 0], girdle[:, 1]).max() > 3.25


def test_head_and_shank_union_with_manifold3d():
    s = shank()
    top = 17.32 / 2 + 1.8
    seat = SEATS["round"]
    # the head's base (girdle_bottom - height) sunk 0.6 mm into the top of the band
    head = prong_head(seat, prongs=6).translated((0, 0, top - 0.6 - (seat.girdle_bottom - 2.0)))
    total = _manifold_ok(s)
    for shell in _shells(head):
        total = total + _manifold_ok(shell)
    assert total.status() == manifold3d.Error.NoError
    assert total.volume() > s.volume()
    assert len(total.decompose()) == 1  # head and shank joined


def _shells(m):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = m.faces
    n = len(m.vertices)
    g = coo_matrix((np.ones(2 * len(f)), (np.r_[f[:, 0], f[:, 1]], np.r_[f[:, 1], f[:, 2]])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    out = []
    for k in np.unique(label[f[:, 0]]):
        sel = f[label[f[:, 0]] == k]
        used, inv = np.unique(sel, return_inverse=True)
        out.append(mesh.Mesh(m.vertices[used], inv.reshape(-1, 3)))
    return out


# --- bezel, channel -------------------------------------------------------------------------
def test_bezel_follows_outline():
    seat = SEATS["oval"]
    m = bezel(seat, wall=0.5, clearance=0.1, height=1.0, depth=1.0)
    _healthy(m)
    lo, hi = m.bounds()
    assert hi[0] == pytest.approx(3.6, abs=0.01) and hi[1] == pytest.approx(2.6, abs=0.01)
    assert hi[2] == pytest.approx(seat.girdle_top + 1.0) and lo[2] == pytest.approx(-1.05)


def test_channel_rows_and_placements():
    seat = SEATS["round"]
    for arc in (0.0, 12.0):
        m = channel(seat, count=7, arc_radius=arc)
        report = _healthy(m)
        assert report.shells == 2 + 8
        pl = channel_placements(seat, count=7, arc_radius=arc)
        c = pl[:, :3, 3]
        d = np.linalg.norm(np.diff(c, axis=0), axis=1)
        assert (d >= 6.5 + 0.2 - 1e-9).all()


# --- hypothesis sweeps ----------------------------------------------------------------------
def _value_strategy(p):
    if p.type == "float":
        span = p.maximum - p.minimum
        s = st.floats(p.minimum - 0.3 * span, p.maximum + 0.3 * span) | st.sampled_from(
            [float("nan"), float("inf"), p.minimum, p.maximum]
        )
        return s | st.none() if p.optional else s
    if p.type == "int":
        return st.integers(p.minimum - 3, p.maximum + 3)
    if p.type == "choice":
        return st.sampled_from(list(p.choices) + ["bogus"])
    return st.booleans()


def _kwargs_strategy(kind):
    table = PARAMS[kind]
    return st.fixed_dictionaries({}, optional={n: _value_strategy(p) for n, p in table.items()})


@pytest.mark.parametrize("kind", sorted(PARAMS))
def test_hypothesis_sweep(kind):
    seat_names = sorted(SEATS) if kind in NEEDS_SEAT else [None]

    @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
    @given(kw=_kwargs_strategy(kind), seat=st.sampled_from(seat_names))
    def run(kw, seat):
        try:
            m = _make(kind, SEATS[seat] if seat else None, **kw)
        except JewelError as e:
            assert e.field in PARAMS[kind] or e.field.startswith("seat"), e
            return
        report = mesh.check(m)
        assert report.ok, (kw, report.problems())
        assert np.isfinite(m.vertices).all()

    run()


@settings(max_examples=40, deadline=None)
@given(
    pts=st.lists(st.tuples(st.floats(-12, 12), st.floats(-12, 12)), min_size=0, max_size=8),
    gt=st.floats(-1, 1),
    gb=st.floats(-1, 1),
    tz=st.floats(-3, 3),
    cz=st.floats(-5, 3),
)
def test_bad_seats_raise_seat_errors(pts, gt, gb, tz, cz):
    seat = Seat(np.array(pts, float).reshape(-1, 2), gt, gb, tz, cz)
    try:
        m = bezel(seat, ledge=0.05)  # a fraction of the stone's half-width
    except JewelError as e:
        assert e.field.startswith("seat") or e.field == "ledge", e
        return
    assert mesh.check(m).closed


# --- with the real cut stones ---------------------------------------------------------------
def _cut_names():
    try:
        from jewel_mirror.domain import cuts

        return sorted(cuts.catalogue()["cuts"])
    except Exception:  # the cut module is developed alongside; skip if it is not importable
        return []


@pytest.mark.parametrize("cut", _cut_names())
def test_every_setting_fits_every_cut(cut):
    from jewel_mirror.domain import cuts

    for width in (0.8, 6.5, 25.0):
        seat = Seat.of(cuts.build_stone(cut, width))
        if width != 6.5:
            for kind in sorted(NEEDS_SEAT):
                m = GENERATORS[kind](seat)
                assert mesh.check(m).ok, (cut, width, kind)
        else:
            for claw in CLAWS:
                for prongs in (3, 8):
                    m = prong_head(seat, prongs=prongs, claw=claw)
                    assert mesh.check(m).ok, (cut, claw, prongs)


@pytest.mark.parametrize("kind", sorted(PARAMS))
def test_shells_union_into_one_piece(kind):
    """The shells of every part overlap: manifold3d unions them into a single solid (the
    butterfly back of a stud is a separate piece by design)."""
    for name in ("round", "square", "marquise") if kind in NEEDS_SEAT else ("-",):
        m = _make(kind, SEATS.get(name))
        total = manifold3d.Manifold.batch_boolean([_manifold_ok(s) for s in _shells(m)], manifold3d.OpType.Add)
        assert total.status() == manifold3d.Error.NoError
        pieces = [p for p in total.decompose() if abs(p.volume()) > 1e-6]  # ignore slivers
        assert len(pieces) == 1, (kind, name)
        assert 0 < total.volume() <= m.volume() * (1 + 1e-5)
