# SPDX-License-Identifier: GPL-3.0-or-later
"""Ring sizes against published conversion tables.

Sources (the same as in data/ring_sizes.json):
  [W]  Wikipedia "Ring size", conversion chart (mirror: liquisearch.com/ring_size/systems):
       US 0 = 11.63 mm / 36.5 mm, US 1 = 12.45 / 39.1 (UK B), US 3 = 14.07 / 44.2,
       US 4 = 14.88 / 46.8; Swiss = circumference - 40 ("a 50 in Germany is a 10 in Switzerland").
  [JC] john-christian.com ring size converter: US 7 = 17.35 mm inner diameter.
  [RS] ringsizely.com/ring-size-by-country: US 7 = UK N1/2 = EU 54 = JP 14, 17.32 mm, 54.4 mm.
  [CR] checkringsize.pages.dev/conversion-guide: US 0 = 0.458 in (11.63 mm) + 0.032 in per size;
       UK A = 37.8 mm, +1.25 mm per letter (BS 6820); JP 1 = 13 mm diameter, +1/3 mm per size.
  [MM] mooimooijewellery.com/pages/ring-size-guide, Hong Kong sizes: HK 6 = 14.1 mm / 44.3 mm,
       HK 15 = 17.3 / 54.3, HK 25 = 20.8 / 65.3.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jewel_mirror.domain import ringsize as rs
from jewel_mirror.domain.errors import JewelError


@pytest.mark.parametrize(
    "size,diameter,circumference",
    [
        (0, 11.63, 36.5),
        (1, 12.45, 39.1),
        (3, 14.07, 44.2),
        (4, 14.88, 46.8),  # [W]
        (7, 17.32, 54.4),  # [RS]
    ],
)
def test_us_against_published_chart(size, diameter, circumference):
    assert rs.inner_diameter("us", size) == pytest.approx(diameter, abs=0.01)
    assert rs.inner_circumference("us", size) == pytest.approx(circumference, abs=0.06)


def test_us7_against_jc_table():
    assert rs.inner_diameter("us", 7) == pytest.approx(17.35, abs=0.05)  # [JC]
    assert rs.inner_diameter("us", 7.25) - rs.inner_diameter("us", 7) == pytest.approx(0.2032)


def test_us7_equivalents():  # [RS]
    c = rs.inner_circumference("us", 7)
    assert rs.to_system("uk", c) == "N\u00bd"
    assert rs.to_system("jp", c) == 14
    assert rs.to_system("iso", 54.2) == 54.0
    assert rs.convert(7, "us", "us") == 7.0


def test_uk_letters():  # [CR], [W]
    assert rs.inner_circumference("uk", "A") == pytest.approx(37.8)
    assert rs.inner_circumference("uk", "B") == pytest.approx(39.1, abs=0.06)
    for label in ("N 1/2", "N1/2", "n\u00bd", "N.5"):
        assert rs.inner_circumference("uk", label) == pytest.approx(37.8 + 13.5 * 1.25)
    assert rs.inner_circumference("uk", "Z+1") == pytest.approx(37.8 + 26 * 1.25)
    assert rs.to_system("uk", 39.1) == "B"  # [W] US 1 = B
    assert rs.to_system("uk", 41.7) == "D"  # [W] US 2 = D
    for bad in ("", "AA", "Z+9", "A+1", 3, None, "Z+6\u00bd"):
        with pytest.raises(JewelError) as e:
            rs.inner_circumference("uk", bad)
        assert e.value.field == "size"


def test_swiss_iso_jp_hk():
    assert rs.inner_circumference("swiss", 10) == pytest.approx(50.0)  # [W]
    assert rs.convert(50, "iso", "swiss") == 10.0
    assert rs.inner_circumference("iso", 54) == 54.0
    assert rs.inner_diameter("jp", 1) == pytest.approx(13.0)  # [CR]
    assert rs.inner_circumference("jp", 1) == pytest.approx(40.8, abs=0.06)
    assert rs.inner_diameter("jp", 14) == pytest.approx(17.33, abs=0.01)
    for size, d, c in ((6, 14.1, 44.3), (15, 17.3, 54.3), (25, 20.8, 65.3)):  # [MM]
        assert rs.inner_diameter("hk", size) == pytest.approx(d)
        assert rs.inner_circumference("hk", size) == pytest.approx(c, abs=0.06)
    assert rs.to_system("hk", 54.3) == 15
    assert rs.inner_diameter("cn", 15) == rs.inner_diameter("hk", 15)
    assert rs.inner_circumference("EU", 50) == 50.0


@pytest.mark.parametrize("system", rs.SYSTEMS)
def test_round_trip_every_standard_size(system):
    all_sizes = rs.sizes(system)
    assert len(all_sizes) > 10
    circ = [rs.inner_circumference(system, s) for s in all_sizes]
    assert np.all(np.diff(circ) > 0)
    for s, c in zip(all_sizes, circ):
        assert rs.to_system(system, c) == s
        assert rs.inner_diameter(system, s) == pytest.approx(c / math.pi)


@pytest.mark.parametrize("system", ["iso", "us", "swiss", "jp", "hk"])
def test_sizes_0_to_40_valid_or_clear_error(system):
    lo, hi = rs.circumference_range(system)
    for size in np.arange(0.0, 40.25, 0.25):
        try:
            c = rs.inner_circumference(system, float(size))
        except JewelError as e:
            assert e.field == "size" and system in e.expected
            continue
        assert math.isfinite(c) and lo - 1e-9 <= c <= hi + 1e-9
        assert 35.0 < c < 80.0


def test_out_of_table():
    with pytest.raises(JewelError) as e:
        rs.inner_diameter("us", 16.5)
    assert e.value.field == "size" and "[0, 16]" in e.value.expected
    for system in rs.SYSTEMS:
        for c in (20.0, 100.0, float("nan"), "big"):
            with pytest.raises(JewelError) as e:
                rs.to_system(system, c)
            assert e.value.field == "inner_circumference"
    with pytest.raises(JewelError) as e:
        rs.inner_diameter("mars", 3)
    assert e.value.field == "system"
    with pytest.raises(JewelError):
        rs.inner_diameter("jp", 2.5)
    with pytest.raises(JewelError):
        rs.inner_diameter("hk", 5)


@settings(max_examples=200, deadline=None)
@given(
    system=st.sampled_from(list(rs.SYSTEMS) + ["eu", "au", "xx"]),
    size=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 60), st.text(max_size=4), st.none()),
    circ=st.floats(allow_nan=True, allow_infinity=True),
)
def test_hypothesis_valid_or_jewel_error(system, size, circ):
    try:
        c = rs.inner_circumference(system, size)
        assert math.isfinite(c) and c > 0
    except JewelError as e:
        assert e.field in ("size", "system")
    try:
        s = rs.to_system(system, circ)
        assert s in rs.sizes(system)
    except JewelError as e:
        assert e.field in ("inner_circumference", "system")
