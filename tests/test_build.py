# SPDX-License-Identifier: GPL-3.0-or-later
"""The build cache rebuilds exactly the parts whose inputs changed; placement follows."""

import copy
import json
from pathlib import Path

import numpy as np

from jewel_mirror.domain import build, config

ROOT = Path(__file__).resolve().parents[1]


def cfg_with(mutate=None, name="solitaire_ring"):
    data = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    if mutate:
        mutate(data)
    return config.parse(data)


def test_an_unchanged_jewel_rebuilds_nothing():
    cache = build.BuildCache()
    first = build.build(cfg_with(), cache)
    assert first.rebuilt == {"band", "head", "centre"}
    assert build.build(cfg_with(), cache).rebuilt == set()


def test_a_stone_change_rebuilds_the_stone_and_its_setting_only():
    cache = build.BuildCache()
    build.build(cfg_with(), cache)
    again = build.build(cfg_with(lambda d: d["parts"][2]["stone"].update(carat=1.5)), cache)
    assert again.rebuilt == {"centre", "head"}


def test_a_band_change_moves_the_head_without_rebuilding_it():
    cache = build.BuildCache()
    before = build.build(cfg_with(), cache)
    after = build.build(cfg_with(lambda d: d["parts"][0]["params"].update(thickness=2.5)), cache)
    assert after.rebuilt == {"band"}
    lift = after.part("head").matrix[2, 3] - before.part("head").matrix[2, 3]
    assert np.isclose(lift, 0.8)  # the head rides on the thicker band
    assert np.allclose(after.part("centre").matrix, after.part("head").matrix)


def test_a_band_change_rebuilds_the_pave_that_reads_it():
    cache = build.BuildCache()
    build.build(cfg_with(name="pave_band"), cache)
    after = build.build(cfg_with(lambda d: d["parts"][0]["params"].update(thickness=2.2), "pave_band"), cache)
    assert after.rebuilt == {"band", "pave"}


def test_cached_and_fresh_builds_agree():
    cache = build.BuildCache()
    build.build(cfg_with(), cache)
    changed = cfg_with(lambda d: d["parts"][1]["params"].update(prongs=4))
    cached = build.build(copy.deepcopy(changed), cache)
    fresh = build.build(changed)
    for a, b in zip(cached.parts, fresh.parts):
        assert a.id == b.id and np.allclose(a.matrix, b.matrix)
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
