# SPDX-License-Identifier: GPL-3.0-or-later
"""Decomposition: classification, dependencies over the range of views, cycles, branches."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from jewel_mirror.domain.decomposition import (
    CRYSTAL,
    DIAMOND,
    GOLD,
    Geometry,
    Material,
    Part,
    Scene,
    SceneOptions,
    ViewRange,
    brooch_scene,
    classify,
    decompose,
    pave_band_scene,
    round_stone_points,
    view_directions,
)
from jewel_mirror.domain.errors import JewelError

ENAMEL = Material("diffuse", roughness=0.8, base_colour=(0.1, 0.2, 0.7), name="enamel")


def box_points(centre, half):
    c, h = np.asarray(centre, float), np.asarray(half, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return c + corners * h


def stone(pid, centre, diameter=4.0, jewel="j", material=CRYSTAL, **kw):
    return Part(pid, jewel, "stone", material, Geometry(round_stone_points(centre, diameter), convex=True), **kw)


def prism(pid, centre, half, jewel="j", material=CRYSTAL):
    return Part(pid, jewel, "stone", material, Geometry(box_points(centre, half), convex=True))


# --- classification -----------------------------------------------------------------------
def test_classification_by_material():
    assert classify(GOLD) == "reflective"
    assert classify(CRYSTAL) == "refractive"
    assert classify(ENAMEL) == "opaque"
    onyx = Material("gem", ior=1.54, transmission=0.0, name="onyx")
    assert classify(onyx) == "reflective"  # polished but opaque: env map, nothing behind


def test_frame_directions_cover_the_range():
    d, u, v, alpha = view_directions(ViewRange(yaw_deg=45, pitch_deg=10, step_deg=7.5))
    assert np.allclose(np.linalg.norm(d, axis=1), 1)
    assert np.allclose(np.einsum("ij,ij->i", d, u), 0) and np.allclose(np.einsum("ij,ij->i", d, v), 0)
    centre = d[np.argmax(d @ [0, -1, 0])]
    assert np.allclose(centre, [0, -1, 0])  # camera looks along -Y
    yaw = np.degrees(np.arctan2(d[:, 0], -d[:, 1]))
    assert yaw.min() == pytest.approx(-45) and yaw.max() == pytest.approx(45)
    assert 0 < alpha < math.radians(7.5)


# --- dependencies ---------------------------------------------------------------------------
def test_brooch_crystal_reads_metal():
    dec = decompose(brooch_scene())
    assert dec.shading == {"brooch/crystal": "refractive", "brooch/metal": "reflective"}
    assert dec.depends == {"brooch/crystal": ("brooch/metal",), "brooch/metal": ()}
    assert [u.id for u in dec.units] == ["brooch/metal", "brooch/crystal"]  # back to front
    assert dec.units[1].reads == ("brooch/metal",)
    assert dec.branches == {"brooch": ("brooch",)}


def test_stone_behind_metal_does_not_read_it():
    plate = Part("j/metal", "j", "metal", GOLD, Geometry(box_points((0, 5, 0), (6, 1, 6))))
    hidden = stone("j/stone", (0, 0, 0))
    dec = decompose(Scene([plate, hidden]))
    assert dec.behind["j/metal"] == ("j/stone",)
    assert dec.depends == {"j/metal": (), "j/stone": ()}  # metal reads nothing, stone sees no metal


def test_side_by_side_stones_that_never_overlap_are_independent():
    scene = Scene([stone("j/a", (-4.5, 0, 0)), stone("j/b", (4.5, 0, 0))])
    dec = decompose(scene)
    assert dec.behind == {"j/a": (), "j/b": ()}
    assert all(u.reads == () for u in dec.units) and len(dec.units) == 2


def test_stone_in_front_of_stone_one_way():
    front = stone("j/front", (0, 3, 0))
    back = stone("j/back", (3, -3, 0))
    dec = decompose(Scene([front, back]))
    assert dec.depends == {"j/front": ("j/back",), "j/back": ()}
    assert [u.id for u in dec.units] == ["j/back", "j/front"]


def test_narrow_range_removes_the_dependency():
    front, back = stone("j/front", (0, 3, 0)), stone("j/back", (6, -3, 0))
    wide = decompose(Scene([front, back]))
    narrow = decompose(Scene([front, back], SceneOptions(view=ViewRange(0.0, 0.0))))
    assert wide.depends["j/front"] == ("j/back",)
    assert narrow.depends["j/front"] == ()


def _mutual_pair():
    # Tall prisms side by side: a behind b when turning one way, b behind a the other way.
    return [prism("j/a", (-1.3, 0, 0), (1, 4, 1)), prism("j/b", (1.3, 0, 0), (1, 4, 1))]


def test_mutual_dependency_merged_and_logged():
    dec = decompose(Scene(_mutual_pair()))
    assert dec.depends == {"j/a": ("j/b",), "j/b": ("j/a",)}
    assert len(dec.units) == 1 and dec.units[0].parts == ("j/a", "j/b")
    (entry,) = (e for e in dec.log if e.rule == "cycle_merge")
    assert entry.subjects == ("j/a", "j/b")


def test_mutual_dependency_impostor_rule():
    dec = decompose(Scene(_mutual_pair(), SceneOptions(cycle_rule="impostor")))
    assert len(dec.units) == 2
    reads = {u.id: (u.reads, u.reads_previous) for u in dec.units}
    # Same depth: the tie is broken by id, 'j/a' first; the other edge goes to the last frame.
    assert reads == {"j/a": ((), ("j/b",)), "j/b": (("j/a",), ())}
    (entry,) = (e for e in dec.log if e.rule == "cycle_impostor")
    assert "j/a<-j/b" in entry.detail


def test_no_cycle_when_one_side_is_opaque():
    a, b = _mutual_pair()
    b = Part(b.id, b.jewel, "metal", GOLD, b.geometry)
    dec = decompose(Scene([a, b]))
    assert dec.depends == {"j/a": ("j/b",), "j/b": ()}
    assert not [e for e in dec.log if e.rule.startswith("cycle")]


# --- branches -------------------------------------------------------------------------------
def _brooch_at(jewel, x, y=0.0):
    parts = brooch_scene().parts
    out = []
    for p in parts:
        pts = p.geometry.points + [x, y, 0]
        out.append(
            Part(p.id.replace("brooch", jewel), jewel, p.role, p.material, Geometry(pts, convex=p.geometry.convex))
        )
    return out


def test_distant_jewels_are_separate_branches():
    dec = decompose(Scene(_brooch_at("left", -100) + _brooch_at("right", 100)))
    assert dec.branches == {"left": ("left",), "right": ("right",)}
    assert {u.branch for u in dec.units if u.id.startswith("left")} == {"left"}
    assert any(e.rule == "distant_jewels" for e in dec.log)


def test_close_jewels_that_never_overlap_stay_separate():
    dec = decompose(Scene(_brooch_at("left", -30) + _brooch_at("right", 30), SceneOptions(jewel_distance_mm=1000)))
    assert dec.branches == {"left": ("left",), "right": ("right",)}


def test_jewels_seen_through_each_other_share_a_branch():
    near = [
        stone("a/stone", (0, 10, 0), jewel="a"),
        Part("b/metal", "b", "metal", GOLD, Geometry(box_points((0, 0, 0), (5, 1, 5)))),
    ]
    dec = decompose(Scene(near))
    assert dec.branches == {"a+b": ("a", "b")}
    assert any(e.rule == "jewels_interact" for e in dec.log)


# --- edges against the video ------------------------------------------------------------------
def test_stone_inside_a_convex_plate_has_no_video_edge():
    dec = decompose(brooch_scene(crystal_diameter=4))
    edge = {u.id: u.video_edge for u in dec.units}
    assert edge == {"brooch/metal": True, "brooch/crystal": False}
    assert any(e.rule == "inside_silhouette" and e.subjects == ("brooch/crystal",) for e in dec.log)


def test_big_crystal_or_open_plate_keeps_the_edge():
    assert all(u.video_edge for u in decompose(brooch_scene()).units)
    assert all(u.video_edge for u in decompose(brooch_scene(crystal_diameter=4, plate_convex=False)).units)


# --- input validation -----------------------------------------------------------------------
def test_invisible_parts_are_left_out_and_logged():
    parts = brooch_scene().parts
    parts[1] = Part(parts[1].id, "brooch", "stone", CRYSTAL, parts[1].geometry, visible=False)
    dec = decompose(Scene(parts))
    assert [u.id for u in dec.units] == ["brooch/metal"]
    assert dec.log[0].rule == "invisible" and dec.log[0].subjects == ("brooch/crystal",)


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda ps: ps + [ps[0]], "parts[2].id"),
        (lambda ps: [Part("x", "j", "gem", CRYSTAL, ps[0].geometry)], "parts[0].role"),
        (lambda ps: [Part("x", "j", "stone", Material("gem", ior=7.0), ps[0].geometry)], "parts[0].material.ior"),
        (lambda ps: [Part("x", "j", "stone", CRYSTAL, Geometry(np.full((3, 3), np.nan)))], "parts[0].geometry.points"),
    ],
)
def test_bad_scene_raises_jewel_error(change, field):
    with pytest.raises(JewelError) as info:
        decompose(Scene(change(brooch_scene().parts)))
    assert info.value.field == field


def test_an_invisible_part_with_bad_points_is_still_refused():
    bad = Part("x", "j", "stone", CRYSTAL, Geometry(np.full((3, 3), np.nan)), visible=False)
    for parts in ([bad], [*brooch_scene().parts, bad]):
        with pytest.raises(JewelError) as info:
            decompose(Scene(parts))
        assert info.value.field == f"parts[{len(parts) - 1}].geometry.points"


def test_bad_options_raise_jewel_error():
    with pytest.raises(JewelError) as info:
        decompose(Scene(brooch_scene().parts, SceneOptions(cycle_rule="raytrace")))
    assert info.value.field == "options.cycle_rule"


# --- conservative over the continuous range ----------------------------------------------------
def _hull_overlap_2d(p, q):
    """Exact overlap of the convex hulls of two 2D point sets (separating axis theorem)."""
    for pts, other in ((p, q), (q, p)):
        for eq in ConvexHull(pts).equations:  # n . x + c <= 0 inside
            if np.min(other @ eq[:2] + eq[2]) > 1e-9:
                return False
    return True


@settings(max_examples=60, deadline=None)
@given(
    dx=st.floats(-8, 8),
    dy=st.floats(-8, 8),
    dz=st.floats(-3, 3),
    yaw=st.floats(-45, 45),
    pitch=st.floats(-10, 10),
    tilt=st.floats(-0.6, 0.6),
)
def test_every_overlap_in_the_range_is_found(dx, dy, dz, yaw, pitch, tilt):
    a = stone("j/a", (0, 0, 0), 3.0)
    b = Part(
        "j/b", "j", "stone", DIAMOND, Geometry(round_stone_points((dx, dy, dz), 2.5, (tilt, 1.0, 0.0)), convex=True)
    )
    dec = decompose(Scene([a, b]))
    psi, theta = math.radians(yaw), math.radians(pitch)
    d = np.array([math.cos(theta) * math.sin(psi), -math.cos(theta) * math.cos(psi), -math.sin(theta)])
    u = np.array([math.cos(psi), math.sin(psi), 0.0])
    v = np.cross(u, d)
    basis = np.stack([u, v], 1)
    pa, pb = a.geometry.points @ basis, b.geometry.points @ basis
    if _hull_overlap_2d(pa, pb):
        assert dec.behind["j/a"] == ("j/b",) or dec.behind["j/b"] == ("j/a",)
        # and the one found behind is the farther one along d somewhere
        if np.max(b.geometry.points @ d) < np.min(a.geometry.points @ d):
            assert dec.behind["j/b"] == ("j/a",)
        if np.max(a.geometry.points @ d) < np.min(b.geometry.points @ d):
            assert dec.behind["j/a"] == ("j/b",)


# --- scale --------------------------------------------------------------------------------
def test_thousand_stone_pave_does_linear_work():
    """Work sizes, not seconds (the benchmark prints those): a pave of identical instances is
    tested among neighbours only, a few pairs per stone, and gives the same units as the full
    search of every overlapping pair."""
    scene = pave_band_scene(1000)
    dec = decompose(scene)
    assert sum(len(u.parts) for u in dec.units) == 1000
    assert dec.stats["candidate_pairs"] < 8 * 1000
    (entry,) = (e for e in dec.log if e.rule == "instances_one_cycle")
    assert entry.subjects == ("band/stone",) and "999 identical instances" in entry.detail
    for part in scene.parts:
        part.instance_of = None
    full = decompose(scene)
    assert full.stats["candidate_pairs"] > 8 * dec.stats["candidate_pairs"]
    assert not [e for e in full.log if e.rule == "instances_one_cycle"]
    assert [(u.parts, u.reads, u.shading) for u in dec.units] == [(u.parts, u.reads, u.shading) for u in full.units]


def test_a_subset_of_directions_finds_a_subset_of_the_relations():
    """The first, coarse test of a group's neighbour pairs (a few of the sampled directions)
    may miss relations but never invents one, and concludes no containment: what makes its
    one-cycle conclusion safe."""
    from jewel_mirror.domain.decomposition import geometry as dm

    scene = pave_band_scene(200)
    parts = sorted(scene.parts, key=lambda p: p.id)
    d, u, v, alpha = dm.view_directions(scene.options.view)
    proj = dm._Projected(parts, d, u, v)
    pairs = dm._candidate_pairs(proj, np.arange(len(parts)), scene.options.view)
    dirs = dm._coarse_directions(d)
    assert 0 < len(dirs) < len(d) and int(np.argmax(d @ [0.0, -1.0, 0.0])) in dirs
    full = dm._order_pairs(proj, pairs, d, alpha)
    coarse = dm._order_pairs(proj, pairs, d, alpha, dirs)
    for found_coarse, found_full in zip(coarse[:2], full[:2]):
        assert not np.any(found_coarse & ~found_full)
        assert found_coarse.sum() > 0.5 * found_full.sum()  # most are seen at the corners
    assert not coarse[2].any() and not coarse[3].any()


def test_instances_that_do_not_form_one_cycle_are_searched_fully():
    """Identical stones side by side on a plate, seen only in front of it: no cycle among
    neighbours, so every pair is tested, and the result is the one without the shortcut."""
    plate = Part("j/plate", "j", "metal", GOLD, Geometry(box_points((0, -2, 0), (20, 1, 3))))
    stones = [
        Part(
            f"j/s{k}",
            "j",
            "stone",
            CRYSTAL,
            Geometry(round_stone_points((-15 + 6.0 * k, 1.0, 0), 2.0), convex=True),
            instance_of="j/s",
        )
        for k in range(6)
    ]
    declared = decompose(Scene([plate, *stones], SceneOptions(view=ViewRange(10.0, 5.0))))
    for s_ in stones:
        s_.instance_of = None
    plain = decompose(Scene([plate, *stones], SceneOptions(view=ViewRange(10.0, 5.0))))
    assert not [e for e in declared.log if e.rule == "instances_one_cycle"]
    assert declared.depends == plain.depends
    assert all(declared.depends[s_.id] == ("j/plate",) for s_ in stones)
    assert [u.id for u in declared.units] == [u.id for u in plain.units]


def test_instances_under_the_impostor_rule_are_searched_fully():
    dec = decompose(pave_band_scene(120, SceneOptions(cycle_rule="impostor")))
    assert not [e for e in dec.log if e.rule == "instances_one_cycle"]


def test_outer_points_contain_the_hull_with_few_vertices():
    from jewel_mirror.domain.decomposition import outer_points

    pts = np.random.default_rng(3).normal(size=(400, 3)) * [3.0, 1.0, 2.0]
    outer = outer_points(pts, 24)
    assert outer.shape == (24, 3)
    eq = ConvexHull(outer).equations
    assert np.all(pts @ eq[:, :3].T + eq[:, 3] <= 1e-9)  # every point inside
    assert outer_points(pts[:20], 24) is None  # few points: use them as they are


# --- from the authoring side ------------------------------------------------------------------
def test_scene_from_built_jewel_duck_typed():
    from types import SimpleNamespace

    from jewel_mirror.domain.decomposition import disc_points, hull_points, scene_from_built

    stone_mesh = SimpleNamespace(vertices=round_stone_points((0, 0, 0), 1.3, (0, 0, 1)))
    plate_mesh = SimpleNamespace(
        vertices=disc_points((0, 0, 0), 8, 1.5) @ np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], float)
    )  # front towards +z, like the authoring's
    shift = [np.eye(4) for _ in range(3)]
    for k, m in enumerate(shift):
        m[:3, 3] = [2.0 * (k - 1), 0, 0.8]

    def part(pid, role, material, mesh, instances=None):
        mats = np.eye(4)[None] if instances is None else np.array(instances)
        return SimpleNamespace(
            id=pid, role=role, material=material, mesh=mesh, instances=instances, world_matrices=lambda: mats
        )

    built = SimpleNamespace(
        config=SimpleNamespace(name="pin"),
        parts=[part("base", "metal", "gold", plate_mesh), part("row.stones", "stone", "diamond", stone_mesh, shift)],
    )
    rx = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)  # +z -> +y
    scene = scene_from_built(built, lambda bp: GOLD if bp.material == "gold" else DIAMOND, to_mirror=rx)
    assert [p.id for p in scene.parts] == [
        "pin/base",
        "pin/row.stones#0000",
        "pin/row.stones#0001",
        "pin/row.stones#0002",
    ]
    stone_y = scene.parts[1].geometry.bounds[:, 1]
    assert stone_y.min() > -0.6  # now in front of the plate along +y, facing the camera
    dec = decompose(scene)
    assert all("pin/base" in dec.depends[f"pin/row.stones#000{k}"] for k in range(3))
    assert dec.depends["pin/base"] == ()
    assert len(hull_points(np.random.default_rng(0).normal(size=(500, 3)))) < 500


def test_instances_are_projected_once_per_rotation_with_the_same_extents():
    """A pave's stones (instances of one mesh, Geometry.frame) are projected once per distinct
    rotation and moved: the same 8-DOPs and depth intervals as projecting every instance's own
    points; instances that are nearly all rotated differently take the direct path."""
    from types import SimpleNamespace

    from jewel_mirror.domain.decomposition import from_built, geometry

    stone = SimpleNamespace(
        vertices=from_built.hull_points(
            np.concatenate([round_stone_points((0, 0, 0), 1.3, (0, 0, 1), 24), [[0.1, 0.2, -0.5]]])
        )
    )
    rng = np.random.default_rng(3)

    def turned(angle, scale=1.0):
        c, s = math.cos(angle), math.sin(angle)
        m = np.eye(4)
        m[:3, :3] = scale * np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        return m

    rows = []  # 4 rotations (one scaled) x 6 stones along x, shuffled
    for k in range(24):
        m = turned(0.3 * (k % 4), 1.2 if k % 4 == 3 else 1.0)
        m[:3, 3] = [1.6 * (k // 4), 0.0, 3.0] + 0.01 * rng.normal(size=3)
        rows.append(m)
    rows = [rows[i] for i in rng.permutation(len(rows))]
    for instances, framed in ((rows, True), ([turned(0.1 * k) for k in range(6)], False)):
        built = SimpleNamespace(
            config=SimpleNamespace(name="j"),
            parts=[
                SimpleNamespace(
                    id="s",
                    role="stone",
                    material="diamond",
                    mesh=stone,
                    instances=instances,
                    world_matrices=lambda instances=instances: np.array(instances),
                )
            ],
        )
        scene = from_built.scene_from_built(built, lambda bp: DIAMOND)
        parts = sorted(scene.parts, key=lambda p: p.id)
        assert all(p.geometry.frame is not None for p in parts)
        d, u, v, _ = geometry.view_directions(scene.options.view)
        proj = geometry._Projected(parts, d, u, v)
        cols = np.ascontiguousarray(proj.axes.transpose(1, 0, 2).reshape(-1, 3).T)
        assert proj._project_instances(parts, list(range(len(parts))), cols, len(d)) == framed
        for i, p in enumerate(parts):
            pts = p.geometry.points if p.geometry.outer is None else p.geometry.outer
            values = (pts @ cols).reshape(len(pts), 5, len(d))
            assert np.allclose(proj.lo[i], values.min(axis=0), rtol=0, atol=1e-5)
            assert np.allclose(proj.hi[i], values.max(axis=0), rtol=0, atol=1e-5)


def test_projected_extents_are_the_per_direction_extremes_of_each_parts_points():
    """_Projected computes every part's 8-DOP and depth interval for all directions in blocks
    of parts with the same point count: the same float32 values as projecting each part's
    points on each direction's axes one by one (mixed point counts: outer points and not)."""
    from jewel_mirror.domain.decomposition import geometry as dec

    scene = pave_band_scene(60)
    parts = sorted(scene.parts, key=lambda p: p.id)
    for p in parts[1::3]:
        p.geometry.outer = dec.outer_points(p.geometry.points, 8)
    d, u, v, _ = dec.view_directions(scene.options.view)
    proj = dec._Projected(parts, d, u, v)
    for i, p in enumerate(parts):
        pts = p.geometry.points if p.geometry.outer is None else p.geometry.outer
        for j in range(len(d)):
            values = pts @ proj.axes[j].T  # (points, 5)
            assert np.array_equal(proj.lo[i, :, j], values.min(axis=0).astype(np.float32))
            assert np.array_equal(proj.hi[i, :, j], values.max(axis=0).astype(np.float32))
