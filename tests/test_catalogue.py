# SPDX-License-Identifier: GPL-3.0-or-later
"""Catalogue data and optics helpers: every figure checked against its cited reference."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from jewel_mirror.domain import catalogue as cat
from jewel_mirror.domain import optics as o
from jewel_mirror.domain.errors import JewelError

# --------------------------------------------------------------------------- reference figures
# Standard gemmological constants: GIA Gem Reference Guide (GIA, 1995); P. G. Read, Gemmology,
# 3rd ed. (2005); R. Webster, Gems, 5th ed. (1994). Moissanite: Nassau et al., Gems & Gemology
# 33(4) 260 (1997). Cubic zirconia: Nassau, Gems & Gemology 17(1) 9 (1981).
# key: (RI low, RI high, B-G dispersion low, high, SG low, high)
STONE_REFERENCE = {
    "diamond": (2.417, 2.417, 0.044, 0.044, 3.52, 3.52),
    "moissanite": (2.648, 2.691, 0.104, 0.104, 3.22, 3.22),
    "cubic_zirconia": (2.15, 2.18, 0.060, 0.060, 5.6, 6.0),
    "sapphire": (1.762, 1.770, 0.018, 0.018, 4.00, 4.00),  # corundum
    "ruby": (1.762, 1.770, 0.018, 0.018, 4.00, 4.00),  # corundum
    "emerald": (1.577, 1.583, 0.014, 0.014, 2.72, 2.72),  # beryl
    "aquamarine": (1.577, 1.583, 0.014, 0.014, 2.72, 2.72),  # beryl
    "amethyst": (1.544, 1.553, 0.013, 0.013, 2.65, 2.65),  # quartz
    "citrine": (1.544, 1.553, 0.013, 0.013, 2.65, 2.65),  # quartz
    "topaz": (1.619, 1.627, 0.014, 0.014, 3.53, 3.53),
    "spinel": (1.718, 1.718, 0.020, 0.020, 3.60, 3.60),
    "garnet": (1.74, 1.81, 0.022, 0.027, 3.78, 4.05),  # pyrope-almandine
    "peridot": (1.654, 1.690, 0.020, 0.020, 3.34, 3.34),
    "tanzanite": (1.691, 1.700, 0.019, 0.021, 3.35, 3.35),  # zoisite
}
ISOTROPIC = {"diamond", "cubic_zirconia", "spinel", "garnet"}

# Element densities, g/cm3 (CRC Handbook of Chemistry and Physics, section 4).
ELEMENT_DENSITY = {
    "Au": 19.32,
    "Ag": 10.49,
    "Cu": 8.96,
    "Pd": 12.02,
    "Pt": 21.45,
    "Ir": 22.56,
    "Ni": 8.908,
    "Zn": 7.14,
    "Ti": 4.51,
}
PURE_METAL_DENSITY = {
    "gold_24k": 19.32,
    "platinum": 21.45,
    "silver_fine": 10.49,
    "titanium": 4.51,
    "palladium": 12.02,
}
# Stuller, Inc. specific-gravity chart (2012) for its casting alloys of the same class.
PUBLISHED_ALLOY_DENSITY = {
    "gold_18k_yellow": 15.58,
    "gold_18k_white_nickel": 14.64,
    "gold_18k_rose": 15.18,
    "gold_14k_yellow": 13.07,
    "gold_14k_white_nickel": 12.61,
    "gold_14k_rose": 13.26,
    "silver_925": 10.40,
}
DENSITY_TOLERANCE = 0.02  # relative; the inverse rule ignores the (small) volume of mixing

# Read directly (not through the catalogue) so collection does not warm the caches.
ALL_METAL_KEYS = [m["key"] for m in json.loads(cat.METALS_FILE.read_text(encoding="utf-8"))["metals"]]

REQUIRED_METALS = [
    "gold_24k",
    "gold_18k_yellow",
    "gold_18k_white",
    "gold_18k_rose",
    "gold_14k_yellow",
    "gold_14k_white",
    "gold_14k_rose",
    "platinum_950",
    "palladium",
    "silver_925",
    "titanium",
]


# --------------------------------------------------------------------------- catalogue shape


def test_nothing_is_read_at_import() -> None:
    code = (
        "import builtins, io\n"
        "opened = []\n"
        "real = io.open\n"
        "def spy(f, *a, **k):\n"
        "    opened.append(str(f)); return real(f, *a, **k)\n"
        "builtins.open = io.open = spy\n"
        "import pathlib\n"
        "pathlib.Path.open = lambda self, *a, **k: spy(self, *a, **k)\n"
        "import jewel_mirror.domain.catalogue as c\n"
        "assert not [f for f in opened if f.endswith('.json') or f.endswith('.csv')], opened\n"
        "assert c.stones_document.cache_info().currsize == 0\n"
        "assert c.metals_document.cache_info().currsize == 0\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(cat.DATA_DIR.parent))


def test_schema_versions_and_sources() -> None:
    for doc in (cat.stones_document(), cat.metals_document()):
        assert isinstance(doc["schema_version"], int)
        assert doc["sources"] and all(s["key"] and len(s["citation"]) > 20 for s in doc["sources"])


@pytest.mark.parametrize("key", sorted(STONE_REFERENCE))
def test_stone_entry_complete(key: str) -> None:
    s = cat.stone(key)
    assert s.key == key and s.name
    for value in (s.ior, s.dispersion_bg, s.abbe, s.density, s.birefringence, s.dispersion_cf):
        assert math.isfinite(value)
    assert len(s.colour) == 3 and all(0.0 <= c <= 1.0 for c in s.colour)
    assert len(s.absorption.colour) == 3 and s.absorption.density_per_mm >= 0.0
    assert s.source and s.source_keys and s.colour_source


@pytest.mark.parametrize("key", sorted(STONE_REFERENCE))
def test_stone_figures_match_reference(key: str) -> None:
    ri_lo, ri_hi, d_lo, d_hi, sg_lo, sg_hi = STONE_REFERENCE[key]
    s = cat.stone(key)
    assert s.ior_range == pytest.approx((ri_lo, ri_hi), abs=1e-9)
    assert s.ior == pytest.approx((ri_lo + ri_hi) / 2, abs=5e-5)  # nominal = midpoint
    assert s.dispersion_bg == pytest.approx((d_lo + d_hi) / 2, abs=5e-5)
    assert s.density_range == pytest.approx((sg_lo, sg_hi), abs=1e-9)
    assert s.density == pytest.approx((sg_lo + sg_hi) / 2, abs=5e-4)
    if key in ISOTROPIC:
        assert s.birefringence == 0.0
    else:
        assert s.birefringence == pytest.approx(ri_hi - ri_lo, abs=1e-9)


@pytest.mark.parametrize("key", sorted(STONE_REFERENCE))
def test_stone_derived_fields_recompute(key: str) -> None:
    s = cat.stone(key)
    cf = o.spread_between(s.ior, s.dispersion_bg, ("B", "G"), ("C", "F"))
    assert s.dispersion_cf == pytest.approx(cf, abs=1e-5)
    assert s.abbe == pytest.approx(o.abbe_from_bg(s.ior, s.dispersion_bg), abs=0.01)


@pytest.mark.parametrize("key", REQUIRED_METALS + sorted(PURE_METAL_DENSITY))
def test_metal_entry_complete(key: str) -> None:
    m = cat.metal(key)
    assert m.key == key and m.name and m.source and m.notes
    assert m.composition and all(0 < w <= 1 for w in m.composition.values())
    assert sum(m.composition.values()) == pytest.approx(1.0, abs=0.01)
    for triple in (m.n, m.k, m.base_colour, m.edge_tint, m.f82_tint):
        assert len(triple) == 3 and all(math.isfinite(x) for x in triple)
    assert all(0 < f < 1 for f in m.base_colour)
    assert m.wavelengths_nm == o.RGB_WAVELENGTHS_NM
    if len(m.composition) > 1:
        assert m.optics_method == "linear_eps_mixing" and "pproximation" in (m.approximation or "")
    else:
        assert m.optics_method == "measured"


# --------------------------------------------------------------------------- densities


@pytest.mark.parametrize("key,rho", sorted(PURE_METAL_DENSITY.items()))
def test_pure_metal_density(key: str, rho: float) -> None:
    assert cat.metal(key).density == pytest.approx(rho, abs=1e-9)


def test_element_densities() -> None:
    elements = cat.metals_document()["elements"]
    for el, rho in ELEMENT_DENSITY.items():
        assert elements[el]["density"] == pytest.approx(rho, abs=1e-9)


@pytest.mark.parametrize("key", ALL_METAL_KEYS)
def test_density_against_inverse_rule_of_mixtures(key: str) -> None:
    m = cat.metal(key)
    computed = o.density_inverse_rule(m.composition, ELEMENT_DENSITY)
    assert m.density_computed == pytest.approx(computed, abs=1e-3)
    if key in PUBLISHED_ALLOY_DENSITY:
        assert m.density == pytest.approx(PUBLISHED_ALLOY_DENSITY[key], abs=1e-9)
        assert m.density_source == "stuller2012"
    # The catalogue density (published where available) must agree with the composition.
    assert abs(m.density - computed) / computed <= DENSITY_TOLERANCE


def test_inverse_rule_on_published_pt_ir_point() -> None:
    # Stuller lists Pt-Ir 90/10 at 21.54 g/cm3; validates the rule used for platinum_950.
    rho = o.density_inverse_rule({"Pt": 0.90, "Ir": 0.10}, ELEMENT_DENSITY)
    assert abs(rho - 21.54) / 21.54 < 0.005


# --------------------------------------------------------------------------- metal optics


def _derive(m: cat.Metal) -> tuple[list[float], list[float]]:
    doc = cat.metals_document()
    elements = doc["elements"]
    total = sum(m.composition.values())
    wn = {el: w / total for el, w in m.composition.items()}
    vf = o.volume_fractions(wn, {el: elements[el]["density"] for el in wn})
    tables = {
        el: cat.optical_table(elements[el]["optical_constants"]) for el in vf if elements[el]["optical_constants"]
    }
    ns, ks = [], []
    for w in doc["wavelengths_nm"]:
        parts = [(vf[el], *o.interpolate_table(rows, w)) for el, rows in tables.items()]
        n, k = o.mix_nk_linear_eps(parts)
        ns.append(n)
        ks.append(k)
    return ns, ks


@pytest.mark.parametrize("key", ALL_METAL_KEYS)
def test_metal_nk_traceable_to_tables(key: str) -> None:
    """n,k in metals.json are reproduced from data/optical_constants/*.csv by the stated rule."""
    m = cat.metal(key)
    ns, ks = _derive(m)
    assert m.n == pytest.approx(ns, abs=1e-4)
    assert m.k == pytest.approx(ks, abs=1e-4)
    assert m.base_colour == pytest.approx([o.f0_from_nk(a, b) for a, b in zip(m.n, m.k)], abs=1e-4)
    assert m.edge_tint == pytest.approx([o.edge_tint_from_nk(a, b)[1] for a, b in zip(m.n, m.k)], abs=1e-4)
    assert m.f82_tint == pytest.approx([o.f82_tint_from_nk(a, b) for a, b in zip(m.n, m.k)], abs=1e-4)


def test_pure_gold_matches_johnson_christy_row() -> None:
    # J&C 1972 Au at 548.6 nm: n = 0.43, k = 2.455 (tabulated); 550 nm is 1.4 nm further on.
    rows = cat.optical_table("Au_Johnson_Christy_1972.csv")
    assert (548.6, 0.43, 2.455) in rows
    m = cat.metal("gold_24k")
    assert m.n[1] == pytest.approx(0.43, abs=0.01) and m.k[1] == pytest.approx(2.455, abs=0.03)


def test_optical_tables_cite_their_source() -> None:
    for e in cat.metals_document()["elements"].values():
        if e["optical_constants"]:
            text = (cat.OPTICAL_CONSTANTS_DIR / e["optical_constants"]).read_text()
            assert text.startswith("# source: ") and "doi:" in text.splitlines()[0]


def test_gold_is_yellow_silver_is_neutral() -> None:
    r, g, b = cat.metal("gold_24k").base_colour
    assert r > g > b
    for key in ("gold_18k_yellow", "gold_14k_yellow", "gold_18k_rose", "gold_14k_rose"):
        r, g, b = cat.metal(key).base_colour
        assert r > g > b, key
    rose, yellow = cat.metal("gold_18k_rose").base_colour, cat.metal("gold_18k_yellow").base_colour
    assert rose[1] < yellow[1]  # more copper, less green reflectance
    silver = cat.metal("silver_fine").base_colour
    assert min(silver) > 0.9 and max(silver) - min(silver) < 0.02
    assert min(cat.metal("silver_925").base_colour) > 0.9


# --------------------------------------------------------------------------- optics functions


@pytest.mark.parametrize("n,k", [(0.14, 3.697), (1.5, 0.0), (2.37, 4.25), (0.05, 4.48)])
def test_fresnel_normal_incidence_is_f0(n: float, k: float) -> None:
    assert o.fresnel_conductor(n, k, 0.0) == pytest.approx(o.f0_from_nk(n, k), abs=1e-12)


@pytest.mark.parametrize("n,k", [(0.14, 3.697), (1.5, 0.0), (2.37, 4.25)])
def test_fresnel_grazing_is_one(n: float, k: float) -> None:
    assert o.fresnel_conductor(n, k, math.pi / 2) == pytest.approx(1.0, abs=1e-12)
    assert o.fresnel_conductor_deg(n, k, 90.0) == pytest.approx(1.0, abs=1e-12)


def _born_wolf(n: float, k: float, theta: float) -> float:
    # Independent closed form for an absorbing medium from air (Born & Wolf, sec. 14.2).
    c, s2 = math.cos(theta), math.sin(theta) ** 2
    t0 = n * n - k * k - s2
    a2b2 = math.sqrt(t0 * t0 + 4 * n * n * k * k)
    a = math.sqrt(max(0.0, 0.5 * (a2b2 + t0)))
    rs = (a2b2 - 2 * a * c + c * c) / (a2b2 + 2 * a * c + c * c)
    t1, t2 = a2b2 * c * c + s2 * s2, 2 * a * c * s2
    rp = rs * (t1 - t2) / (t1 + t2)
    return 0.5 * (rs + rp)


@pytest.mark.parametrize("theta_deg", [10, 30, 45, 60, 75, 85, 89])
def test_fresnel_matches_closed_form(theta_deg: float) -> None:
    for n, k in [(0.14, 3.697), (2.37, 4.25), (1.04, 1.833)]:
        th = math.radians(theta_deg)
        assert o.fresnel_conductor(n, k, th) == pytest.approx(_born_wolf(n, k, th), abs=1e-9)


def test_fresnel_dielectric_limit() -> None:
    # k = 0 must give the dielectric Fresnel result, e.g. glass 1.5 at Brewster has Rp = 0.
    brewster = math.atan(1.5)
    r = o.fresnel_conductor(1.5, 0.0, brewster)
    c, ct = math.cos(brewster), math.sqrt(1 - (math.sin(brewster) / 1.5) ** 2)
    rs = ((c - 1.5 * ct) / (c + 1.5 * ct)) ** 2
    assert r == pytest.approx(0.5 * rs, abs=1e-12)


@pytest.mark.parametrize("key", ["gold_24k", "silver_fine", "platinum", "titanium", "gold_18k_rose", "palladium"])
def test_edge_tint_round_trip(key: str) -> None:
    m = cat.metal(key)
    for n, k in zip(m.n, m.k):
        r, g = o.edge_tint_from_nk(n, k)
        n2, k2 = o.nk_from_edge_tint(r, g)
        assert (n2, k2) == pytest.approx((n, k), abs=1e-9)


def test_cauchy_reproduces_nd_and_spread() -> None:
    for key in STONE_REFERENCE:
        s = cat.stone(key)
        n = lambda line: o.cauchy_ior(s.ior, s.dispersion_bg, o.FRAUNHOFER_NM[line])  # noqa: E731
        assert n("D") == pytest.approx(s.ior, abs=1e-12)
        assert n("G") - n("B") == pytest.approx(s.dispersion_bg, abs=1e-12)
        assert n("G") > n("F") > n("D") > n("C") > n("B")
    # C-F form too.
    assert o.cauchy_ior(1.5168, 0.00806, 589.3, ("C", "F")) == pytest.approx(1.5168, abs=1e-12)


def test_diamond_abbe_close_to_optical_value() -> None:
    # Diamond: n_F - n_C ~ 0.025, V_d ~ 55 (Read, Gemmology); Cauchy conversion of B-G 0.044.
    s = cat.stone("diamond")
    assert s.dispersion_cf == pytest.approx(0.025, abs=0.001)
    assert 54.0 < s.abbe < 57.0


def test_channel_iors() -> None:
    s = cat.stone("diamond")
    r, g, b = o.channel_iors(s)
    assert r < g < b
    assert b - r < s.dispersion_bg
    assert o.channel_iors(s, (589.3,)) == pytest.approx((s.ior,), abs=1e-12)


@pytest.mark.parametrize("c", [0.0, 0.001, 0.003, 0.04, 0.2, 0.5, 0.735, 1.0])
def test_srgb_round_trip(c: float) -> None:
    assert o.srgb_to_linear(o.linear_to_srgb(c)) == pytest.approx(c, abs=1e-12)
    assert o.linear_to_srgb(o.srgb_to_linear(c)) == pytest.approx(c, abs=1e-12)


def test_srgb_known_values() -> None:
    assert o.srgb_to_linear(0.5) == pytest.approx(0.214041, abs=1e-6)
    assert o.linear_to_srgb_rgb((0.0, 1.0, 0.18)) == pytest.approx((0.0, 1.0, 0.461356), abs=1e-6)


def test_mixing_and_fractions() -> None:
    vf = o.volume_fractions({"Au": 0.75, "Cu": 0.25}, ELEMENT_DENSITY)
    assert sum(vf.values()) == pytest.approx(1.0)
    assert vf["Cu"] > 0.25  # copper is lighter, so it takes more volume than weight
    assert o.mix_nk_linear_eps([(1.0, 0.14, 3.697)]) == pytest.approx((0.14, 3.697), abs=1e-12)


# --------------------------------------------------------------------------- errors


def test_unknown_stone_names_field_and_lists_keys() -> None:
    with pytest.raises(JewelError) as info:
        cat.stone("kryptonite")
    err = info.value
    assert err.field == "gem" and err.value == "kryptonite"
    assert err.expected.startswith("one of: ") and "diamond" in err.expected and "tanzanite" in err.expected
    with pytest.raises(JewelError) as info:
        cat.stone("kryptonite", field="parts[2].gem")
    assert info.value.field == "parts[2].gem"


def test_unknown_metal_names_field_and_lists_keys() -> None:
    with pytest.raises(JewelError) as info:
        cat.metal("unobtainium", field="mount.metal")
    err = info.value
    assert err.field == "mount.metal" and err.value == "unobtainium"
    for key in REQUIRED_METALS:
        assert key in err.expected
    with pytest.raises(JewelError) as info:
        cat.metal(["gold"])  # type: ignore[arg-type]
    assert info.value.field == "metal"


def test_json_files_parse_strictly() -> None:
    for path in (cat.STONES_FILE, cat.METALS_FILE):
        json.loads(path.read_text(encoding="utf-8"), parse_constant=lambda c: pytest.fail(c))
