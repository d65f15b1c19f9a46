# SPDX-License-Identifier: GPL-3.0-or-later
"""Weights, spacing checks and the product report, against numbers worked out by hand."""

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from jewel_mirror.domain import build, catalogue, config, report, weights

ROOT = Path(__file__).resolve().parents[1]


def jewel(parts, metal="gold_18k_yellow", name="test_jewel", **options):
    data = {"format": config.FORMAT, "version": 1, "name": name, "metal": metal, "parts": parts}
    if options:
        data["options"] = options
    return build.build(config.parse(data))


FLAT_BAND = {
    "id": "band",
    "kind": "shank",
    "params": {"inner_diameter": 18.0, "width": 3.0, "thickness": 2.0, "profile": "flat", "segments": 720},
}


def test_flat_band_weighs_what_the_annulus_formula_says():
    w = weights.jewel_weights(jewel([FLAT_BAND]))
    r, t, width = 9.0, 2.0, 3.0
    annulus = math.pi * ((r + t) ** 2 - r**2) * width  # 376.99 mm3
    (gold,) = w.metals
    # 720 segments: the polygon's area deficit is ~ (2 pi / 720)^2 / 6 = 1.3e-5
    assert gold.volume_mm3 == pytest.approx(annulus, rel=1e-3)
    assert gold.grams == pytest.approx(annulus / 1000 * catalogue.metal("gold_18k_yellow").density, rel=1e-3)


def test_overlapping_metal_is_counted_once():
    second = dict(FLAT_BAND, id="twin", location=[0.0, 1.0, 0.0])  # same band, 1 mm along Y
    w = weights.jewel_weights(jewel([FLAT_BAND, second]))
    (gold,) = w.metals
    single = math.pi * (11.0**2 - 9.0**2) * 3.0
    # the union is one band 4 mm wide, not two of 3 mm
    assert gold.volume_mm3 == pytest.approx(single * 4.0 / 3.0, rel=2e-3)
    assert gold.summed_volume_mm3 == pytest.approx(2 * single, rel=2e-3)


def test_two_alloys_overlapping_share_no_volume():
    cfg = json.loads((ROOT / "examples" / "solitaire_ring.json").read_text())
    j = build.build(config.parse(cfg))
    w = weights.jewel_weights(j)
    solids = [weights.to_manifold(p.mesh, p.matrix) for p in j.parts if p.role == "metal"]
    stones = [weights.to_manifold(p.mesh, p.matrix) for p in j.parts if p.role == "stone"]
    total = weights.union_volume(solids, stones)
    assert sum(m.volume_mm3 for m in w.metals) == pytest.approx(total, rel=1e-9)
    assert {m.metal for m in w.metals} == {"gold_18k_yellow", "platinum_950"}
    # the same with manifold3d alone, no cutter left out: leaving out the cutters whose boxes
    # miss a body changes nothing
    import manifold3d

    add, sub = manifold3d.OpType.Add, manifold3d.OpType.Subtract
    body = manifold3d.Manifold.batch_boolean(solids, add)
    plain = manifold3d.Manifold.batch_boolean([body, manifold3d.Manifold.batch_boolean(stones, add)], sub).volume()
    assert total == pytest.approx(plain, rel=1e-12)


def test_an_alloy_far_from_the_stones_keeps_its_whole_volume():
    # a gold band holding a stone sunk into its top, and a platinum band 18 mm beside it
    far = dict(FLAT_BAND, id="far", location=[40.0, 0.0, 0.0], metal="platinum_950")
    stone = {
        "id": "s",
        "kind": "stone",
        "stone": {"cut": "round", "gem": "diamond", "width": 3.0},
        "location": [0.0, 0.0, 11.0],
    }
    w = weights.jewel_weights(jewel([FLAT_BAND, far, stone]))
    annulus = math.pi * (11.0**2 - 9.0**2) * 3.0
    by = {m.metal: m.volume_mm3 for m in w.metals}
    assert by["platinum_950"] == pytest.approx(annulus, rel=1e-3)
    assert annulus * 0.9 < by["gold_18k_yellow"] < by["platinum_950"] - 0.1  # its seat is cut


def _cube(size=1.0):
    from jewel_mirror.domain.mesh import Mesh

    v = np.array([[x, y, z] for x in (0, size) for y in (0, size) for z in (0, size)], float)
    f = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return Mesh(v, f)


def test_disjoint_groups_join_overlapping_solids_and_leave_the_rest():
    # cubes at x = 0 and 0.5 overlap (union 1.5), one at x = 5 is alone, one is scaled by 2 at
    # x = 9.5 and reaches into a unit cube at x = 11 by 0.5 (union 8 + 0.5)
    moves = [np.eye(4) for _ in range(5)]
    for m, x in zip(moves, (0.0, 0.5, 5.0, 9.5, 11.0)):
        m[0, 3] = x
    moves[3][:3, :3] *= 2.0
    solids, centres, radii = weights.instance_solids(_cube(), np.array(moves))
    corners = np.array([(m[:3, :3] @ c + m[:3, 3]) for m in moves for c in _cube().vertices])
    assert (
        np.linalg.norm(corners.reshape(5, 8, 3) - centres[:, None], axis=2) <= radii[:, None] + 1e-12
    ).all()  # every corner inside its instance's sphere
    shear = np.eye(4)
    shear[0, 1] = shear[1, 2] = 1.5  # stretches more than any of its columns' lengths
    _, c, r = weights.instance_solids(_cube(), shear[None])
    sheared = _cube().vertices @ shear[:3, :3].T
    assert (np.linalg.norm(sheared - c[0], axis=1) <= r[0] + 1e-12).all()
    import manifold3d

    groups = weights.disjoint_groups(solids, centres, radii)
    assert len(groups) == 3  # the two touching pairs joined, the lone cube as it is
    union = manifold3d.Manifold.compose(groups)
    assert union.volume() == pytest.approx(1.5 + 1.0 + 8.5, rel=1e-12)
    assert weights.union_volume(solids) == pytest.approx(union.volume(), rel=1e-12)
    assert weights.union_volume([weights.to_manifold(_cube(20.0), np.eye(4))], [union]) == pytest.approx(
        8000.0 - 11.0, rel=1e-12
    )


def test_clearances_of_many_pairs_agree_with_one_pair_at_a_time(monkeypatch):
    rng = np.random.default_rng(7)
    t = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    disc = np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    a = np.repeat(disc[None], 10, axis=0)
    x = np.concatenate([rng.uniform(1.5, 1.95, 5), rng.uniform(2.05, 2.4, 5)])
    shift = np.column_stack([x, rng.uniform(-0.3, 0.3, 10), np.zeros(10)])
    b = disc[None] + shift[:, None]
    distance = np.sqrt(((a[:, :, None] - b[:, None]) ** 2).sum(-1)).min(axis=(1, 2))
    together = weights._clearances(a, b)
    # a disc moved by less than its diameter (in its plane) reaches into the other: negative
    assert np.allclose(np.abs(together), distance, rtol=0, atol=1e-12)
    assert ((together < 0) == (np.hypot(x, shift[:, 1]) < 2.0)).all()
    monkeypatch.setattr(weights, "_PAIRS_PER_CHUNK", 3)
    assert (weights._clearances(a, b) == together).all()
    assert np.array_equal(weights._clearances(a[:0], b[:0]), np.zeros(0))


def test_carat_of_every_stone_is_volume_times_density():
    j = build.build(config.load(ROOT / "examples" / "halo_pendant.json"))
    w = weights.jewel_weights(j)
    centre = next(g for g in w.stones if g.part == "centre")
    stone = j.part("centre").stone
    assert centre.carat_each == pytest.approx(stone.volume() / 1000 * 4.00 / 0.2, rel=1e-9)  # sapphire
    halo = next(g for g in w.stones if g.part == "halo.stones")
    assert halo.quantity >= 16 and halo.gem == "diamond"


def test_halo_around_an_oval_raises_no_false_spacing_warning():
    w = weights.jewel_weights(build.build(config.load(ROOT / "examples" / "halo_pendant.json")))
    assert w.warnings == []


def test_planted_overlap_and_tight_spacing_are_found():
    stone = {"cut": "round", "gem": "diamond", "width": 3.0}
    parts = [
        {"id": "a", "kind": "stone", "stone": stone},
        {"id": "b", "kind": "stone", "stone": stone, "location": [2.0, 0, 0]},  # overlaps a
        {"id": "c", "kind": "stone", "stone": stone, "location": [10.0, 0, 0]},
        {"id": "d", "kind": "stone", "stone": stone, "location": [13.05, 0, 0]},  # 0.05 mm from c
        {"id": "e", "kind": "stone", "stone": stone, "location": [30.0, 0, 0]},
    ]  # alone
    w = weights.jewel_weights(jewel(parts, min_gap=0.1))
    kinds = {(tuple(x.parts), x.kind) for x in w.warnings}
    assert (("a", "b"), "overlap") in kinds
    assert (("c", "d"), "spacing") in kinds
    assert not any("e" in x.parts for x in w.warnings)
    assert len(w.warnings) == 2


def test_a_1000_stone_pave_has_no_spacing_violations():
    parts = [
        {
            "id": "band",
            "kind": "shank",
            "ring_size": {"system": "us", "size": 8},
            "params": {"width": 15.0, "thickness": 2.0, "profile": "court"},
        },
        {
            "id": "pave",
            "kind": "pave",
            "parent": "band",
            "stone": {"cut": "round", "gem": "diamond", "width": 0.8},
            "params": {"count": 1000, "gap": 0.08, "margin": 0.2, "beads": False},
        },
    ]
    j = jewel(parts, metal="platinum_950", min_gap=0.08)
    stones = j.part("pave.stones")
    assert len(stones.instances) == 1000
    assert np.isfinite(stones.world_matrices()).all()
    assert weights.spacing_warnings(j, 0.08) == []


def test_report_views_agree():
    j = build.build(config.load(ROOT / "examples" / "solitaire_ring.json"))
    rep = report.product_report(j, weights.jewel_weights(j))
    assert rep["totals"]["stones"] == 1 and rep["totals"]["carat"] == pytest.approx(1.0, abs=1e-3)
    assert rep["totals"]["metal_grams"] == pytest.approx(sum(m["grams"] for m in rep["metals"]), abs=1e-3)
    assert json.loads(report.to_json(rep)) == rep
    rows = list(csv.DictReader(io.StringIO(report.to_csv(rep))))
    assert [r["item"] for r in rows] == ["stone", "metal", "metal", "ring"]
    assert float(rows[0]["carat_total"]) == pytest.approx(1.0, abs=1e-3)
    page = report.to_html(rep, b"\x89PNG fake")
    assert "<h1>solitaire_ring</h1>" in page and "data:image/png;base64," in page
    assert "6.46" in report.to_text(rep)  # a 1.00 ct ideal round is 6.46 mm wide


def test_write_all_is_atomic_per_file(tmp_path):
    j = build.build(config.load(ROOT / "examples" / "signet_ring.json"))
    rep = report.product_report(j, weights.jewel_weights(j))
    paths = report.write_all(rep, tmp_path)
    assert sorted(p.name for p in paths) == [
        "signet_ring.report.csv",
        "signet_ring.report.html",
        "signet_ring.report.json",
    ]
    assert rep["stones"] == [] and rep["metals"][0]["grams"] > 5
    assert not list(tmp_path.glob(".*"))


def test_scatter_over_a_brooch_keeps_the_gap_and_faces_up():
    data = json.loads((ROOT / "examples" / "crystal_brooch.json").read_text())
    data["parts"] = [
        data["parts"][0],
        {
            "id": "sparkle",
            "kind": "scatter",
            "parent": "plate",
            "stone": {"cut": "round", "gem": "diamond", "width": 1.0},
            "params": {"count": 150, "gap": 0.2, "facing": 0.9},
        },
    ]
    j = build.build(config.parse(data))
    stones = j.part("sparkle.stones")
    assert len(stones.instances) == 150
    up = stones.instances[:, 2, 2]  # stone +Z follows the (interpolated) surface normal
    assert up.min() > 0.5 and np.median(up) > 0.99
    assert weights.spacing_warnings(j, 0.2) == []
    data["parts"][1]["params"]["count"] = 100000
    with pytest.raises(Exception) as info:
        build.build(config.parse(data))
    assert getattr(info.value, "field", "") == "parts[1].params.count"


def test_report_gives_the_ring_size_in_every_system():
    j = build.build(config.load(ROOT / "examples" / "solitaire_ring.json"))  # US 6.5
    (ring,) = report.product_report(j, weights.jewel_weights(j))["rings"]
    assert ring["sizes"]["us"] == 6.5
    assert ring["circumference_mm"] == pytest.approx(math.pi * (11.63 + 0.8128 * 6.5), abs=1e-3)
    assert ring["sizes"]["iso"] == pytest.approx(ring["circumference_mm"], abs=0.5)
    assert ring["sizes"]["swiss"] == pytest.approx(ring["circumference_mm"] - 40, abs=0.25)
