# SPDX-License-Identifier: GPL-3.0-or-later
"""Mountings: shanks, prong heads, bezels, channels, bails, pendants, brooches, studs.

Frames and units (millimetres). A stone sits with its girdle centred on z = 0, table up +Z, its
width along X and its length along Y; what a setting needs from it is a :class:`Seat`. A ring's
finger axis is Y; the top of the ring (where a head sits) is +Z.

Every generator returns a closed, manifold, outward-oriented :class:`~.mesh.Mesh` (possibly
several shells: prongs, gallery rings, bars ... that overlap and are meant to be unioned by the
caller) or raises :class:`~.errors.JewelError` naming the parameter and its valid range. The
parameters of each kind, with defaults and hard ranges, are in :data:`PARAMS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import JewelError
from .mesh import Mesh, circle, concatenate, prism, signed_area, sweep
from .params import Param, validate_params


# --- parameters -----------------------------------------------------------------------------
def _f(name, default, lo, hi, unit, text, optional=False):
    return Param(name, default, lo, hi, unit, text, None, "float", optional)


def _i(name, default, lo, hi, text):
    return Param(name, default, lo, hi, "", text, None, "int")


def _c(name, default, choices, text):
    return Param(name, default, None, None, "", text, tuple(choices), "choice")


def _b(name, default, text):
    return Param(name, default, None, None, "", text, None, "bool")


SHANK_PROFILES = ("flat", "comfort", "d_shape", "court", "knife_edge", "round_wire")
CLAWS = ("round", "claw", "v", "flat")

PARAMS: dict[str, dict[str, Param]] = {}


def _register(kind: str, *params: Param) -> None:
    PARAMS[kind] = {p.name: p for p in params}


_register(
    "shank",
    _f(
        "inner_diameter",
        17.32,
        10.0,
        30.0,
        "mm",
        "Inner diameter of the band at its narrowest point (US 7 = 17.32 mm; see ringsize)",
    ),
    _f("width", 2.5, 1.0, 15.0, "mm", "Band width along the finger axis (Y) at the top"),
    _f("thickness", 1.8, 0.6, 6.0, "mm", "Radial thickness of the band at the top"),
    _c(
        "profile",
        "comfort",
        SHANK_PROFILES,
        "Cross-section: flat (rectangle), comfort (flat outside, domed inside), d_shape (flat "
        "inside, domed outside), court (domed both sides), knife_edge (ridge outside), "
        "round_wire (ellipse)",
    ),
    _f(
        "bottom_width",
        None,
        1.0,
        15.0,
        "mm",
        "Band width at the bottom of the ring (taper toward the palm); None = same as width",
        optional=True,
    ),
    _f(
        "bottom_thickness",
        None,
        0.6,
        6.0,
        "mm",
        "Radial thickness at the bottom of the ring; None = same as thickness",
        optional=True,
    ),
    _i("segments", 96, 24, 720, "Stations around the ring"),
    _i("profile_segments", 12, 4, 64, "Points along each curved side of the cross-section"),
)

_register(
    "prong_head",
    _i(
        "prongs",
        4,
        3,
        8,
        "Number of prongs, spread around the girdle outline (4: at the " "corners of square and rectangular stones)",
    ),
    _f("prong_diameter", 0.8, 0.3, 3.0, "mm", "Prong wire diameter (width of flat / V prongs)"),
    _f(
        "height", 2.0, 0.3, 15.0, "mm", "Length of the head below the girdle (girdle bottom to " "the base of the head)"
    ),
    _f("tip_height", 0.6, 0.1, 3.0, "mm", "How far the prong tips rise above the girdle top"),
    _c(
        "claw",
        "round",
        CLAWS,
        "Tip shape: round (domed bead), claw (tapered hook), v (chevron " "for points and corners), flat (flat tab)",
    ),
    _f("rake", 20.0, 0.0, 60.0, "deg", "Inward lean of the prongs over the crown, from vertical"),
    _f("base_scale", 0.75, 0.3, 1.2, "", "Size of the head's base relative to the girdle"),
    _b("gallery", True, "Add a gallery ring halfway down and a base ring joining the prongs"),
    _f("gallery_wire", 0.6, 0.2, 2.0, "mm", "Wire diameter of the gallery and base rings"),
    _f("clearance", 0.05, 0.0, 0.5, "mm", "Gap between the girdle and the prongs' seats"),
    _f("rotation", 0.0, -180.0, 180.0, "deg", "Rotation of the prong layout about Z"),
    _i("segments", 12, 6, 48, "Sides of each prong's cross-section"),
)

_register(
    "bezel",
    _f("wall", 0.5, 0.2, 3.0, "mm", "Wall thickness of the collar"),
    _f("height", 1.0, 0.1, 8.0, "mm", "Height of the wall above the girdle top"),
    _f(
        "lip",
        0.1,
        0.0,
        1.0,
        "mm",
        "Inward overhang of the top edge over the crown (burnished "
        "lip, modelled as a chamfer; under 0.01 mm = none)",
    ),
    _f("depth", 1.0, 0.2, 15.0, "mm", "Extent of the collar below the girdle bottom"),
    _f(
        "ledge",
        0.1,
        0.02,
        0.25,
        "",
        "Width of the seat ledge inward of the girdle outline, as a fraction of the stone's "
        "smaller half-width (so it fits melee and large stones alike)",
    ),
    _f("clearance", 0.05, 0.0, 0.5, "mm", "Gap between the girdle and the inner wall"),
)

_register(
    "channel",
    _i("count", 5, 1, 60, "Number of stones in the row (along X)"),
    _f("gap", 0.2, 0.0, 2.0, "mm", "Girdle-to-girdle gap between neighbouring stones"),
    _f("wall", 0.6, 0.3, 3.0, "mm", "Rail thickness"),
    _f("wall_height", 0.5, 0.1, 5.0, "mm", "Rail height above the girdle top"),
    _f("depth", 1.2, 0.3, 10.0, "mm", "Rail depth below the girdle bottom"),
    _f(
        "overlap",
        0.1,
        0.02,
        0.5,
        "",
        "How far the rails reach over and under the stone edge (slot depth), as a fraction of "
        "the stone's half-width across the row",
    ),
    _b("bars", True, "Bars under the gaps and at both ends, joining the rails"),
    _f("bar_width", 0.5, 0.2, 3.0, "mm", "Width of the bars along the row"),
    _f(
        "arc_radius",
        0.0,
        0.0,
        200.0,
        "mm",
        "Bend radius of the row about the Y axis (girdle plane), e.g. a ring's outer radius; " "0 = straight",
    ),
    _f("clearance", 0.05, 0.0, 0.5, "mm", "Gap between the stones' sides and the rails"),
)

_register(
    "bail",
    _f("loop_diameter", 4.0, 1.5, 15.0, "mm", "Inner diameter of the loop the chain runs through"),
    _f("wire", 1.0, 0.4, 4.0, "mm", "Radial thickness of the loop"),
    _f("width", 2.0, 0.5, 10.0, "mm", "Width of the loop along the chain (X)"),
    _i("segments", 48, 16, 256, "Stations around the loop"),
)

_register(
    "pendant",
    _c("style", "bezel", ("bezel", "plate"), "bezel: open-backed collar; plate: collar closed by " "a back plate"),
    _f("wall", 0.6, 0.2, 3.0, "mm", "Frame (collar) wall thickness"),
    _f("height", 0.8, 0.1, 8.0, "mm", "Frame height above the girdle top"),
    _f(
        "depth",
        1.0,
        0.2,
        15.0,
        "mm",
        "Frame extent below the girdle bottom (a plate back " "extends it below the culet)",
    ),
    _f("plate_thickness", 0.8, 0.3, 4.0, "mm", "Back plate thickness (style plate)"),
    _f("clearance", 0.05, 0.0, 0.5, "mm", "Gap between the girdle and the frame"),
    _f("loop_diameter", 3.0, 1.5, 15.0, "mm", "Bail loop inner diameter"),
    _f("wire", 0.8, 0.4, 4.0, "mm", "Bail loop radial thickness"),
    _f("bail_width", 1.5, 0.5, 10.0, "mm", "Bail width along the chain (X)"),
)

_register(
    "brooch_base",
    _c("shape", "oval", ("oval", "rectangle", "round"), "Outline of the base plate"),
    _f("width", 30.0, 8.0, 80.0, "mm", "Plate size along X (the pin's direction)"),
    _f("length", 20.0, 8.0, 80.0, "mm", "Plate size along Y (ignored for round)"),
    _f("thickness", 1.2, 0.5, 4.0, "mm", "Plate thickness (front face at z = 0)"),
    _f(
        "corner_radius",
        2.0,
        0.0,
        20.0,
        "mm",
        "Corner radius of a rectangle (at most half the " "smaller side; under 0.01 mm = sharp)",
    ),
    _f("pin_length", 25.0, 5.0, 75.0, "mm", "Pin length, hinge to tip (at most width - 4 mm)"),
    _f("pin_diameter", 0.9, 0.6, 1.5, "mm", "Pin wire diameter"),
    _i("segments", 64, 16, 256, "Points around a round or oval outline / per rounded corner x4"),
)

_register(
    "earring_stud",
    _f("post_length", 11.0, 6.0, 15.0, "mm", "Post length below the cup (10-12 mm typical)"),
    _f("post_diameter", 0.8, 0.6, 1.2, "mm", "Post diameter (0.8 mm typical)"),
    _f("cup_wall", 0.4, 0.2, 1.5, "mm", "Setting cup wall thickness"),
    _f("cup_height", 0.6, 0.1, 3.0, "mm", "Cup wall height above the girdle top"),
    _f("cup_floor", 0.4, 0.2, 2.0, "mm", "Cup floor thickness (under the culet)"),
    _f("clearance", 0.05, 0.0, 0.5, "mm", "Gap between the girdle and the cup wall"),
    _b("butterfly", False, "Add a butterfly (friction) back on the post"),
    _f("butterfly_size", 5.0, 3.0, 10.0, "mm", "Butterfly span across its wings (X)"),
    _f("butterfly_thickness", 0.5, 0.3, 1.5, "mm", "Butterfly plate thickness"),
)


_register(
    "signet",
    _c("shape", "oval", ("oval", "rectangle", "cushion"), "Outline of the signet face"),
    _f("width", 12.0, 4.0, 30.0, "mm", "Face size along Y (across the finger)"),
    _f("length", 10.0, 4.0, 30.0, "mm", "Face size along X (around the finger)"),
    _f("thickness", 1.6, 0.5, 6.0, "mm", "Height of the flat face above the band's top (z = 0)"),
    _f(
        "corner_radius",
        1.5,
        0.0,
        15.0,
        "mm",
        "Corner radius of a rectangle (cushion: fixed " "superellipse; under 0.01 mm = sharp)",
    ),
    _f(
        "bevel",
        0.3,
        0.0,
        2.0,
        "mm",
        "Chamfer around the top edge (at most a quarter of the "
        "face's smaller half-size and of the thickness; under "
        "0.01 mm = none)",
    ),
    _f(
        "band_radius", 10.5, 5.0, 40.0, "mm", "Outer radius of the band under the face: the face's underside follows it"
    ),
    _f("embed", 0.3, 0.0, 3.0, "mm", "How far the underside sinks into the band"),
    _i("segments", 64, 16, 256, "Points around the face outline"),
)


def defaults(kind: str) -> dict[str, Any]:
    """The default value of every parameter of ``kind``."""
    return {name: p.default for name, p in PARAMS[kind].items()}


def validate(kind: str, values: dict[str, Any]) -> dict[str, Any]:
    """``values`` completed with defaults and checked against :data:`PARAMS` [kind]."""
    if kind not in PARAMS:
        raise JewelError("kind", kind, f"one of {', '.join(PARAMS)}")
    return check_params(PARAMS[kind], values, kind)


def check_params(table: dict[str, Param], values: dict[str, Any], kind: str) -> dict[str, Any]:
    """``values`` completed with the defaults of ``table`` and checked against its ranges
    (errors name the bare parameter; the jewel file reader adds the part's path)."""
    del kind  # the message lists the parameters themselves
    return validate_params(values, table)


# --- the stone seat -------------------------------------------------------------------------
@dataclass(frozen=True)
class Seat:
    """What a setting needs from its stone (the cut module's ``Stone`` has the same fields)."""

    outline: np.ndarray
    """(k, 2) girdle outline, counter-clockwise, around the origin (mm)."""
    girdle_top: float
    girdle_bottom: float
    table_z: float
    culet_z: float

    @classmethod
    def of(cls, stone) -> Seat:
        """The seat of anything with the five fields (e.g. a cut ``Stone``)."""
        return cls(
            np.asarray(stone.outline, float),
            float(stone.girdle_top),
            float(stone.girdle_bottom),
            float(stone.table_z),
            float(stone.culet_z),
        )

    @classmethod
    def round(cls, diameter: float, segments: int = 64) -> Seat:
        """A round brilliant-like seat: girdle 3 %, crown 16 %, pavilion 43 % of the diameter."""
        d = float(diameter)
        return cls(circle(d / 2, segments), 0.015 * d, -0.015 * d, 0.175 * d, -0.445 * d)


@dataclass
class _Outline:
    points: np.ndarray  # (k, 2) CCW, cleaned
    normals: np.ndarray  # (k, 2) unit outward vertex normals
    miter: np.ndarray  # (k,) offset scale along the normal for a uniform offset
    half: np.ndarray  # (2,) half extents along X and Y
    r_eq: float  # radius of the circle of equal area
    seat: Seat

    @property
    def pavilion_slope(self) -> float:
        return max((self.seat.girdle_bottom - self.seat.culet_z) / self.r_eq, 0.05)

    @property
    def crown_slope(self) -> float:
        return max((self.seat.table_z - self.seat.girdle_top) / (0.45 * self.r_eq), 0.05)

    @property
    def convex(self) -> bool:
        e = np.roll(self.points, -1, axis=0) - self.points
        turn = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
        return bool((turn >= -1e-9 * float(self.half.max()) ** 2).all())

    def offset(self, distance: float) -> np.ndarray:
        """The outline offset by ``distance`` (outward positive)."""
        return self.rings([distance])[0]

    def rings(self, distances) -> list[np.ndarray]:
        """Offsets of the outline by each distance, all with the same number of points in
        correspondence (so that they can be lofted). Convex outlines are offset along the
        mitred vertex normals (exact); others with Clipper (manifold3d) and resampled along
        common rays from the origin, so concave corners never fold over."""
        if self.convex:
            return [self.points + (d * self.miter)[:, None] * self.normals for d in distances]
        import manifold3d

        angles = np.arctan2(self.points[:, 1], self.points[:, 0])
        angles = np.unique(np.concatenate([angles, np.linspace(-np.pi, np.pi, 256, endpoint=False)]))
        keep = np.r_[True, np.diff(angles) > 1e-4]
        angles = angles[keep]
        if angles[-1] - angles[0] > 2 * np.pi - 1e-4:
            angles = angles[:-1]
        cs = manifold3d.CrossSection([self.points])
        out = []
        for d in distances:
            if abs(d) < 1e-12:
                poly = self.points
            else:
                polys = cs.offset(float(d), manifold3d.JoinType.Miter, 2.0).to_polygons()
                if not polys:
                    raise JewelError("seat.outline", "too small", "an outline that survives an " f"offset of {d:g} mm")
                poly = max((np.asarray(q, float) for q in polys), key=lambda q: abs(signed_area(q)))
            out.append(_ray_points(poly, angles))
        return out


def _ray_points(poly: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Farthest crossing of each ray from the origin at ``angles`` with polygon ``poly``."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)[:, None, :]  # (A, 1, 2)
    a = poly[None, :, :]
    e = (np.roll(poly, -1, axis=0) - poly)[None, :, :]  # (1, E, 2)
    det = d[..., 0] * (-e[..., 1]) + d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (a[..., 0] * (-e[..., 1]) + a[..., 1] * e[..., 0]) / det
        u = (d[..., 0] * a[..., 1] - d[..., 1] * a[..., 0]) / det
    ok = np.isfinite(t) & (t > 0) & (u >= -1e-12) & (u <= 1 + 1e-12)
    t = np.where(ok, t, -np.inf).max(axis=1)
    missing = ~np.isfinite(t)
    if missing.any():  # origin outside (should not happen): nearest vertex along the ray
        proj = poly @ d[missing, 0, :].T
        t[missing] = proj.max(axis=0)
    return d[:, 0, :] * t[:, None]


def _loft(rings: list[np.ndarray], zs) -> Mesh:
    """Closed loft through profile points (ring k at height zs[k]); rings in correspondence."""
    k = len(rings)
    pts = np.stack([np.column_stack([r, np.full(len(r), z)]) for r, z in zip(rings, zs)], axis=1)
    n = pts.shape[0]
    j = np.arange(k)
    faces = []
    for i in range(n):
        a, b = i * k + j, i * k + (j + 1) % k
        c, d = ((i + 1) % n) * k + (j + 1) % k, ((i + 1) % n) * k + j
        faces += [np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)]
    m = Mesh(pts.reshape(-1, 3), np.concatenate(faces))
    if m.volume() < 0:
        m.faces = m.faces[:, ::-1].copy()
    return m


def _check_seat(seat) -> _Outline:
    if not isinstance(seat, Seat):
        try:
            seat = Seat.of(seat)
        except (AttributeError, TypeError, ValueError):
            raise JewelError(
                "seat", type(seat).__name__, "a Seat (outline, girdle_top, " "girdle_bottom, table_z, culet_z)"
            ) from None
    try:
        pts = np.asarray(seat.outline, dtype=np.float64)
    except (TypeError, ValueError):
        raise JewelError("seat.outline", "not numeric", "a (k, 2) array of points") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3 or not np.isfinite(pts).all():
        raise JewelError("seat.outline", f"shape {pts.shape}", "a finite (k, 2) array, k >= 3")
    # drop repeated points (and a closing duplicate)
    keep = np.linalg.norm(pts - np.roll(pts, 1, axis=0), axis=1) > 1e-9
    pts = pts[keep]
    if len(pts) < 3:
        raise JewelError("seat.outline", "degenerate", "at least 3 distinct points")
    half = np.abs(pts).max(axis=0)
    area = signed_area(pts) if 2 * half.max() <= 100.0 else 0.0  # (no overflow on 1e300 mm)
    if area < 0:
        pts = pts[::-1]
        area = -area
    if not (0.3 <= 2 * half.min() and 2 * half.max() <= 100.0) or area < 0.05:
        raise JewelError(
            "seat.outline", f"extent {2 * half[0]:.3g} x {2 * half[1]:.3g} mm", "a girdle between 0.3 and 100 mm across"
        )
    fields = {}
    for name in ("girdle_top", "girdle_bottom", "table_z", "culet_z"):
        value = getattr(seat, name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise JewelError(f"seat.{name}", value, "a number in mm") from None
        if not math.isfinite(value):
            raise JewelError(f"seat.{name}", value, "a finite number in mm")
        fields[name] = value
    if not fields["girdle_bottom"] <= 0.0 <= fields["girdle_top"]:
        raise JewelError(
            "seat.girdle_top", fields["girdle_top"], "girdle_bottom <= 0 <= girdle_top (girdle centred on z = 0)"
        )
    if fields["table_z"] <= fields["girdle_top"]:
        raise JewelError("seat.table_z", fields["table_z"], "above girdle_top")
    if fields["culet_z"] >= fields["girdle_bottom"]:
        raise JewelError("seat.culet_z", fields["culet_z"], "below girdle_bottom")
    if fields["girdle_top"] - fields["girdle_bottom"] > 2 * half.max():
        raise JewelError("seat.girdle_top", fields["girdle_top"], "a girdle thinner than the stone")
    # outward vertex normals and miter factors
    e_next = np.roll(pts, -1, axis=0) - pts
    e_prev = pts - np.roll(pts, 1, axis=0)

    def perp(e):
        n = np.stack([e[:, 1], -e[:, 0]], axis=1)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    n_next, n_prev = perp(e_next), perp(e_prev)
    normals = n_next + n_prev
    length = np.linalg.norm(normals, axis=1)
    bad = length < 1e-6  # a hairpin: fall back to the radial direction
    normals[bad] = pts[bad]
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    if (length < 1e-9).any():  # a hairpin at the stone's axis: no outward direction there
        raise JewelError("seat.outline", "folds back on the stone's axis", "an outline around the stone's axis (z)")
    normals /= length
    cos_half = np.einsum("ij,ij->i", normals, n_next)
    miter = 1.0 / np.clip(cos_half, 0.4, 1.0)
    # the origin must be inside: every point seen counter-clockwise
    seat = Seat(pts, fields["girdle_top"], fields["girdle_bottom"], fields["table_z"], fields["culet_z"])
    return _Outline(pts, normals, miter, half, math.sqrt(area / math.pi), seat)


# --- construction helpers -------------------------------------------------------------------
def _tube(path: np.ndarray, profile: np.ndarray, reference: np.ndarray, scales: np.ndarray | None = None) -> Mesh:
    """Capped sweep of ``profile`` (s along ``reference`` made normal to the path, t across)."""
    path = np.asarray(path, float)
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    ref = np.asarray(reference, float)
    u = ref - np.einsum("ij,ij->i", ref, tangent)[:, None] * tangent
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(tangent, u)
    return sweep(profile, path, u, v, closed=False, scales=scales, fan_caps=True)


def _ring(path: np.ndarray, profile: np.ndarray, up=(0.0, 0.0, 1.0)) -> Mesh:
    """Closed sweep of ``profile`` (s outward in the horizontal plane, t up) along a closed
    horizontal ``path`` (k, 3)."""
    path = np.asarray(path, float)
    tangent = np.roll(path, -1, axis=0) - np.roll(path, 1, axis=0)
    up = np.broadcast_to(np.asarray(up, float), path.shape)
    out = np.cross(tangent, up)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return sweep(profile, path, out, up.copy(), closed=True)


def _rounded_rect(a: float, b: float, r: float, n: int) -> np.ndarray:
    """CCW rectangle [-a, a] x [-b, b] with corner radius r (n points per corner)."""
    r = min(r, 0.999 * min(a, b))
    if r < 0.01:  # corners rounder than 0.01 mm are modelled sharp
        return np.array([[-a, -b], [a, -b], [a, b], [-a, b]], float)
    pts = []
    for cx, cy, start in (
        (a - r, -b + r, -0.5 * np.pi),
        (a - r, b - r, 0.0),
        (-a + r, b - r, 0.5 * np.pi),
        (-a + r, -b + r, np.pi),
    ):
        ang = start + np.linspace(0.0, 0.5 * np.pi, n + 1)
        pts.extend(zip(cx + r * np.cos(ang), cy + r * np.sin(ang)))
    pts = np.array(pts)
    keep = np.linalg.norm(pts - np.roll(pts, 1, axis=0), axis=1) > 1e-9
    return pts[keep]


def _frame_y_rotation(angle: float, origin) -> np.ndarray:
    """4x4: rotation by ``angle`` about +Y (taking +Z toward +X), then translation."""
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    m[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    m[:3, 3] = origin
    return m


def _box(x0, x1, y0, y1, z0, z1) -> Mesh:
    return prism(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float), z0, z1, fan_caps=True)


# --- shank ----------------------------------------------------------------------------------
def _shank_profile(kind: str, n: int) -> np.ndarray:
    """Normalised cross-section: s in [0, 1] from the inner to the outer surface, t in
    [-0.5, 0.5] across the band."""
    phi = np.linspace(-0.5 * np.pi, 0.5 * np.pi, n + 1)
    if kind == "flat":
        return np.array([[0, -0.5], [1, -0.5], [1, 0.5], [0, 0.5]], float)
    if kind == "round_wire":
        a = np.linspace(0.0, 2 * np.pi, 2 * n, endpoint=False)
        return np.stack([0.5 + 0.5 * np.cos(a), 0.5 * np.sin(a)], axis=1)
    if kind == "knife_edge":
        e = 0.35
        return np.array([[0, -0.5], [e, -0.5], [1, 0], [e, 0.5], [0, 0.5]], float)
    t = 0.5 * np.sin(phi)  # -0.5 .. 0.5
    dome_out = lambda e: np.stack([e + (1 - e) * np.cos(phi), t], axis=1)  # noqa: E731
    inner = lambda c: np.stack([c * (2 * t[::-1]) ** 2, t[::-1]], axis=1)  # noqa: E731
    if kind == "d_shape":
        return np.vstack([[[0.0, -0.5]], dome_out(0.4), [[0.0, 0.5]]])
    if kind == "comfort":
        return np.vstack([[[1.0, -0.5], [1.0, 0.5]], inner(0.3)])
    if kind == "court":
        return np.vstack([dome_out(0.55), inner(0.3)])
    raise JewelError("profile", kind, f"one of {', '.join(SHANK_PROFILES)}")


def shank(
    inner_diameter: float = 17.32,
    width: float = 2.5,
    thickness: float = 1.8,
    profile: str = "comfort",
    bottom_width: float | None = None,
    bottom_thickness: float | None = None,
    segments: int = 96,
    profile_segments: int = 12,
) -> Mesh:
    """A ring band around the Y (finger) axis.

    The band's inner surface, at its narrowest point across the width, is a circle of diameter
    ``inner_diameter`` in the XZ plane centred on the origin; the top of the ring is +Z, where
    the outer surface is at ``z = inner_diameter / 2 + thickness``. Width and thickness taper
    smoothly (cosine blend) to ``bottom_width`` / ``bottom_thickness`` at -Z.
    """
    p = validate(
        "shank",
        dict(
            inner_diameter=inner_diameter,
            width=width,
            thickness=thickness,
            profile=profile,
            bottom_width=bottom_width,
            bottom_thickness=bottom_thickness,
            segments=segments,
            profile_segments=profile_segments,
        ),
    )
    r = p["inner_diameter"] / 2.0
    wb = p["width"] if p["bottom_width"] is None else p["bottom_width"]
    tb = p["thickness"] if p["bottom_thickness"] is None else p["bottom_thickness"]
    theta = np.linspace(0.0, 2 * np.pi, p["segments"], endpoint=False)  # 0 = top (+Z)
    blend = 0.5 * (1.0 + np.cos(theta))  # 1 at the top, 0 at the bottom
    w = wb + (p["width"] - wb) * blend
    t = tb + (p["thickness"] - tb) * blend
    radial = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], axis=1)
    origins = r * radial
    u = radial * t[:, None]
    v = np.tile([0.0, 1.0, 0.0], (len(theta), 1)) * w[:, None]
    return sweep(_shank_profile(p["profile"], p["profile_segments"]), origins, u, v, closed=True)


# --- prong head -----------------------------------------------------------------------------
def _ray_hit(points: np.ndarray, direction: np.ndarray) -> tuple[float, int]:
    """Farthest parameter ``t`` where the ray ``t * direction`` crosses the polygon, and the
    index of the edge hit."""
    a = points
    b = np.roll(points, -1, axis=0)
    e = b - a
    det = direction[0] * (-e[:, 1]) - direction[1] * (-e[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (a[:, 0] * (-e[:, 1]) - a[:, 1] * (-e[:, 0])) / det
        s = (direction[0] * a[:, 1] - direction[1] * a[:, 0]) / det
    ok = np.isfinite(t) & np.isfinite(s) & (t > 0) & (s >= -1e-9) & (s <= 1 + 1e-9)
    if not ok.any():
        j = int(np.argmax(points @ direction))
        return float(np.linalg.norm(points[j])), j
    t = np.where(ok, t, -np.inf)
    j = int(np.argmax(t))
    return float(t[j]), j


def prong_positions(outline: _Outline, prongs: int, rotation_deg: float = 0.0):
    """Girdle points and outward normals where the prongs stand (2D arrays (n, 2))."""
    pts = outline.points
    half = outline.half
    norm_pts = pts / half
    angles = 0.5 * np.pi + np.pi / prongs + 2 * np.pi * np.arange(prongs) / prongs + math.radians(rotation_deg)
    positions, normals = [], []
    size = float(half.max())
    for a in angles:
        d = np.array([math.cos(a), math.sin(a)])
        t, j = _ray_hit(norm_pts, d)
        q = t * d * half
        k = len(pts)
        near = np.linalg.norm(pts - q, axis=1)
        i = int(np.argmin(near))
        if near[i] < 1e-3 * size:  # on a vertex (a corner): use the vertex normal
            n = outline.normals[i]
        else:
            e = pts[(j + 1) % k] - pts[j]
            n = np.array([e[1], -e[0]]) / np.linalg.norm(e)
        positions.append(q)
        normals.append(n)
    return np.array(positions), np.array(normals)


def _prong_profile(claw: str, r: float, n: int) -> np.ndarray:
    if claw == "flat":
        return _rounded_rect(0.5 * r, 1.2 * r, 0.2 * r, 2)
    if claw == "v":
        alpha = math.radians(50.0)
        length, w = 1.6 * r, 0.8 * r
        o = np.array([r, 0.0])
        d_plus = np.array([-math.cos(alpha), math.sin(alpha)])
        d_minus = np.array([-math.cos(alpha), -math.sin(alpha)])
        inner = np.array([r - w / math.sin(alpha), 0.0])
        e_plus, e_minus = o + length * d_plus, o + length * d_minus
        f_plus = inner + (length - w / math.tan(alpha)) * d_plus
        f_minus = inner + (length - w / math.tan(alpha)) * d_minus
        return np.array([o, e_plus, f_plus, inner, f_minus, e_minus])
    return circle(r, n)


def prong_head(
    seat,
    prongs: int = 4,
    prong_diameter: float = 0.8,
    height: float = 2.0,
    tip_height: float = 0.6,
    claw: str = "round",
    rake: float = 20.0,
    base_scale: float = 0.75,
    gallery: bool = True,
    gallery_wire: float = 0.6,
    clearance: float = 0.05,
    rotation: float = 0.0,
    segments: int = 12,
) -> Mesh:
    """A prong head for ``seat``: one closed swept tube per prong plus gallery and base rings.

    Prongs stand on the girdle outline (axis ``clearance + 0.6 * radius`` outside it, so the seat
    notch is 0.4 of the prong radius), run from the base ``height`` below the girdle bottom
    (where the head is ``base_scale`` times the girdle's size) up past the girdle and lean
    ``rake`` degrees inward over the crown to ``tip_height`` above the girdle top.
    """
    p = validate(
        "prong_head",
        dict(
            prongs=prongs,
            prong_diameter=prong_diameter,
            height=height,
            tip_height=tip_height,
            claw=claw,
            rake=rake,
            base_scale=base_scale,
            gallery=gallery,
            gallery_wire=gallery_wire,
            clearance=clearance,
            rotation=rotation,
            segments=segments,
        ),
    )
    ol = _check_seat(seat)
    s = ol.seat
    r = p["prong_diameter"] / 2.0
    positions, normals = prong_positions(ol, p["prongs"], p["rotation"])
    z_base = s.girdle_bottom - p["height"]
    lean = math.tan(math.radians(p["rake"]))
    profile = _prong_profile(p["claw"], r, p["segments"])
    parts = []
    for q, n in zip(positions, normals):
        g = q + n * (p["clearance"] + 0.6 * r)
        base = p["base_scale"] * g
        pts, scales = [], []
        for f in np.linspace(0.0, 1.0, 6):  # base -> girdle bottom
            pts.append(np.r_[base + (g - base) * f, z_base + (s.girdle_bottom - z_base) * f])
        if s.girdle_top - s.girdle_bottom > 1e-6:
            pts.append(np.r_[g, s.girdle_top])
        # above the girdle: bend inward (parabolic), vertical at the girdle
        hook = 1.6 if p["claw"] == "claw" else 1.0
        for f in np.linspace(0.0, 1.0, 7)[1:]:
            inward = p["tip_height"] * lean * f * f * hook + (0.25 * r * f**3 if hook > 1 else 0)
            pts.append(np.r_[g - n * inward, s.girdle_top + p["tip_height"] * f])
        pts = np.array(pts)
        scales = np.ones(len(pts))
        if p["claw"] == "round":  # domed bead: extend along the end tangent, shrinking
            tangent = pts[-1] - pts[-2]
            tangent /= np.linalg.norm(tangent)
            xs = np.array([0.35, 0.65, 0.85, 0.97])
            pts = np.vstack([pts, pts[-1] + np.outer(xs * r, tangent)])
            scales = np.r_[scales, np.sqrt(1.0 - xs**2)]
        elif p["claw"] == "claw":  # tapered hook
            taper = np.clip(np.linspace(1.4, -0.3, len(pts)), 0.0, 1.0)
            scales = 0.3 + 0.7 * taper
        elif p["claw"] == "v":
            scales[-3:] = [0.9, 0.8, 0.7]
        ref = np.tile(np.r_[n, 0.0], (len(pts), 1))
        parts.append(_tube(pts, profile, ref, scales))
    if p["gallery"]:
        wire = p["gallery_wire"] / 2.0
        ring_profile = circle(wire, 8)
        axis = ol.offset(p["clearance"] + 0.6 * r)
        for f in (0.45, 1.0):
            z = s.girdle_bottom - f * p["height"] + (1.25 * wire if f == 1.0 else 0.0)
            scale = 1.0 + (p["base_scale"] - 1.0) * f
            path = np.column_stack([axis * scale, np.full(len(axis), z)])
            parts.append(_ring(path, ring_profile))
    return concatenate(parts)


# --- bezel ----------------------------------------------------------------------------------
def _collar(ol: _Outline, wall: float, height: float, lip: float, depth: float, ledge: float, clearance: float) -> Mesh:
    s = ol.seat
    c, w = clearance, wall
    zt = s.girdle_top + height
    zb = s.girdle_bottom - depth
    drop = min((ledge + c) * ol.pavilion_slope, 0.6 * depth)
    prof = [(c + w, zb), (c + w, zt), (c - (lip if lip >= 0.01 else 0.0), zt)]
    if lip >= 0.01:  # a lip under 0.01 mm is modelled as none
        prof.append((c, zt - min(lip, 0.5 * height)))
    prof += [(c, s.girdle_bottom), (-ledge, s.girdle_bottom - drop), (-ledge, zb)]
    prof = np.array(prof, float)
    if signed_area(prof) < 0:
        prof = prof[::-1]
    offsets = sorted({float(o) for o in prof[:, 0]})
    ring_of = dict(zip(offsets, ol.rings(offsets)))
    return _loft([ring_of[float(o)] for o in prof[:, 0]], prof[:, 1])


def bezel(
    seat,
    wall: float = 0.5,
    height: float = 1.0,
    lip: float = 0.1,
    depth: float = 1.0,
    ledge: float = 0.1,
    clearance: float = 0.05,
) -> Mesh:
    """A collar around ``seat``: inner wall ``clearance`` outside the girdle outline, outer wall
    ``clearance + wall`` outside it, from ``depth`` below the girdle bottom to ``height`` above
    the girdle top, with a seat ledge ``ledge`` inward of the outline sloping like the pavilion.
    """
    p = validate("bezel", dict(wall=wall, height=height, lip=lip, depth=depth, ledge=ledge, clearance=clearance))
    ol = _check_seat(seat)
    ledge = p["ledge"] * float(ol.half.min())
    return _collar(ol, p["wall"], p["height"], p["lip"], p["depth"], ledge, p["clearance"])


# --- channel --------------------------------------------------------------------------------
def _row_layout(ol: _Outline, count: int, gap: float, arc_radius: float):
    """Stone frames of a channel row (centre x along X or angles on the arc)."""
    hx = float(ol.half[0])
    pitch = 2 * hx + gap
    if arc_radius == 0.0:
        xs = (np.arange(count) - (count - 1) / 2.0) * pitch
        return [_frame_y_rotation(0.0, (x, 0.0, 0.0)) for x in xs], pitch
    if arc_radius < 2 * hx + gap:
        raise JewelError("arc_radius", arc_radius, f"0 (straight) or at least {2 * hx + gap:.3g} " f"mm for this stone")
    step = 2 * math.asin(min(pitch / (2 * arc_radius), 1.0))
    fit = int(math.floor(1.9 * math.pi / step)) + 1
    if count > fit:
        raise JewelError("count", count, f"at most {fit} for this arc")
    angles = (np.arange(count) - (count - 1) / 2.0) * step
    frames = []
    for a in angles:
        origin = (arc_radius * math.sin(a), 0.0, arc_radius * math.cos(a) - arc_radius)
        frames.append(_frame_y_rotation(a, origin))
    return frames, step


def channel_placements(seat, count: int = 5, gap: float = 0.2, arc_radius: float = 0.0, **_ignored) -> np.ndarray:
    """(count, 4, 4) stone frames of the row that :func:`channel` holds."""
    ol = _check_seat(seat)
    p = validate("channel", dict(count=count, gap=gap, arc_radius=arc_radius))
    frames, _ = _row_layout(ol, p["count"], p["gap"], p["arc_radius"])
    return np.array(frames)


def channel(
    seat,
    count: int = 5,
    gap: float = 0.2,
    wall: float = 0.6,
    wall_height: float = 0.5,
    depth: float = 1.2,
    overlap: float = 0.1,
    bars: bool = True,
    bar_width: float = 0.5,
    arc_radius: float = 0.0,
    clearance: float = 0.05,
) -> Mesh:
    """Two rails holding a row of ``count`` stones along X (straight, or bent over an arc of
    ``arc_radius`` about the Y axis with its top at the origin), with slots for the girdles and
    bars under the gaps and at both ends. Stone frames: :func:`channel_placements`.
    """
    p = validate(
        "channel",
        dict(
            count=count,
            gap=gap,
            wall=wall,
            wall_height=wall_height,
            depth=depth,
            overlap=overlap,
            bars=bars,
            bar_width=bar_width,
            arc_radius=arc_radius,
            clearance=clearance,
        ),
    )
    ol = _check_seat(seat)
    s = ol.seat
    hx, hy = float(ol.half[0]), float(ol.half[1])
    p["overlap"] = p["overlap"] * hy  # a fraction of the half-width across the row
    frames, step = _row_layout(ol, p["count"], p["gap"], p["arc_radius"])
    ls, w, ov = hy + p["clearance"], p["wall"], p["overlap"]
    zt = s.girdle_top + p["wall_height"]
    zb = s.girdle_bottom - p["depth"]
    zc = s.girdle_top + min(ov * ol.crown_slope, 0.8 * p["wall_height"])
    zp = s.girdle_bottom - min(ov * ol.pavilion_slope, 0.8 * p["depth"])
    prof = np.array(
        [
            (ls + w, zb),
            (ls + w, zt),
            (ls - ov, zt),
            (ls - ov, zc),
            (ls, s.girdle_top),
            (ls, s.girdle_bottom),
            (ls - ov, zp),
            (ls - ov, zb),
        ]
    )
    if s.girdle_top - s.girdle_bottom < 1e-6:
        prof = np.delete(prof, 5, axis=0)
    margin = w + 0.5 * p["gap"]
    if p["arc_radius"] == 0.0:
        x0 = frames[0][0, 3] - hx - margin
        x1 = frames[-1][0, 3] + hx + margin
        xs = np.array([x0, x1])
        origins = np.column_stack([xs, np.zeros(2), np.zeros(2)])
        ups = np.tile([0.0, 0.0, 1.0], (2, 1))
    else:
        big_r = p["arc_radius"]
        extra = (hx + margin) / big_r
        a0 = -(p["count"] - 1) / 2.0 * step - extra
        n = max(8, int(math.ceil((-2 * a0) / math.radians(3.0))) + 1)
        angles = np.linspace(a0, -a0, n)
        ups = np.stack([np.sin(angles), np.zeros(n), np.cos(angles)], axis=1)
        origins = big_r * ups - np.array([0.0, 0.0, big_r])
    side = np.tile([0.0, 1.0, 0.0], (len(origins), 1))
    parts = [
        sweep(prof, origins, side, ups, closed=False, fan_caps=True),
        sweep(prof * [-1.0, 1.0], origins, side, ups, closed=False, fan_caps=True),
    ]
    bw = p["bar_width"]
    if p["bars"]:
        bar_top = s.girdle_bottom - max(0.05, 0.5 * (bw - p["gap"]) * ol.pavilion_slope + 0.05)
        bar_top = max(bar_top, zb + 0.25 * p["depth"])
        local = _box(-bw / 2, bw / 2, -(ls + 0.5 * w), ls + 0.5 * w, zb, bar_top)
        half_pitch = hx + 0.5 * p["gap"]
        for i in range(p["count"] + 1):
            if i < p["count"]:
                frame = frames[i] @ _frame_y_rotation(0.0, (-half_pitch, 0, 0))
            else:
                frame = frames[-1] @ _frame_y_rotation(0.0, (half_pitch, 0, 0))
            if p["arc_radius"] > 0:  # place the bar on the arc between the stones
                a = math.atan2(frame[0, 3], frame[2, 3] + p["arc_radius"])
                frame = _frame_y_rotation(
                    a, (p["arc_radius"] * math.sin(a), 0.0, p["arc_radius"] * (math.cos(a) - 1.0))
                )
            parts.append(local.transformed(frame))
    return concatenate(parts)


# --- bail, pendant --------------------------------------------------------------------------
def _bail(loop_diameter: float, wire: float, width: float, segments: int, centre=(0.0, 0.0, 0.0)) -> Mesh:
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    radial = np.stack([np.zeros_like(phi), np.cos(phi), np.sin(phi)], axis=1)
    origins = (loop_diameter / 2.0) * radial + np.asarray(centre, float)
    prof = _rounded_rect(wire / 2, width / 2, 0.3 * min(wire, width), 3) + [wire / 2, 0.0]
    x = np.tile([1.0, 0.0, 0.0], (segments, 1))
    return sweep(prof, origins, radial, x, closed=True)


def bail(loop_diameter: float = 4.0, wire: float = 1.0, width: float = 2.0, segments: int = 48) -> Mesh:
    """A bail loop in the YZ plane around the X axis (the chain runs along X): inner diameter
    ``loop_diameter`` centred on the origin, ``wire`` thick radially, ``width`` along X."""
    p = validate("bail", dict(loop_diameter=loop_diameter, wire=wire, width=width, segments=segments))
    return _bail(p["loop_diameter"], p["wire"], p["width"], p["segments"])


def _back_plate(ol: _Outline, distance: float, z0: float, z1: float) -> Mesh:
    return prism(ol.offset(distance), z0, z1, fan_caps=True)


def pendant(
    seat,
    style: str = "bezel",
    wall: float = 0.6,
    height: float = 0.8,
    depth: float = 1.0,
    plate_thickness: float = 0.8,
    clearance: float = 0.05,
    loop_diameter: float = 3.0,
    wire: float = 0.8,
    bail_width: float = 1.5,
) -> Mesh:
    """A pendant for ``seat``: a bezel frame, optionally closed by a back plate under the culet,
    and a bail above the top (+Y) of the frame overlapping it by half the wire. The pendant hangs
    along -Y, its front faces +Z."""
    p = validate(
        "pendant",
        dict(
            style=style,
            wall=wall,
            height=height,
            depth=depth,
            plate_thickness=plate_thickness,
            clearance=clearance,
            loop_diameter=loop_diameter,
            wire=wire,
            bail_width=bail_width,
        ),
    )
    ol = _check_seat(seat)
    s = ol.seat
    depth_eff = p["depth"]
    if p["style"] == "plate":
        depth_eff = max(depth_eff, s.girdle_bottom - s.culet_z + 0.1)
    ledge = min(0.3, 0.25 * float(ol.half.min()))
    parts = [_collar(ol, p["wall"], p["height"], 0.0, depth_eff, ledge, p["clearance"])]
    zb = s.girdle_bottom - depth_eff
    zt = s.girdle_top + p["height"]
    if p["style"] == "plate":
        parts.append(_back_plate(ol, p["clearance"] + 0.5 * p["wall"], zb - p["plate_thickness"], zb + 0.05))
    outer = ol.offset(p["clearance"] + p["wall"])
    top = float(outer[:, 1].max())
    radius = p["loop_diameter"] / 2.0
    centre = (0.0, top + radius + 0.5 * p["wire"], 0.5 * (zb + zt))
    parts.append(_bail(p["loop_diameter"], p["wire"], p["bail_width"], 48, centre))
    return concatenate(parts)


# --- brooch ---------------------------------------------------------------------------------
def brooch_base(
    shape: str = "oval",
    width: float = 30.0,
    length: float = 20.0,
    thickness: float = 1.2,
    corner_radius: float = 2.0,
    pin_length: float = 25.0,
    pin_diameter: float = 0.9,
    segments: int = 64,
) -> Mesh:
    """A brooch back: plate (front face z = 0, back at ``-thickness``), with a hinge, a pin
    along X (tapered to a point) and a C-catch on the back, the pin above the centre (+Y)."""
    p = validate(
        "brooch_base",
        dict(
            shape=shape,
            width=width,
            length=length,
            thickness=thickness,
            corner_radius=corner_radius,
            pin_length=pin_length,
            pin_diameter=pin_diameter,
            segments=segments,
        ),
    )
    a = p["width"] / 2.0
    b = a if p["shape"] == "round" else p["length"] / 2.0
    if p["pin_length"] > 2 * a - 4.0:
        raise JewelError("pin_length", p["pin_length"], f"at most {2 * a - 4.0:g} mm for a {2 * a:g} mm wide brooch")
    if p["shape"] == "rectangle":
        if p["corner_radius"] > min(a, b):
            raise JewelError("corner_radius", p["corner_radius"], f"at most {min(a, b):g} mm (half the smaller side)")
        outline = _rounded_rect(a, b, p["corner_radius"], max(2, p["segments"] // 4))
    else:
        ang = np.linspace(0.0, 2 * np.pi, p["segments"], endpoint=False)
        outline = np.stack([a * np.cos(ang), b * np.sin(ang)], axis=1)
    t = p["thickness"]
    parts = [prism(outline, -t, 0.0, fan_caps=True)]
    r = p["pin_diameter"] / 2.0
    y_pin = 0.2 * b
    # keep the pin's furniture inside the plate at this height
    x_room = a * math.sqrt(max(1.0 - (y_pin + 1.5) ** 2 / b**2, 0.0)) if p["shape"] != "rectangle" else a
    if p["pin_length"] > 2 * x_room - 3.0:
        raise JewelError("pin_length", p["pin_length"], f"at most {max(2 * x_room - 3.0, 0):.3g} mm for this brooch")
    z_pin = -t - (r + 0.5)
    x_h = -p["pin_length"] / 2.0
    # hinge block, pin axis through it
    parts.append(_box(x_h - 1.0, x_h + 1.0, y_pin - 1.2, y_pin + 1.2, z_pin - r - 0.6, -t + 0.2))
    # pin: from inside the hinge, tapering to a point over its last 1.5 mm
    xs = np.r_[
        np.linspace(x_h - 0.5, x_h + p["pin_length"] - 1.5, 2), x_h + p["pin_length"] - 1.5 + np.array([0.5, 1.0, 1.5])
    ]
    path = np.column_stack([xs, np.full(len(xs), y_pin), np.full(len(xs), z_pin)])
    scales = np.array([1.0, 1.0, 0.7, 0.4, 0.12])
    parts.append(_tube(path, circle(r, 12), np.tile([0.0, 0.0, 1.0], (len(xs), 1)), scales))
    # catch: a block with a slot open toward +Y in which the pin rests
    x_c = x_h + p["pin_length"] - 2.0
    z_low, z_s0, z_s1, z_top = z_pin - r - 0.7, z_pin - r - 0.1, z_pin + r + 0.1, -t + 0.2
    yb = -r - 0.1
    u_poly = np.array(
        [(-1.5, z_low), (1.5, z_low), (1.5, z_s0), (yb, z_s0), (yb, z_s1), (1.5, z_s1), (1.5, z_top), (-1.5, z_top)],
        float,
    ) + [y_pin, 0.0]
    origins = np.array([[x_c - 1.0, 0, 0], [x_c + 1.0, 0, 0]], float)
    ey, ez = np.tile([0.0, 1.0, 0.0], (2, 1)), np.tile([0.0, 0.0, 1.0], (2, 1))
    parts.append(sweep(u_poly, origins, ey, ez, closed=False, fan_caps=True))
    return concatenate(parts)


# --- earring stud ---------------------------------------------------------------------------
def earring_stud(
    seat,
    post_length: float = 11.0,
    post_diameter: float = 0.8,
    cup_wall: float = 0.4,
    cup_height: float = 0.6,
    cup_floor: float = 0.4,
    clearance: float = 0.05,
    butterfly: bool = False,
    butterfly_size: float = 5.0,
    butterfly_thickness: float = 0.5,
) -> Mesh:
    """A stud earring for ``seat``: a setting cup (collar reaching 0.15 mm below the culet and a
    floor), a post along -Z from the floor, and optionally a butterfly back (a plate with a hole
    0.1 mm wider than the post, lobes along X) halfway down the post, free of it."""
    p = validate(
        "earring_stud",
        dict(
            post_length=post_length,
            post_diameter=post_diameter,
            cup_wall=cup_wall,
            cup_height=cup_height,
            cup_floor=cup_floor,
            clearance=clearance,
            butterfly=butterfly,
            butterfly_size=butterfly_size,
            butterfly_thickness=butterfly_thickness,
        ),
    )
    ol = _check_seat(seat)
    s = ol.seat
    depth = max(s.girdle_bottom - s.culet_z + 0.15, 0.3)
    ledge = min(0.25, 0.25 * float(ol.half.min()))
    parts = [_collar(ol, p["cup_wall"], p["cup_height"], 0.0, depth, ledge, p["clearance"])]
    zb = s.girdle_bottom - depth
    z_floor = zb - p["cup_floor"]
    parts.append(_back_plate(ol, p["clearance"] + 0.5 * p["cup_wall"], z_floor, zb + 0.05))
    r = p["post_diameter"] / 2.0
    z_end = z_floor - p["post_length"]
    parts.append(prism(circle(r, 16), z_end, z_floor + 0.5 * p["cup_floor"], fan_caps=True))
    if p["butterfly"]:
        hole = r + 0.05
        span = max(p["butterfly_size"] / 2.0, hole + 1.0)
        phi = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
        lobes = span * (0.5 + 0.5 * np.abs(np.cos(phi)) ** 1.5)
        lobes = np.maximum(lobes, hole + 0.6)
        radial = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
        z0 = z_floor - 0.5 * p["post_length"]
        origins = hole * radial + [0.0, 0.0, z0]
        u = radial * (lobes - hole)[:, None]
        v = np.tile([0.0, 0.0, p["butterfly_thickness"]], (64, 1))
        square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        parts.append(sweep(square, origins, u, v, closed=True))
    return concatenate(parts)


# --- signet face ----------------------------------------------------------------------------
def signet(
    shape: str = "oval",
    width: float = 12.0,
    length: float = 10.0,
    thickness: float = 1.6,
    corner_radius: float = 1.5,
    bevel: float = 0.3,
    band_radius: float = 10.5,
    embed: float = 0.3,
    segments: int = 64,
) -> Mesh:
    """A signet face for the top of a band (frame: the band's top at the origin, finger axis
    Y): flat top at ``z = thickness`` with a chamfer, underside following the band's outer
    cylinder of ``band_radius`` (axis at ``z = -band_radius``) sunk ``embed`` into it."""
    p = validate(
        "signet",
        dict(
            shape=shape,
            width=width,
            length=length,
            thickness=thickness,
            corner_radius=corner_radius,
            bevel=bevel,
            band_radius=band_radius,
            embed=embed,
            segments=segments,
        ),
    )
    a, b = p["length"] / 2.0, p["width"] / 2.0
    big_r = p["band_radius"]
    if a >= 0.95 * big_r:
        raise JewelError("length", p["length"], f"at most {1.9 * big_r:.3g} mm on a band of " f"radius {big_r:g} mm")
    n = p["segments"]
    if p["shape"] == "rectangle":
        outline = _rounded_rect(a, b, p["corner_radius"], max(2, n // 4))
    else:
        ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        e = 2.0 if p["shape"] == "oval" else 4.0  # cushion: superellipse
        c, s_ = np.cos(ang), np.sin(ang)
        outline = np.stack([a * np.sign(c) * np.abs(c) ** (2 / e), b * np.sign(s_) * np.abs(s_) ** (2 / e)], axis=1)
    limit = min(0.25 * min(a, b), 0.25 * p["thickness"])
    if p["bevel"] > limit:
        raise JewelError(
            "bevel",
            p["bevel"],
            f"at most {limit:.3g} mm for this face (a quarter " "of its smaller half-size and of its thickness)",
        )
    bevel = p["bevel"]
    ol = _check_seat(Seat(outline, 0.0, 0.0, 1.0, -1.0))
    rings = ol.rings([0.0, -bevel]) if bevel >= 0.01 else ol.rings([0.0])
    base = rings[0]
    z_under = -(big_r - np.sqrt(big_r**2 - base[:, 0] ** 2)) - p["embed"]
    t = p["thickness"]
    layers = [np.column_stack([base, z_under])]
    if len(rings) == 2:
        layers += [
            np.column_stack([base, np.full(len(base), t - bevel)]),
            np.column_stack([rings[1], np.full(len(base), t)]),
        ]
    else:
        layers.append(np.column_stack([base, np.full(len(base), t)]))
    k = len(base)
    vertices = np.vstack(layers + [[[0.0, 0.0, -p["embed"]], [0.0, 0.0, t]]])
    j = np.arange(k)
    faces = []
    for i in range(len(layers) - 1):
        a0, a1 = i * k + j, i * k + (j + 1) % k
        b1, b0 = (i + 1) * k + (j + 1) % k, (i + 1) * k + j
        faces += [np.stack([a0, a1, b1], axis=1), np.stack([a0, b1, b0], axis=1)]
    bottom, top = len(vertices) - 2, len(vertices) - 1
    last = (len(layers) - 1) * k
    faces += [
        np.stack([np.full(k, bottom), (j + 1) % k, j], axis=1),
        np.stack([np.full(k, top), last + j, last + (j + 1) % k], axis=1),
    ]
    m = Mesh(vertices, np.concatenate(faces))
    if m.volume() < 0:
        m.faces = m.faces[:, ::-1].copy()
    return m


GENERATORS = {
    "shank": shank,
    "prong_head": prong_head,
    "bezel": bezel,
    "channel": channel,
    "bail": bail,
    "pendant": pendant,
    "brooch_base": brooch_base,
    "earring_stud": earring_stud,
    "signet": signet,
}
"""Generator of each kind; those in :data:`NEEDS_SEAT` take the seat as first argument."""

NEEDS_SEAT = frozenset({"prong_head", "bezel", "channel", "pendant", "earring_stud"})
