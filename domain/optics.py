# SPDX-License-Identifier: GPL-3.0-or-later
"""Pure optical helper functions for gem and metal materials (no ``bpy``).

Conventions
-----------
* Wavelengths are in **nanometres**.
* A conductor's complex refractive index is written ``n + i k`` (``k >= 0`` is the extinction
  coefficient); the relative dielectric function is ``eps = (n + i k) ** 2``.
* Angles are in **radians** unless a name ends in ``_deg``.
* Colours are tuples of three floats; "linear" means scene-linear Rec.709/sRGB primaries, which is
  what Blender's shader sockets take.

Formulas
--------
* Fresnel reflectance of an absorbing medium: the Fresnel amplitude coefficients with a complex
  index and complex Snell's law (Born & Wolf, *Principles of Optics*, §14.2), averaged over s and p
  for unpolarised light.
* Normal incidence: ``F0 = ((n - 1)^2 + k^2) / ((n + 1)^2 + k^2)``.
* Edge tint: O. Gulbrandsen, "Artist Friendly Metallic Fresnel", *Journal of Computer Graphics
  Techniques* 3(4), 64-72 (2014): reflectivity ``r`` (= F0) and edge tint ``g`` map to ``n, k``
  with ``n = g n_min + (1 - g) n_max``, ``n_min = (1 - r)/(1 + r)``,
  ``n_max = (1 + sqrt r)/(1 - sqrt r)``, ``k = sqrt(((n + 1)^2 r - (n - 1)^2) / (1 - r))``.
* F82 tint (the "F82 Tint" mode of Blender's Metallic BSDF, after N. Hoffman, "Fresnel Equations
  Considered Harmful", 2019): the ratio of the exact reflectance at 82 degrees to Schlick's
  approximation at 82 degrees.
* Dispersion: a two-term Cauchy law ``n(lambda) = A + B / lambda^2`` fitted through the refractive
  index at the sodium D line and a tabulated spread between two Fraunhofer lines.
* sRGB transfer function: IEC 61966-2-1:1999.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Iterable, Mapping, Sequence

# Fraunhofer line wavelengths in nm, as used for gemmological dispersion figures.
FRAUNHOFER_NM: dict[str, float] = {
    "B": 686.7,
    "C": 656.3,
    "D": 589.3,
    "F": 486.1,
    "G": 430.8,
}

# Wavelengths (nm) at which the metal catalogue tabulates n and k for the R, G, B channels.
RGB_WAVELENGTHS_NM: tuple[float, float, float] = (650.0, 550.0, 450.0)

_COS_82 = 1.0 / 7.0  # cos(81.787 deg): the angle Hoffman's F82 model is anchored at
"""Hoffman's "F82" angle is defined through mu = 1/7 (81.79 degrees)."""


# --------------------------------------------------------------------------- conductor Fresnel


def fresnel_conductor(n: float, k: float, theta: float, n_outside: float = 1.0) -> float:
    """Exact unpolarised Fresnel reflectance of a medium ``n + i k`` seen from a dielectric.

    ``theta`` is the angle of incidence in radians, measured from the normal, in ``[0, pi/2]``.
    ``n_outside`` is the (real) refractive index of the medium the light comes from (1 = air).
    """
    if not (0.0 <= theta <= math.pi / 2 + 1e-12):
        raise ValueError(f"theta must be in [0, pi/2] radians, got {theta!r}")
    eta = complex(n, k) / n_outside
    cos_i = math.cos(min(theta, math.pi / 2))
    sin2_i = 1.0 - cos_i * cos_i
    cos_t = cmath.sqrt(1.0 - sin2_i / (eta * eta))
    r_s = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    r_p = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return 0.5 * (abs(r_s) ** 2 + abs(r_p) ** 2)


def fresnel_conductor_deg(n: float, k: float, theta_deg: float, n_outside: float = 1.0) -> float:
    """:func:`fresnel_conductor` with the angle in degrees."""
    return fresnel_conductor(n, k, math.radians(theta_deg), n_outside)


def f0_from_nk(n: float, k: float, n_outside: float = 1.0) -> float:
    """Reflectance at normal incidence of ``n + i k`` against a medium of index ``n_outside``."""
    return ((n - n_outside) ** 2 + k * k) / ((n + n_outside) ** 2 + k * k)


def schlick(f0: float, cos_theta: float) -> float:
    """Schlick's approximation ``F0 + (1 - F0) (1 - cos)^5``."""
    return f0 + (1.0 - f0) * (1.0 - cos_theta) ** 5


def f82_tint_from_nk(n: float, k: float) -> float:
    """Hoffman's F82 tint: exact reflectance at mu = 1/7 divided by Schlick's there, clamped to [0, 1]."""
    exact = fresnel_conductor(n, k, math.acos(_COS_82))
    approx = schlick(f0_from_nk(n, k), _COS_82)
    return min(1.0, max(0.0, exact / approx))


# --------------------------------------------------------------------------- Gulbrandsen 2014


def _n_min(r: float) -> float:
    return (1.0 - r) / (1.0 + r)


def _n_max(r: float) -> float:
    sr = math.sqrt(r)
    return (1.0 + sr) / (1.0 - sr)


def edge_tint_from_nk(n: float, k: float) -> tuple[float, float]:
    """Gulbrandsen's ``(r, g)`` (reflectivity, edge tint) for one wavelength from ``n, k``.

    ``r`` is F0 and ``g = (n_max - n) / (n_max - n_min)`` so that :func:`nk_from_edge_tint` inverts
    it exactly. For real metals ``g`` lies in ``[0, 1]``; it is returned unclamped.
    """
    r = f0_from_nk(n, k)
    lo, hi = _n_min(r), _n_max(r)
    g = (hi - n) / (hi - lo)
    return r, g


def nk_from_edge_tint(r: float, g: float) -> tuple[float, float]:
    """Gulbrandsen's mapping from reflectivity ``r`` in (0, 1) and edge tint ``g`` to ``(n, k)``."""
    if not (0.0 < r < 1.0):
        raise ValueError(f"reflectivity r must be in (0, 1), got {r!r}")
    n = g * _n_min(r) + (1.0 - g) * _n_max(r)
    k2 = ((n + 1.0) ** 2 * r - (n - 1.0) ** 2) / (1.0 - r)
    return n, math.sqrt(max(0.0, k2))


# --------------------------------------------------------------------------- mixing (alloys)


def volume_fractions(mass_fractions: Mapping[str, float], densities: Mapping[str, float]) -> dict[str, float]:
    """Volume fractions from mass fractions and constituent densities (ideal mixing)."""
    volumes = {el: w / densities[el] for el, w in mass_fractions.items()}
    total = sum(volumes.values())
    return {el: v / total for el, v in volumes.items()}


def density_inverse_rule(mass_fractions: Mapping[str, float], densities: Mapping[str, float]) -> float:
    """Alloy density by the inverse rule of mixtures ``1/rho = sum(w_i / rho_i)`` (weights normalised)."""
    total_w = sum(mass_fractions.values())
    return total_w / sum(w / densities[el] for el, w in mass_fractions.items())


def mix_nk_linear_eps(
    parts: Iterable[tuple[float, float, float]],
) -> tuple[float, float]:
    """Effective ``(n, k)`` by linear mixing of dielectric functions.

    ``parts`` yields ``(volume_fraction, n, k)``; ``eps_eff = sum(f_i (n_i + i k_i)^2)`` and the
    returned ``n + i k`` is the root of ``eps_eff`` with ``k >= 0``. This is a first-order
    (Wiener upper-bound / virtual-crystal-like) approximation for a random solid solution, not a
    measurement.
    """
    eps = 0j
    total = 0.0
    for f, n, k in parts:
        eps += f * complex(n, k) ** 2
        total += f
    eps /= total
    root = cmath.sqrt(eps)
    if root.imag < 0:
        root = -root
    return root.real, root.imag


def interpolate_table(rows: Sequence[tuple[float, float, float]], wavelength_nm: float) -> tuple[float, float]:
    """Linear interpolation of ``(wavelength_nm, n, k)`` rows (sorted by wavelength) at one wavelength."""
    if not rows:
        raise ValueError("empty table")
    if not (rows[0][0] <= wavelength_nm <= rows[-1][0]):
        raise ValueError(f"{wavelength_nm} nm outside table range {rows[0][0]}-{rows[-1][0]} nm")
    for (w0, n0, k0), (w1, n1, k1) in zip(rows, rows[1:]):
        if w0 <= wavelength_nm <= w1:
            t = 0.0 if w1 == w0 else (wavelength_nm - w0) / (w1 - w0)
            return n0 + t * (n1 - n0), k0 + t * (k1 - k0)
    w, n, k = rows[-1]
    return n, k


# --------------------------------------------------------------------------- dispersion


def cauchy_coefficients(n_d: float, spread: float, lines: tuple[str, str] = ("B", "G")) -> tuple[float, float]:
    """Cauchy ``(A, B)`` with ``B`` in nm^2 such that ``n(D) = n_d`` and ``n(line2) - n(line1) = spread``.

    ``lines`` names the two Fraunhofer lines of the spread, longer wavelength first: ``("B", "G")``
    for the gemmological B-G figure, ``("C", "F")`` for the optical-glass C-F figure.
    """
    l1, l2 = FRAUNHOFER_NM[lines[0]], FRAUNHOFER_NM[lines[1]]
    b = spread / (1.0 / l2**2 - 1.0 / l1**2)
    a = n_d - b / FRAUNHOFER_NM["D"] ** 2
    return a, b


def cauchy_ior(n_d: float, spread: float, wavelength_nm: float, lines: tuple[str, str] = ("B", "G")) -> float:
    """Refractive index at ``wavelength_nm`` from ``n_D`` and a two-line spread (Cauchy model)."""
    a, b = cauchy_coefficients(n_d, spread, lines)
    return a + b / wavelength_nm**2


def spread_between(n_d: float, spread: float, lines_from: tuple[str, str], lines_to: tuple[str, str]) -> float:
    """Convert a dispersion spread between two line pairs (e.g. B-G to C-F) via the Cauchy model."""
    a, b = cauchy_coefficients(n_d, spread, lines_from)
    l1, l2 = FRAUNHOFER_NM[lines_to[0]], FRAUNHOFER_NM[lines_to[1]]
    return b * (1.0 / l2**2 - 1.0 / l1**2)


def abbe_number(n_d: float, n_f_minus_n_c: float) -> float:
    """Abbe number ``V_d = (n_D - 1) / (n_F - n_C)``."""
    return (n_d - 1.0) / n_f_minus_n_c


def abbe_from_bg(n_d: float, spread_bg: float) -> float:
    """Abbe number of a stone from ``n_D`` and its B-G spread (Cauchy conversion to C-F)."""
    return abbe_number(n_d, spread_between(n_d, spread_bg, ("B", "G"), ("C", "F")))


def channel_iors(stone: object, wavelengths: Sequence[float] = RGB_WAVELENGTHS_NM) -> tuple[float, ...]:
    """Per-channel refractive indices of a stone (anything with ``ior`` and ``dispersion_bg``)."""
    n_d = float(stone.ior)
    spread = float(stone.dispersion_bg)
    return tuple(cauchy_ior(n_d, spread, w) for w in wavelengths)


# --------------------------------------------------------------------------- colour


def srgb_to_linear(c: float) -> float:
    """sRGB-encoded component in [0, 1] to linear (IEC 61966-2-1)."""
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def linear_to_srgb(c: float) -> float:
    """Linear component in [0, 1] to sRGB encoding (IEC 61966-2-1)."""
    return 12.92 * c if c <= 0.0031308 else 1.055 * c ** (1.0 / 2.4) - 0.055


def srgb_to_linear_rgb(rgb: Sequence[float]) -> tuple[float, float, float]:
    r, g, b = (srgb_to_linear(float(x)) for x in rgb)
    return r, g, b


def linear_to_srgb_rgb(rgb: Sequence[float]) -> tuple[float, float, float]:
    r, g, b = (linear_to_srgb(float(x)) for x in rgb)
    return r, g, b
