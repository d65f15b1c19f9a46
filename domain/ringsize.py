# SPDX-License-Identifier: GPL-3.0-or-later
"""Ring sizes: ISO 8653 and the national systems, all through the inner circumference.

The ISO 8653 size of a ring *is* its inner circumference in millimetres; every other system is a
map from its size designation to that circumference (tables in ``data/ring_sizes.json``, with
their sources):

``iso``    ISO 8653 / EU: circumference in mm, 36..76, half-mm steps.
``us``     US/Canada: inner diameter = 11.63 mm + 0.8128 mm per size, sizes 0..16, quarter steps.
``swiss``  Switzerland/Italy/Spain/Netherlands: circumference - 40, sizes 0..36, quarter steps.
``uk``     UK/Ireland/Australia/NZ: letters A..Z then Z+1..Z+6 with halves ("N", "N1/2", "N½"),
           A = 37.8 mm, +1.25 mm per letter (BS 6820).
``jp``     Japan (JIS charts): whole sizes 1..30, diameter 13.0 mm + 1/3 mm per size.
``hk``     Hong Kong / China: whole sizes 6..25 from a published diameter table.

Aliases (``eu``, ``ca``, ``au``, ``ch``, ``cn`` ...) map to these. A size outside a system's table
raises :class:`JewelError` naming ``size`` (or ``system``, ``inner_circumference``).
"""

from __future__ import annotations

import json
import math
import re
from functools import lru_cache
from pathlib import Path

from .errors import JewelError

_DATA = Path(__file__).resolve().parent.parent / "data" / "ring_sizes.json"

SYSTEMS: tuple[str, ...] = ("iso", "us", "uk", "swiss", "jp", "hk")
"""Canonical system names (aliases are accepted too, see ``data/ring_sizes.json``)."""


@lru_cache(maxsize=1)
def _tables() -> dict:
    with open(_DATA, encoding="utf-8") as fh:
        return json.load(fh)


def _aliases() -> dict[str, str]:
    return dict(_tables()["aliases"])


def resolve_system(system: str) -> str:
    """Canonical name of ``system`` (case-insensitive, aliases accepted)."""
    key = str(system).strip().lower().replace("-", "_").replace(" ", "_")
    key = _aliases().get(key, key)
    if key not in SYSTEMS:
        raise JewelError(
            "system", system, f"one of {', '.join(SYSTEMS)} (or an alias: " f"{', '.join(sorted(_aliases()))})"
        )
    return key


def _spec(system: str) -> dict:
    return _tables()["systems"][system]


# --- UK letters ---------------------------------------------------------------------------
_UK_RE = re.compile(r"^\s*([A-Za-z])\s*(\+\s*([1-9]))?\s*(½|1/2|\.5|-1/2| 1/2)?\s*$")


def _uk_index(label) -> float:
    """Half-size index of a UK label: A = 0, A½ = 0.5, B = 1, ..., Z = 25, Z+1 = 26 ..."""
    spec = _spec("uk")
    text = str(label).strip().upper().replace(" ", "")
    m = _UK_RE.match(text)
    expected = "a UK letter size A..Z or Z+1..Z+6, optionally with a half (e.g. 'N', 'N1/2', 'N½')"
    if not m:
        raise JewelError("size", label, expected)
    letter, plus, half = m.group(1), m.group(3), m.group(4)
    index = float(ord(letter) - ord("A"))
    if plus:
        if letter != "Z":
            raise JewelError("size", label, expected)
        index += int(plus)
    if half:
        index += 0.5
    if index > len(spec["letters"]) - 1:
        raise JewelError("size", label, expected)
    return index


def _uk_label(index: float) -> str:
    letters = _spec("uk")["letters"]
    whole = int(math.floor(index + 1e-9))
    return letters[whole] + ("\u00bd" if index - whole > 0.25 else "")


# --- sizes -> circumference ---------------------------------------------------------------
def _number(field: str, size) -> float:
    if isinstance(size, bool):
        raise JewelError(field, size, "a number")
    try:
        value = float(size)
    except (TypeError, ValueError):
        raise JewelError(field, size, "a number") from None
    if not math.isfinite(value):
        raise JewelError(field, size, "a finite number")
    return value


def inner_circumference(system: str, size) -> float:
    """Inner circumference in mm (= ISO 8653 size) of ``size`` in ``system``."""
    system = resolve_system(system)
    spec = _spec(system)
    kind = spec["kind"]
    if kind == "letters":
        return spec["first_circumference"] + spec["letter_step"] * _uk_index(size)
    value = _number("size", size)
    if kind == "linear":
        lo, hi, step = spec["min"], spec["max"], spec["step"]
        if not (lo - 1e-9 <= value <= hi + 1e-9):
            raise JewelError("size", size, f"a {system} ring size in [{lo:g}, {hi:g}]")
        if system == "jp" and abs(value - round(value)) > 1e-9:
            raise JewelError("size", size, f"a whole jp ring size in [{lo:g}, {hi:g}]")
        del step
        measure = spec["offset"] + spec["slope"] * value
        return measure * math.pi if spec["quantity"] == "diameter" else measure
    # published table of whole sizes
    sizes, values = spec["sizes"], spec["values"]
    if abs(value - round(value)) > 1e-9 or int(round(value)) not in sizes:
        raise JewelError("size", size, f"a whole {system} ring size in [{sizes[0]}, {sizes[-1]}]")
    measure = values[sizes.index(int(round(value)))]
    return measure * math.pi if spec["quantity"] == "diameter" else measure


def inner_diameter(system: str, size) -> float:
    """Inner diameter in mm of ``size`` in ``system``."""
    return inner_circumference(system, size) / math.pi


def sizes(system: str) -> list:
    """The standard sizes of ``system``, smallest first (floats, or labels for ``uk``)."""
    system = resolve_system(system)
    spec = _spec(system)
    if spec["kind"] == "letters":
        n = len(spec["letters"])
        return [_uk_label(i / 2) for i in range(2 * n - 1)]
    if spec["kind"] == "table":
        return [float(s) for s in spec["sizes"]]
    count = int(round((spec["max"] - spec["min"]) / spec["step"]))
    return [spec["min"] + i * spec["step"] for i in range(count + 1)]


def circumference_range(system: str) -> tuple[float, float]:
    """Inner circumference (mm) of the smallest and largest size of ``system``."""
    all_sizes = sizes(system)
    return inner_circumference(system, all_sizes[0]), inner_circumference(system, all_sizes[-1])


def to_system(system: str, inner_circumference_mm) -> float | str:
    """The standard size of ``system`` nearest to a ring of this inner circumference (mm).

    Returns a float (``iso``, ``us``, ``swiss``, ``jp``, ``hk``) or a label (``uk``). A
    circumference more than half a step beyond the system's table raises :class:`JewelError`
    (field ``inner_circumference``).
    """
    system = resolve_system(system)
    c = _number("inner_circumference", inner_circumference_mm)
    candidates = sizes(system)
    circ = [inner_circumference(system, s) for s in candidates]
    lo_step = circ[1] - circ[0]
    hi_step = circ[-1] - circ[-2]
    if not (circ[0] - lo_step / 2 - 1e-9 <= c <= circ[-1] + hi_step / 2 + 1e-9):
        raise JewelError(
            "inner_circumference",
            inner_circumference_mm,
            f"a circumference in [{circ[0] - lo_step / 2:.2f}, "
            f"{circ[-1] + hi_step / 2:.2f}] mm for {system} sizes "
            f"{candidates[0]}..{candidates[-1]}",
        )
    best = min(range(len(circ)), key=lambda i: abs(circ[i] - c))
    return candidates[best]


def convert(size, from_system: str, to: str) -> float | str:
    """Nearest size in system ``to`` of ``size`` given in ``from_system``."""
    return to_system(to, inner_circumference(from_system, size))
