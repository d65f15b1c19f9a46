# SPDX-License-Identifier: GPL-3.0-or-later
"""File-driven stiff and extreme cases: any value, in range or beyond, through the whole path
(parse -> build -> weights and spacing report): healthy solids and finite weights, or one
JewelError naming the field. Never NaN, never another exception, never a silently clamped
value."""

import copy
import json
import math
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jewel_mirror.domain import build, config, mesh, weights
from jewel_mirror.domain.errors import JewelError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = {p.stem: json.loads(p.read_text()) for p in sorted((ROOT / "examples").glob("*.json"))}


def targets():
    """(example, part index, section, parameter, Param) for every number-like parameter."""
    out = []
    for name, data in EXAMPLES.items():
        cfg = config.parse(copy.deepcopy(data))
        for i, part in enumerate(cfg.parts):
            sections = []
            if part.kind != "stone":
                sections.append(("params", config.kind_params(part.kind)))
            if part.stone:
                from jewel_mirror.domain import cuts

                sections.append(("proportions", cuts.cut_params(part.stone["cut"])))
                sections.append(("stone", {k: p for k, p in config.stone_params().items() if k in ("width", "carat")}))
            for section, params in sections:
                for pname, p in params.items():
                    if p.kind in ("float", "int") and not (
                        section == "params" and pname == "inner_diameter" and part.ring_size
                    ):
                        out.append((name, i, section, pname, p))
    return out


TARGETS = targets()


def value_for(p, u: float, beyond: bool):
    low = p.minimum if p.minimum is not None else -10.0
    high = p.maximum if p.maximum is not None else 10.0
    span = high - low
    v = low - 0.5 * span + 2.0 * span * u if beyond else low + span * u
    return int(round(v)) if p.kind == "int" else v


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, len(TARGETS) - 1), st.floats(0, 1), st.booleans(), st.sampled_from(["value", "nan", "inf", "edge"])
)
def test_any_single_value_is_built_healthy_or_refused_by_name(index, u, beyond, special):
    name, i, section, pname, p = TARGETS[index]
    data = copy.deepcopy(EXAMPLES[name])
    part = data["parts"][i]
    if section == "stone":
        part["stone"]["size_by"] = pname if pname in ("width", "carat") else part["stone"].get("size_by", "width")
    value = {"nan": math.nan, "inf": math.inf, "edge": p.minimum if u < 0.5 else p.maximum}.get(
        special, value_for(p, u, beyond)
    )
    if value is None:
        value = 0
    part.setdefault(section, {})[pname] = value
    try:
        cfg = config.parse(data)
    except JewelError as err:
        assert err.field == f"parts[{i}].{section}.{pname}", (err.field, value)
        return
    assert getattr(cfg.parts[i], section)[pname] == value  # accepted values are kept, not clamped
    try:
        jewel = build.build(cfg)
    except JewelError as err:
        assert err.field.startswith("parts["), err.field
        assert "expected" in str(err)
        return
    for bp in jewel.parts:
        if not len(bp.mesh.faces):
            continue
        report = mesh.check(bp.mesh)
        assert report.finite and report.closed and report.volume > 0, (bp.id, report.problems())
        assert np.isfinite(bp.world_matrices()).all()
    w = weights.jewel_weights(jewel)
    for m in w.metals:
        assert math.isfinite(m.grams) and 0 < m.volume_mm3 <= m.summed_volume_mm3 * (1 + 1e-9), m
    for g in w.stones:
        assert math.isfinite(g.carat_each) and g.carat_each > 0, g
    assert all(x.distance_mm is None or math.isfinite(x.distance_mm) for x in w.warnings)
