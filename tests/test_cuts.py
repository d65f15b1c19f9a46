# SPDX-License-Identifier: GPL-3.0-or-later
"""Generated gemstone cuts: health, facet structure, trade counts, weights, sizing, fuzzing."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jewel_mirror.domain import cuts, mesh
from jewel_mirror.domain.errors import JewelError

DIAMOND = 3.52  # g/cm3
CATALOGUE = json.loads(
    (Path(cuts.__file__).resolve().parent.parent / "data" / "cuts.json").read_text(encoding="utf-8")
)["cuts"]


@pytest.fixture(scope="module")
def default_stones():
    return {cut: cuts.build_stone(cut, 6.5) for cut in cuts.CUT_NAMES}


def _planar_residual(m: mesh.Mesh) -> float:
    """Largest distance of a facet's vertex from the best-fit plane of that facet."""
    worst = 0.0
    for fid in np.unique(m.facets):
        idx = np.unique(m.faces[m.facets == fid])
        pts = m.vertices[idx]
        centred = pts - pts.mean(axis=0)
        normal = np.linalg.svd(centred)[2][-1]
        worst = max(worst, float(np.abs(centred @ normal).max()))
    return worst


def test_names_and_params():
    assert len(cuts.CUT_NAMES) >= 17
    required = {
        "round",
        "oval",
        "cushion",
        "pear",
        "marquise",
        "princess",
        "baguette",
        "square",
        "emerald",
        "asscher",
        "radiant",
        "flanders",
        "octagon",
        "heart",
        "trillion",
        "trilliant",
        "triangle",
    }
    assert required <= set(cuts.CUT_NAMES)
    assert set(CATALOGUE) == set(cuts.CUT_NAMES)
    for cut in cuts.CUT_NAMES:
        params = cuts.cut_params(cut)
        defaults = cuts.default_proportions(cut)
        assert set(params) == set(defaults)
        for name, p in params.items():
            assert p.name == name and p.minimum <= p.default <= p.maximum
    assert "ratio" in cuts.cut_params("oval") and "ratio" not in cuts.cut_params("round")
    assert cuts.default_proportions("round")["pavilion_angle"] == pytest.approx(40.8)


@pytest.mark.parametrize("cut", cuts.CUT_NAMES)
def test_default_stone_is_a_healthy_faceted_solid(cut, default_stones):
    stone = default_stones[cut]
    report = mesh.check(stone.mesh)
    assert report.ok, report.problems()
    assert report.shells == 1
    # every face lies on its facet plane
    assert _planar_residual(stone.mesh) < 1e-9 * stone.width
    # outward normals: each facet's normal points away from the centroid
    centre = stone.mesh.vertices.mean(axis=0)
    tri = stone.mesh.vertices[stone.mesh.faces]
    outward = np.einsum("ij,ij->i", stone.mesh.face_normals(), tri.mean(axis=1) - centre)
    assert (outward > 0).mean() > 0.95  # all for convex cuts; the heart's cleft walls aside
    # frame: girdle about z = 0, width along X, centred in XY
    b = stone.mesh.bounds()
    assert b[1, 0] - b[0, 0] == pytest.approx(6.5, rel=1e-9)
    assert np.abs(b[0, :2] + b[1, :2]).max() < 1e-6
    assert stone.table_z > stone.girdle_top >= 0 >= stone.girdle_bottom > stone.culet_z
    assert stone.depth == pytest.approx(stone.table_z - stone.culet_z)
    assert stone.outline.shape[1] == 2 and len(stone.outline) >= 3
    x, y = stone.outline[:, 0], stone.outline[:, 1]
    assert np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0  # counter-clockwise
    assert stone.volume() > 0 and stone.carat(DIAMOND) > 0


@pytest.mark.parametrize("cut", cuts.CUT_NAMES)
def test_facet_counts_match_the_trade(cut, default_stones):
    counts = cuts.facet_counts(default_stones[cut])
    entry = CATALOGUE[cut]
    trade = entry["trade_facets"]
    total = counts["total"]
    assert total == entry["generated"]
    quoted = total + counts.get("girdle", 0) if trade.get("counts_girdle") else total
    if trade["match"] == "exact":
        assert quoted == trade["count"]
        if "with_culet" in trade:  # the trade's count with a culet (round 58, radiant 70)
            with_culet = cuts.facet_counts(cuts.build_stone(cut, 6.5, {"culet": 0.02}))
            assert with_culet["total"] == trade["with_culet"]
    elif trade["match"] == "range":
        assert trade["min"] <= quoted <= trade["max"]
    else:  # a documented simpler variant of the cut
        assert trade["match"] == "deviation" and entry["note"]


def test_round_brilliant_structure():
    stone = cuts.build_stone("round", 6.5)
    counts = cuts.facet_counts(stone)
    assert counts == {
        "table": 1,
        "star": 8,
        "bezel": 8,
        "upper_girdle": 16,
        "pavilion_main": 8,
        "lower_girdle": 16,
        "girdle": 64,
        "total": 57,
    }
    with_culet = cuts.build_stone("round", 6.5, {"culet": 0.02})
    assert cuts.facet_counts(with_culet)["total"] == 58
    assert cuts.facet_counts(cuts.build_stone("emerald", 8.0, {"culet": 0.02}))["total"] == 58
    # crown and pavilion angles are the requested ones (measured on the mesh)
    m = stone.mesh
    normals = m.face_normals()
    kinds = np.array(m.facet_kinds)[m.facets]
    bezel = normals[kinds == "bezel"][0]
    main = normals[kinds == "pavilion_main"][0]
    assert math.degrees(math.acos(bezel[2])) == pytest.approx(34.5, abs=1e-6)
    assert math.degrees(math.acos(-main[2])) == pytest.approx(40.8, abs=1e-6)
    # depth: crown 15.1 % + girdle 3 % + pavilion 43.1 % of the diameter
    assert stone.depth / 6.5 == pytest.approx(
        math.tan(math.radians(34.5)) * 0.22 + 0.03 + math.tan(math.radians(40.8)) / 2
    )


def _degrees(m: mesh.Mesh) -> np.ndarray:
    """Number of facets meeting at each vertex."""
    degree = np.zeros(len(m.vertices), dtype=int)
    for fid in range(len(m.facet_kinds)):
        degree[np.unique(m.faces[m.facets == fid])] += 1
    return degree


def _facet_angles(m: mesh.Mesh, kind: str) -> np.ndarray:
    """Tilt from the girdle plane (deg) of each facet of ``kind``, in facet-id order."""
    normals = m.face_normals()
    out = []
    for fid in np.flatnonzero(np.array(m.facet_kinds) == kind):
        out.append(math.degrees(math.acos(abs(normals[m.facets == fid][0][2]))))
    return np.array(out)


def test_radiant_has_the_70_facet_trade_structure():
    # the default has a small culet (0.01): the trade's 70; pointed (culet 0) it has 69
    brilliant_crown = {"table": 1, "star": 8, "bezel": 8, "upper_girdle": 16}
    pavilion = {"pavilion_main": 8, "lower_girdle": 16, "pavilion_tier_1": 8, "pavilion_tier_2": 4}
    default = cuts.build_stone("radiant", 6.5)
    assert cuts.default_proportions("radiant")["culet"] == 0.01
    assert cuts.facet_counts(default) == {**brilliant_crown, **pavilion, "culet": 1, "girdle": 64, "total": 70}
    assert 70 == CATALOGUE["radiant"]["trade_facets"]["count"] == CATALOGUE["radiant"]["generated"]
    assert mesh.check(default.mesh).ok and _planar_residual(default.mesh) < 1e-9 * 6.5
    stone = cuts.build_stone("radiant", 6.5, {"culet": 0.0})
    assert cuts.facet_counts(stone) == {**brilliant_crown, **pavilion, "girdle": 64, "total": 69}
    crown = sum(brilliant_crown.values())
    assert crown == 33 and 69 - crown == 36  # pavilion 36 pointed, 37 with the culet
    m = stone.mesh
    # in every column (facet ids follow the mains 0..7; tier 2 holds the corners 1, 3, 5, 7)
    # each pavilion row is shallower than the row above it, as a convex pavilion must be
    mains, tier_1 = _facet_angles(m, "pavilion_main"), _facet_angles(m, "pavilion_tier_1")
    assert (tier_1 < mains - 2.0).all()
    assert (_facet_angles(m, "pavilion_tier_2") < tier_1[1::2] - 2.0).all()
    # the main angle is the requested one across the width (side mains at +-X)
    assert _facet_angles(m, "pavilion_main").max() == pytest.approx(41.0, abs=1e-6)
    # mains are pentagons (girdle, 2 lower-half points, 2 break points); pointed, the 4
    # corner tier-2 facets meet in the single culet point
    vertex_counts = _facet_vertex_counts(m, "pavilion_main")
    assert set(vertex_counts) == {5}
    degree = _degrees(m)
    assert degree[np.argmin(m.vertices[:, 2])] == 4
    assert (np.abs(m.vertices[:, 2] - m.vertices[:, 2].min()) < 1e-9 * stone.width).sum() == 1
    assert mesh.check(m).ok and _planar_residual(m) < 1e-9 * stone.width


def test_flanders_has_the_61_facet_trade_structure():
    stone = cuts.build_stone("flanders", 6.5)
    assert cuts.facet_counts(stone) == {
        "table": 1,
        "star": 8,
        "bezel": 8,
        "upper_girdle": 16,
        "pavilion_main": 8,
        "lower_girdle": 16,
        "pavilion_tier_1": 4,
        "girdle": 64,
        "total": 61,
    }
    assert cuts.facet_counts(cuts.build_stone("flanders", 6.5, {"culet": 0.02}))["total"] == 62
    m = stone.mesh
    # the 4 corner rows are shallower than the mains and meet in a 4-fold culet point
    assert (_facet_angles(m, "pavilion_tier_1") < _facet_angles(m, "pavilion_main")[1::2] - 2.0).all()
    degree = _degrees(m)
    assert degree[np.argmin(m.vertices[:, 2])] == 4
    tier_centres = [
        m.vertices[np.unique(m.faces[m.facets == fid])].mean(axis=0)
        for fid in np.flatnonzero(np.array(m.facet_kinds) == "pavilion_tier_1")
    ]
    assert all(abs(abs(c[0]) - abs(c[1])) < 1e-9 * stone.width for c in tier_centres)  # corners
    assert sorted(_facet_vertex_counts(m, "pavilion_main")) == [5] * 4 + [6] * 4
    assert mesh.check(m).ok and _planar_residual(m) < 1e-9 * stone.width


def test_tiered_cuts_refuse_impossible_combinations():
    # a culet so large on long lower halves that it swallows the radiant's corner tier
    with pytest.raises(JewelError) as err:
        cuts.build_stone("radiant", 6.5, {"culet": 0.1, "lower_half": 0.9})
    assert err.value.field == "stone.proportions.culet"


def test_zero_girdle_and_extremes_stay_closed():
    for cut in cuts.CUT_NAMES:
        stone = cuts.build_stone(cut, 0.5, {"girdle": 0.0})
        assert mesh.check(stone.mesh).ok, cut
        assert stone.girdle_top == 0.0
    for props in (
        {"pavilion_angle": 30.0},
        {"pavilion_angle": 60.0},
        {"crown_angle": 10.0},
        {"crown_angle": 55.0},
        {"table": 0.2},
        {"culet": 0.1},
    ):
        assert mesh.check(cuts.build_stone("round", 30.0, props).mesh).ok, props


@pytest.mark.parametrize("diameter,published", [(6.5, 1.00), (5.2, 0.50), (4.1, 0.25), (8.2, 2.00)])
def test_round_carat_against_trade_formula_and_size_chart(diameter, published):
    stone = cuts.build_stone("round", diameter)
    ct = stone.carat(DIAMOND)
    trade = diameter**2 * stone.depth * 0.0061
    assert ct == pytest.approx(trade, rel=0.03)
    assert cuts.trade_carat_estimate("round", diameter, diameter, stone.depth) == pytest.approx(trade)
    if diameter == 6.5:  # the reference case: 6.5 mm ~ 1.00 ct within 3 % at the ideal defaults
        assert ct == pytest.approx(published, rel=0.03)
    # Size charts quote nominal diameters rounded to 0.1 mm (+-0.05 mm is +-2.3..3.7 % in
    # weight at these sizes) for stones of about 60 % depth; the ideal default here is 61.3 %
    # deep (3 % girdle), which adds 2 %. 8 % covers both; the mesh is 2..4.4 % heavier.
    assert ct == pytest.approx(published, rel=0.08)
    # with the thinner girdle the charts assume (2 %, 60.3 % deep) the chart holds to ~3 %
    thin = cuts.build_stone("round", diameter, {"girdle": 0.02}).carat(DIAMOND)
    assert thin == pytest.approx(published, rel=0.035)


# Trade formulas beyond the round are rougher: they assume the trade's typical outline fullness
# and depth split, tabulate the factor only by length-to-width ratio and are quoted to +-10 %
# ("weight correction can range up to 10 %", Octonus). Where the factor is published for that
# very shape and our outline follows it (oval, pear, marquise, heart, emerald, square, baguette)
# we hold 5 %. Where the factor is a shared or assumed one that ignores the corner size or side
# bow of our outline (cushion, princess, radiant, flanders, asscher, octagon, triangles) 18 %:
# e.g. a regular octagon has 17 % less area than the square its 0.0080 factor was fitted on.
# The straight-sided trillion has only half the length x width in area; the 0.0057 triangle
# factor is fitted on the curved-sided stones the trade usually sells (our trilliant), so the
# straight one weighs 25-30 % less than the formula says: 30 %.
# Pear and marquise 7 %: with the trade's lower halves (77 % of the way to the culet, which
# take 2.6-2.8 % more weight off than the old ~17 % ones did) our circular-arc outlines at the
# default proportions weigh 5.3 % (pear) and 6.1 % (marquise) less than the shape's published
# factor, inside the formula's own +-10 %.
_TOLERANCE = {
    "trillion": 0.30,
    "round": 0.03,
    "oval": 0.05,
    "pear": 0.07,
    "marquise": 0.07,
    "heart": 0.05,
    "emerald": 0.05,
    "square": 0.05,
    "baguette": 0.05,
}


@pytest.mark.parametrize("cut", cuts.CUT_NAMES)
def test_carat_against_trade_formula(cut, default_stones):
    stone = default_stones[cut]
    trade = cuts.trade_carat_estimate(cut, stone.width, stone.length, stone.depth)
    assert stone.carat(DIAMOND) == pytest.approx(trade, rel=_TOLERANCE.get(cut, 0.18))


@pytest.mark.parametrize("cut", cuts.CUT_NAMES)
def test_width_for_carat_round_trips(cut):
    props = cuts.default_proportions(cut)
    for carat in (0.01, 0.5, 1.0, 3.0):
        width = cuts.width_for_carat(cut, carat, DIAMOND, props)
        stone = cuts.build_stone(cut, width, props)
        assert stone.carat(DIAMOND) == pytest.approx(carat, rel=1e-9)
    with pytest.raises(JewelError) as err:
        cuts.width_for_carat(cut, 1e4, DIAMOND)
    assert err.value.field == "stone.carat"


def test_errors_name_the_field():
    with pytest.raises(JewelError) as err:
        cuts.build_stone("round", 6.5, {"pavilion_angle": 80.0}, field="parts[2]")
    assert err.value.field == "parts[2].proportions.pavilion_angle"
    with pytest.raises(JewelError) as err:
        cuts.build_stone("round", 6.5, {"ratio": 1.3})
    assert err.value.field == "stone.proportions.ratio"
    with pytest.raises(JewelError) as err:
        cuts.build_stone("round", 0.1)
    assert err.value.field == "stone.width"
    with pytest.raises(JewelError) as err:
        cuts.build_stone("round", float("nan"))
    assert err.value.field == "stone.width"
    with pytest.raises(JewelError) as err:
        cuts.build_stone("rose", 6.5)
    assert err.value.field == "stone.cut"
    with pytest.raises(JewelError) as err:  # star so long the upper halves vanish
        cuts.build_stone("pear", 6.5, {"star": 0.9, "table": 0.85})
    assert err.value.field.startswith("stone.proportions.")
    with pytest.raises(JewelError):
        cuts.cut_params("rose")


def _value(p: cuts.Param):
    span = p.maximum - p.minimum
    return st.one_of(
        st.just(p.default),
        st.just(p.minimum),
        st.just(p.maximum),
        st.floats(p.minimum, p.maximum),
        st.floats(p.minimum - 0.5 * span - 1, p.maximum + 0.5 * span + 1),
        st.sampled_from([float("nan"), float("inf"), -1.0, 0.0]),
    )


@st.composite
def _requests(draw):
    cut = draw(st.sampled_from(cuts.CUT_NAMES))
    params = cuts.cut_params(cut)
    names = draw(st.lists(st.sampled_from(sorted(params)), unique=True))
    props = {name: draw(_value(params[name])) for name in names}
    width = draw(st.one_of(st.just(0.5), st.just(30.0), st.floats(0.5, 30.0), st.floats(0.0, 40.0)))
    return cut, width, props


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_requests())
def test_fuzz_stone_or_named_error(request):
    cut, width, props = request
    params = cuts.cut_params(cut)
    try:
        stone = cuts.build_stone(cut, width, props)
    except JewelError as err:
        assert err.field == "stone.width" or err.field.startswith("stone.proportions.")
        assert err.field.split(".")[-1] in set(params) | {"width"}
        return
    report = mesh.check(stone.mesh)
    assert report.ok, (cut, width, props, report.problems())
    assert np.isfinite(stone.mesh.vertices).all()
    assert math.isfinite(stone.carat(DIAMOND)) and stone.carat(DIAMOND) > 0
    counts = cuts.facet_counts(stone)
    entry = CATALOGUE[cut]
    culet = 1 if props.get("culet", params["culet"].default) > 0 else 0
    default_culet = 1 if params["culet"].default > 0 else 0
    assert counts["total"] == entry["generated"] + culet - default_culet


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(cuts.CUT_NAMES), st.floats(0.005, 20.0))
def test_fuzz_width_for_carat(cut, carat):
    try:
        width = cuts.width_for_carat(cut, carat, DIAMOND)
    except JewelError as err:
        assert err.field == "stone.carat"
        return
    assert cuts.WIDTH_RANGE[0] <= width <= cuts.WIDTH_RANGE[1]
    assert cuts.build_stone(cut, width).carat(DIAMOND) == pytest.approx(carat, rel=1e-9)


def _facet_vertex_counts(m: mesh.Mesh, kind: str) -> list[int]:
    out = []
    for fid in np.flatnonzero(np.array(m.facet_kinds) == kind):
        out.append(len(np.unique(m.faces[m.facets == fid])))
    return out


def test_round_facets_meet_at_their_meetpoints():
    m = cuts.build_stone("round", 6.5).mesh
    assert _facet_vertex_counts(m, "table") == [8]  # octagonal table
    assert set(_facet_vertex_counts(m, "star")) == {3}  # table edge + star point
    assert set(_facet_vertex_counts(m, "bezel")) == {4}  # kites: table corner .. girdle
    assert set(_facet_vertex_counts(m, "pavilion_main")) == {4}  # culet, 2 lower points, girdle
    # 5 facets meet at each star point, 6 (with the girdle) at each bezel/main junction
    degree = np.zeros(len(m.vertices), dtype=int)
    for fid in range(len(m.facet_kinds)):
        degree[np.unique(m.faces[m.facets == fid])] += 1
    crown = m.vertices[:, 2] > 0
    assert (degree[crown] == 5).sum() >= 8


def test_heart_has_its_cleft():
    stone = cuts.build_stone("heart", 10.0)
    top = stone.mesh.vertices[:, 1].max()
    outline = stone.outline
    centre_top = outline[np.abs(outline[:, 0]) < 0.05, 1].max()
    assert top - centre_top > 0.1 * stone.length  # the notch is there (default 15 % deep)
    assert cuts.facet_counts(stone)["cleft"] == 2
    assert mesh.check(stone.mesh).ok


def test_every_cut_is_its_convex_planes():
    """A cut stone is the intersection of its facet planes: one plane per facet, every vertex
    inside all of them, and a point is inside the stone exactly when it is inside every plane
    (the runtime's gem shader traces rays against these planes)."""
    from jewel_mirror.domain.cuts import CUT_NAMES, build_stone
    from jewel_mirror.domain.mesh import convex_planes, facet_polygons

    rng = np.random.default_rng(7)
    for cut in CUT_NAMES:
        stone = build_stone(cut, 6.5)
        planes, why = convex_planes(stone.mesh.vertices, facet_polygons(stone.mesh))
        if cut == "heart":  # its cleft makes it concave: refused, said why
            assert planes is None and "not convex" in why
            continue
        assert planes is not None, (cut, why)
        assert len(planes) == stone.mesh.facet_count(), cut
        np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1.0)
        lo, hi = stone.mesh.bounds()
        pts = rng.uniform(lo - 0.5, hi + 0.5, size=(4000, 3))
        inside_planes = np.all(pts @ planes[:, :3].T <= planes[:, 3], axis=1)
        from scipy.spatial import Delaunay

        inside_mesh = Delaunay(stone.mesh.vertices).find_simplex(pts) >= 0  # the hull: the stone
        assert (inside_planes == inside_mesh).mean() > 0.999, cut


def test_convex_planes_refuses_what_bounds_no_stone():
    from jewel_mirror.domain.mesh import convex_planes

    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    assert convex_planes(square, [[0, 1, 2, 3]])[0] is None  # one plane: no volume
    cube = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    faces = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    planes, why = convex_planes(cube, faces)
    assert planes is not None and len(planes) == 6, why
    warped = cube.copy()
    warped[7] += [0.0, 0.0, 0.2]  # one corner out of its three facets' planes
    assert convex_planes(warped, faces)[1].startswith("polygon")
    assert convex_planes(np.zeros((3, 3)), [[0, 1, 2]]) == (None, "no extent")
    flat = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 1]], float)
    assert "no area" in convex_planes(flat, [[0, 1, 2]])[1]
