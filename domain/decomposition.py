# SPDX-License-Identifier: GPL-3.0-or-later
"""Decomposition of jewels into parts without non-local reflection or transparency.

Paper, section 3.2: each jewel is split into parts whose shading depends only on the environment
cube map, the live mirror video and the outputs of earlier passes. This module takes plain data
(a :class:`Scene` of :class:`Part`) and returns a :class:`Decomposition`: what each part needs,
which part must read which other part's output, how mutual dependencies were resolved, and the
log of those decisions. :mod:`.passgraph` turns it into passes.

Frame (world space, millimetres, the same axes as the Blender scene after unit conversion):

* ``+Z`` is up, ``+X`` is the user's left as seen in the mirror image (screen right).
* The mirror camera looks along ``-Y``: it sits on the ``+Y`` side and sees the jewel's front,
  so a point with a larger ``y`` is *nearer* the camera. Depth along a view direction ``d`` is
  ``p . d`` (larger = farther).
* The range of viewing directions is the set ``d(yaw, pitch) = Rz(yaw) Rx(pitch) (0, -1, 0)``
  with ``|yaw| <= yaw_deg`` (the user turning about the vertical axis) and
  ``|pitch| <= pitch_deg`` (bending, small). Turning the user by ``+a`` in front of a fixed
  camera is the same as turning the view direction by ``-a`` around the jewel; the range is
  symmetric so the sign does not matter.

Geometry tests are conservative: a dependency that might exist for a direction in the range is
kept. Directions are sampled on a yaw/pitch grid, and every 2D test is padded by the most the
projection can move between samples (``alpha * (r_A + r_B + |c_A - c_B|)``, ``alpha`` the largest
angular distance from a direction in the range to its nearest sample), so nothing is missed
between samples.
"""

from __future__ import annotations

import functools
import heapq
import itertools
import math
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import JewelError, require_range

ROLES = ("stone", "metal", "other")
MATERIAL_KINDS = ("gem", "metal", "diffuse")
SHADINGS = ("opaque", "reflective", "refractive")
"""What a part needs: ``opaque`` = no environment (diffuse), ``reflective`` = environment map,
``refractive`` = environment map + what lies behind it (video through the cube map's ``y-`` face,
and the colour outputs of the parts behind it)."""
CYCLE_RULES = ("merge", "impostor")
CUBE_FACES = ("x+", "x-", "y+", "y-", "z+", "z-")
REFLECTION_FACES = ("x+", "x-", "y+", "z+", "z-")
"""Faces used for specular reflection (paper: x+, x-, y+; we keep floor and ceiling for tilted
facets)."""
TRANSMISSION_FACES = ("y-",)
"""The face behind the jewel, the live video: used for transparency (paper, section 3.1)."""


# --------------------------------------------------------------------------------------------
# Input data
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """What the decomposition needs to know of a part's material (the rest is in the glTF)."""

    kind: str
    """``gem``, ``metal`` or ``diffuse``."""
    ior: float = 1.5
    transmission: float = 0.0
    """0 = opaque, 1 = fully transmissive (KHR_materials_transmission)."""
    abbe: float | None = None
    """Abbe number V_d (dispersion), or None."""
    dispersion_bg: float | None = None
    """B-G (n_G - n_B) dispersion, or None."""
    metallic: float = 0.0
    roughness: float = 0.0
    base_colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    name: str = ""

    @property
    def dispersive(self) -> bool:
        return (self.abbe is not None and self.abbe > 0) or bool(self.dispersion_bg)


@dataclass
class Geometry:
    """World-space summary of a part: a point set (its convex hull vertices or any (n, 3) set
    whose hull covers the part) in millimetres, and its axis-aligned bounds."""

    points: np.ndarray
    bounds: np.ndarray | None = None
    """(2, 3) minimum and maximum corner; computed from ``points`` when None."""
    convex: bool = False
    """True if the part fills its convex hull (a stone, a plate, a bead): then its silhouette
    is the hull's and it hides the edges of parts seen over it. Leave False for open shapes
    (bands, hoops, prongs): no such containment is assumed (conservative)."""

    outer: np.ndarray | None = None
    """Optional (m, 3) points with few vertices whose hull *contains* the part (see
    :func:`outer_points`): the 8-DOP extents and depth intervals are computed from them (fewer
    points, conservatively larger); ``points`` stay exact for the silhouette containment test."""

    frame: tuple[np.ndarray, np.ndarray, np.ndarray, int] | None = None
    """Optional ``(local, rotations, shifts, k)`` of instance ``k`` of a shared mesh: ``outer``
    (or ``points`` where ``outer`` is None) is ``local @ rotations[k].T + shifts[k]``, the
    three arrays the very same for every instance ((m, 3), (K, 3, 3), (K, 3);
    :func:`scene_from_built` sets them). Lets :class:`_Projected` project ``local`` once per
    distinct rotation (a pave band's 1034 stones have 188) instead of once per instance.
    Whoever changes ``outer`` or ``points`` of such a geometry clears it."""

    def __post_init__(self):
        self.points = _rows3(self.points)
        if self.outer is not None:
            self.outer = _rows3(self.outer)
        if self.bounds is None:
            if len(self.points):
                self.bounds = np.stack([self.points.min(axis=0), self.points.max(axis=0)])
            else:
                self.bounds = np.zeros((2, 3))
        b = self.bounds
        if not (type(b) is np.ndarray and b.dtype == np.float64 and b.shape == (2, 3)):
            self.bounds = np.asarray(b, dtype=np.float64).reshape(2, 3)


def _geometry_of_rows(points: np.ndarray, bounds: np.ndarray, convex: bool,
                      outer: np.ndarray | None, frame=None) -> Geometry:
    """A :class:`Geometry` of arrays already in its form (C-contiguous float64 (n, 3) rows and
    (2, 3) bounds, as :func:`scene_from_built` cuts them for every instance at once): what
    ``__post_init__`` would leave as it is, without checking it again per instance (a
    1000-stone pave: 2 ms)."""
    g = object.__new__(Geometry)
    g.points, g.bounds, g.convex, g.outer, g.frame = points, bounds, convex, outer, frame
    return g


def _rows3(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 (n, 3) array; ``a`` itself when it already is one
    (:func:`scene_from_built` hands every instance such rows: no conversion per instance)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.shape[1] == 3 \
            and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 3)


@dataclass
class Part:
    id: str
    """Stable id, e.g. ``brooch/crystal``; also the glTF node name."""
    jewel: str
    role: str
    material: Material
    geometry: Geometry
    casts_shadow: bool = True
    visible: bool = True
    instance_of: str | None = None
    """Parts with the same ``instance_of`` are identical instances of one mesh with one
    material (a pave's stones, named after the instanced part): see :func:`decompose`."""


@dataclass(frozen=True)
class ViewRange:
    """Cone of mirror viewing directions around the view axis ``-Y`` (see module doc)."""

    yaw_deg: float = 45.0
    pitch_deg: float = 10.0
    step_deg: float = 10.0
    """Largest spacing of sampled directions; tests are padded for what lies between."""


@dataclass(frozen=True)
class Environment:
    """The cube map of Fig. 3, centred on the mirror."""

    live: tuple[tuple[str, float], ...] = (("y-", 1.0), ("y+", 0.5))
    """Faces that receive the mirrored live video, with the fraction of the face it covers:
    1 = the whole face (no fixed shot needed), 0 < f < 1 = a fixed shot composed with the video
    on that fraction. Other faces are fixed, precomputed shots (floor, ceiling, sides)."""
    face_size: int = 256
    format: str = "RGBA8"
    shots: str = "env/{face}.png"
    """Name pattern of the fixed shots."""

    def live_fraction(self, face: str) -> float:
        return dict(self.live).get(face, 0.0)


@dataclass(frozen=True)
class SceneOptions:
    view: ViewRange = field(default_factory=ViewRange)
    shadows: bool = True
    shadow_strength: float = 0.5
    shadow_offset: tuple[float, float] = (0.01, -0.02)
    """Shadow shift in screen fractions (x right, y up)."""
    shadow_scale: float = 1.05
    """Scale of the blurred mask about the jewel's anchor on screen."""
    blur_radius: float = 3.0
    """Mask blur radius in pixels (anti-aliasing and blending with the video)."""
    environment: Environment = field(default_factory=Environment)
    screen_size: tuple[int, int] = (1280, 720)
    """Size of the mirror video and of every screen-space target."""
    video_format: str = "RGB8"
    colour_format: str = "RGBA16F"
    mask_format: str = "R8"
    jewel_distance_mm: float = 30.0
    """Jewels whose bounds are farther apart than this never interact (paper: jewels are small
    and distant enough not to light each other)."""
    cycle_rule: str = "merge"
    """How mutual dependencies are resolved, see :func:`decompose`."""
    batch: bool | None = None
    """Draw consecutive units of one branch, shading and level (none reads another) in one
    pass with the depth buffer: fewer passes and targets for paves (see :func:`_order_units`).
    None (default): only when the final composition would read more than
    ``composite_samplers`` textures."""
    composite_samplers: int = 16
    """Texture units the final composition may bind (16: the minimum GL 3.3 / GLES 3.0 /
    WebGL 2 guarantee per fragment shader)."""


@dataclass
class Scene:
    parts: list[Part]
    options: SceneOptions = field(default_factory=SceneOptions)


# --------------------------------------------------------------------------------------------
# Output data
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LogEntry:
    """One decision of the export: a pruned pass or resource, a resolved cycle, a merge."""

    rule: str
    subjects: tuple[str, ...]
    detail: str


@dataclass
class Unit:
    """What one chain of passes renders: one part, or the parts of a merged cycle."""

    id: str
    parts: tuple[str, ...]
    branch: str
    shading: str
    dispersive: bool
    reads: tuple[str, ...]
    """Units whose colour output this unit reads in the current frame (they lie behind it)."""
    reads_previous: tuple[str, ...]
    """Units read from the previous frame (impostor rule)."""
    video_edge: bool
    """False if, for every direction, its silhouette lies inside another part's."""
    casts_shadow: bool
    depth: float
    """Mean depth along the view axis (``-y`` of the bounds' centre), for ordering."""
    level: int = 0
    """Longest chain of units it reads (0: reads none)."""
    depth_group: int | None = None
    """Units that occlude each other mutually (for some directions each is in front of the
    other) cannot be layered back to front: the colour passes of a group also write depth and
    the composition orders the group's layers per pixel. None: plain back-to-front layer."""


@dataclass
class Decomposition:
    units: list[Unit]
    """Topologically ordered (a unit after every unit it reads), back to front otherwise."""
    shading: dict[str, str]
    """Part id -> shading."""
    edges: tuple[list[str], np.ndarray, np.ndarray, np.ndarray]
    """(sorted part ids, src, dst, is_dependency): part dst lies behind part src for some
    direction (overlapping on screen); is_dependency where src must read dst's output."""
    branches: dict[str, tuple[str, ...]]
    """Branch id -> jewel ids; one branch per jewel unless jewels see each other."""
    log: list[LogEntry]
    options: SceneOptions
    directions: np.ndarray
    jewel_of: dict[str, str] = field(default_factory=dict)
    role_of: dict[str, str] = field(default_factory=dict)
    stats: dict[str, int] = field(default_factory=dict)
    """Sizes of the work: parts, directions, candidate pairs, behind relations."""

    @cached_property
    def behind(self) -> dict[str, tuple[str, ...]]:
        """Part id -> parts that lie behind it for some viewing direction (overlapping)."""
        ids, src, dst, _ = self.edges
        return _grouped(src, dst, ids)

    @cached_property
    def depends(self) -> dict[str, tuple[str, ...]]:
        """Part id -> parts whose output it must read (before cycle resolution)."""
        ids, src, dst, dep = self.edges
        return _grouped(src[dep], dst[dep], ids)


# --------------------------------------------------------------------------------------------
# Validation of the input
# --------------------------------------------------------------------------------------------
def _check_scene(scene: Scene) -> None:
    opts = scene.options
    require_range("options.view.yaw_deg", opts.view.yaw_deg, 0.0, 89.0, "degrees")
    require_range("options.view.pitch_deg", opts.view.pitch_deg, 0.0, 89.0, "degrees")
    require_range("options.view.step_deg", opts.view.step_deg, 0.5, 45.0, "degrees")
    require_range("options.shadow_strength", opts.shadow_strength, 0.0, 1.0)
    require_range("options.shadow_scale", opts.shadow_scale, 0.1, 10.0)
    require_range("options.blur_radius", opts.blur_radius, 0.0, 64.0, "pixels")
    require_range("options.jewel_distance_mm", opts.jewel_distance_mm, 0.0, 1e6, "mm")
    if opts.cycle_rule not in CYCLE_RULES:
        raise JewelError("options.cycle_rule", opts.cycle_rule, f"one of {CYCLE_RULES}")
    for face, fraction in opts.environment.live:
        if face not in CUBE_FACES:
            raise JewelError("options.environment.live", face, f"a cube face in {CUBE_FACES}")
        require_range(f"options.environment.live[{face}]", fraction, 0.0, 1.0)
    w, h = opts.screen_size
    if not (isinstance(w, int) and isinstance(h, int) and w > 0 and h > 0):
        raise JewelError("options.screen_size", opts.screen_size, "two positive integers")
    seen: set[str] = set()
    checked: dict[int, Material] = {}
    for i, part in enumerate(scene.parts):
        if not isinstance(part.id, str) or not part.id:
            raise JewelError(f"parts[{i}].id", part.id, "a non-empty string")
        if part.id in seen:
            raise JewelError(f"parts[{i}].id", part.id, "an id used by no other part")
        seen.add(part.id)
        if not isinstance(part.jewel, str) or not part.jewel:
            raise JewelError(f"parts[{i}].jewel", part.jewel, "a non-empty string")
        if part.role not in ROLES:
            raise JewelError(f"parts[{i}].role", part.role, f"one of {ROLES}")
        m = part.material
        if id(m) not in checked:  # instances share one material object: checked once
            if m.kind not in MATERIAL_KINDS:
                raise JewelError(f"parts[{i}].material.kind", m.kind, f"one of {MATERIAL_KINDS}")
            require_range(f"parts[{i}].material.ior", m.ior, 1.0, 4.0)
            require_range(f"parts[{i}].material.transmission", m.transmission, 0.0, 1.0)
            require_range(f"parts[{i}].material.metallic", m.metallic, 0.0, 1.0)
            require_range(f"parts[{i}].material.roughness", m.roughness, 0.0, 1.0)
            checked[id(m)] = m
        pts = part.geometry.points
        if pts.shape[0] == 0:
            raise JewelError(f"parts[{i}].geometry.points", pts.shape, "a non-empty finite (n, 3) set")


def _check_finite(scene: Scene, proj: _Projected | None) -> None:
    """Every point of every part of ``scene`` finite: the visible parts' checked at once on the
    projections' concatenation of them (``proj``, None when no part is visible), before
    anything is computed from them."""
    def finite(p: Part) -> bool:
        return bool(np.isfinite(p.geometry.points).all() and np.isfinite(p.geometry.bounds).all())

    if (proj is None or (np.isfinite(proj.points).all() and np.isfinite(proj.bounds).all())) \
            and all(finite(p) for p in scene.parts if not p.visible):
        return
    i = next(i for i, p in enumerate(scene.parts) if not finite(p))
    raise JewelError(f"parts[{i}].geometry.points", scene.parts[i].geometry.points.shape,
                     "a non-empty finite (n, 3) set")


def classify(material: Material) -> str:
    """What a part needs, from its material: see :data:`SHADINGS`."""
    if material.kind == "diffuse":
        return "opaque"
    if material.kind == "gem" and material.transmission > 0.0:
        return "refractive"
    return "reflective"  # metals, opaque polished stones


# --------------------------------------------------------------------------------------------
# Viewing directions
# --------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=16)
def view_directions(view: ViewRange) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Sampled directions ``d`` (k, 3), screen axes ``u`` (right) and ``v`` (up), and ``alpha``:
    the largest angle (radians, L1 over yaw and pitch, an upper bound of the frame's rotation)
    from any direction in the range to its nearest sample. Remembered per range (the arrays
    are read-only)."""

    def grid(half: float) -> tuple[np.ndarray, float]:
        if half <= 0:
            return np.zeros(1), 0.0
        n = int(math.ceil(2 * half / view.step_deg)) + 1
        n += 1 - n % 2  # odd: the view axis itself is a sample
        values = np.linspace(-half, half, n)
        return np.radians(values), math.radians(values[1] - values[0]) / 2

    yaws, gap_y = grid(view.yaw_deg)
    pitches, gap_p = grid(view.pitch_deg)
    psi, theta = (a.ravel() for a in np.meshgrid(yaws, pitches, indexing="ij"))
    d = np.stack([np.cos(theta) * np.sin(psi), -np.cos(theta) * np.cos(psi), -np.sin(theta)], 1)
    u = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], 1)
    v = np.cross(u, d)
    for a in (d, u, v):
        a.flags.writeable = False
    return d, u, v, gap_y + gap_p


# --------------------------------------------------------------------------------------------
# Geometry over the range of directions
# --------------------------------------------------------------------------------------------
_SQRT_HALF = math.sqrt(0.5)
_PROJECT_CHUNK = 1 << 16
"""Values (float64) of one block of projections in :class:`_Projected`: 512 KB."""


class _Projected:
    """Per part and per direction: a 2D 8-DOP (extents along u, v, u+v, u-v) and the depth
    interval along d; plus centres and radii."""

    def __init__(self, parts: list[Part], d, u, v):
        counts = np.array([len(p.geometry.points) for p in parts])
        self.offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.counts = counts
        self.points = np.concatenate([p.geometry.points for p in parts])  # exact: containment
        bounds = np.stack([p.geometry.bounds for p in parts])  # (n, 2, 3)
        self.bounds = bounds
        self.centre = bounds.mean(axis=1)
        # extents from the outer approximations where given (fewer points, larger)
        ext = [p.geometry.points if p.geometry.outer is None else p.geometry.outer for p in parts]
        ext_counts = np.array([len(e) for e in ext])
        ext_offsets = np.concatenate([[0], np.cumsum(ext_counts)[:-1]]).astype(np.int64)
        ext_points = np.concatenate(ext)
        owner = np.repeat(np.arange(len(parts)), ext_counts)
        rel = ext_points - self.centre[owner]
        self.radius = np.sqrt(np.maximum.reduceat(np.einsum("ij,ij->i", rel, rel), ext_offsets))
        k = len(d)
        n = len(parts)
        axes = np.stack([u, v, (u + v) * _SQRT_HALF, (u - v) * _SQRT_HALF, d], axis=1)  # k,5,3
        self.axes = axes
        self.lo = np.empty((n, 5, k), dtype=np.float32)  # axis-major: contiguous per axis
        self.hi = np.empty((n, 5, k), dtype=np.float32)
        cols = np.ascontiguousarray(axes.transpose(1, 0, 2).reshape(5 * k, 3).T)  # (3, 5k)
        # Instances of one mesh (Geometry.frame): p . a = local . (R^T a) + shift . a, the
        # local points projected once per distinct rotation.
        framed: dict[tuple[int, int], list[int]] = {}
        for i, p in enumerate(parts):
            f = p.geometry.frame
            if f is not None:
                framed.setdefault((id(f[0]), id(f[1])), []).append(i)
        loose = np.ones(n, dtype=bool)
        for members in framed.values():
            if len(members) > 1 and self._project_instances(parts, members, cols, k):
                loose[members] = False
        # All 5 k axes in one product, the parts grouped by point count (a pave's stones all
        # have the same): (parts, points, 5, k) reduced over the points, in chunks of about
        # _PROJECT_CHUNK values (a per-direction loop with reduceat cost 30 ms for 1000 stones).
        for c in np.unique(ext_counts[loose]):
            idx = np.flatnonzero((ext_counts == c) & loose)
            step = max(1, _PROJECT_CHUNK // (int(c) * 5 * k))
            for s in range(0, len(idx), step):
                sel = idx[s:s + step]
                rows = (ext_offsets[sel][:, None] + np.arange(c)).ravel()
                proj = (ext_points[rows] @ cols).reshape(len(sel), int(c), 5, k)
                self.lo[sel] = proj.min(axis=1)
                self.hi[sel] = proj.max(axis=1)

    def _project_instances(self, parts, members: list[int], cols: np.ndarray, k: int) -> bool:
        """Project instances of one mesh per distinct rotation; False (nothing done) when
        more than half of them have a rotation of their own (no gain)."""
        local, rotations, shifts, _ = parts[members[0]].geometry.frame
        ks = np.fromiter((parts[i].geometry.frame[3] for i in members), dtype=np.int64,
                         count=len(members))
        distinct, which = np.unique(rotations.reshape(-1, 9)[ks], axis=0, return_inverse=True)
        if 2 * len(distinct) > len(members):
            return False
        local_lo = np.empty((len(distinct), 5 * k))
        local_hi = np.empty((len(distinct), 5 * k))
        step = max(1, _PROJECT_CHUNK // (len(local) * 5 * k))
        for s in range(0, len(distinct), step):
            r = distinct[s:s + step].reshape(-1, 3, 3)
            proj = local @ (r.transpose(0, 2, 1) @ cols)  # (rotations, points, 5k)
            local_lo[s:s + step] = proj.min(axis=1)
            local_hi[s:s + step] = proj.max(axis=1)
        moved = shifts[ks] @ cols  # (m, 5k)
        which = which.reshape(-1)
        self.lo[members] = (local_lo[which] + moved).reshape(-1, 5, k)
        self.hi[members] = (local_hi[which] + moved).reshape(-1, 5, k)
        return True


def _candidate_pairs(proj: _Projected, members: np.ndarray, view: ViewRange,
                     group_of: np.ndarray | None = None, deferred: dict | None = None) -> np.ndarray:
    """(m, 2) pairs i < j among ``members`` that may overlap on screen for some direction.

    Continuous and conservative: projecting along ``d`` onto the plane ``y = 0`` (an oblique
    projection, which overlaps exactly when the orthographic one does) moves a point by
    ``y * (tan yaw, -tan pitch / cos yaw)``, so two boxes may overlap for some direction in the
    range iff ``|dx| <= Tx |dy| + wx_a + wx_b`` and ``|dz| <= Tz |dy| + wz_a + wz_b``, with
    ``w`` the half sizes of their oblique footprints. Small parts are found with a uniform 2D
    search (cKDTree, L-infinity) over scaled ``(x, z)``; the few big parts are tested against all.

    ``group_of`` (part -> instance group or -1, see :func:`_tested_pairs`): inside a group only
    the *neighbour* pairs are returned, and ``deferred[group]`` gets a function that returns
    the group's other candidate pairs, should they be needed.
    """
    from scipy.spatial import cKDTree

    if len(members) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    tx = math.tan(math.radians(view.yaw_deg))
    tz = math.tan(math.radians(view.pitch_deg)) / math.cos(math.radians(view.yaw_deg))
    half = (proj.bounds[:, 1] - proj.bounds[:, 0]) / 2
    wx = half[:, 0] + tx * half[:, 1] + 1e-9
    wz = half[:, 2] + tz * half[:, 1] + 1e-9
    size = np.maximum(wx, wz)[members]
    big = size > 4.0 * max(float(np.median(size)), 1e-9)
    small_idx, big_idx = members[~big], members[big]
    c = proj.centre
    depth_span = float(c[members, 1].max() - c[members, 1].min())
    n_total = len(proj.radius)

    def finish(keys) -> np.ndarray:
        keys = np.concatenate(keys) if keys else np.zeros(0, dtype=np.int64)  # unique
        a, b = keys // n_total, keys % n_total
        delta = c[b] - c[a]
        dy = np.abs(delta[:, 1])
        keep = (np.abs(delta[:, 0]) <= tx * dy + wx[a] + wx[b]) & \
               (np.abs(delta[:, 2]) <= tz * dy + wz[a] + wz[b])
        keys = np.sort(keys[keep])  # a canonical order, whatever the search returned
        return np.stack([keys // n_total, keys % n_total], axis=1)

    def key_of(a, b):
        return np.minimum(a, b) * n_total + np.maximum(a, b)

    keys = []
    if len(small_idx) > 1:
        hx = tx * depth_span + 2 * float(wx[small_idx].max())
        hz = tz * depth_span + 2 * float(wz[small_idx].max())
        scaled = np.stack([c[small_idx, 0] / hx, c[small_idx, 2] / hz], 1)
        labels = np.full(len(small_idx), -1) if group_of is None else group_of[small_idx]
        trees = {int(g): (cKDTree(scaled[labels == g]), small_idx[labels == g])
                 for g in np.unique(labels)}
        order = sorted(trees)
        for i, g in enumerate(order):
            tree_g, idx_g = trees[g]
            if g < 0:
                pairs = tree_g.query_pairs(1.0, p=np.inf, output_type="ndarray")
            else:  # neighbours only (3D distance), the rest on demand
                reach = NEIGHBOUR_FACTOR * 2 * float(proj.radius[idx_g].max())
                pairs = cKDTree(c[idx_g]).query_pairs(reach, output_type="ndarray")

                def rest(tree_g=tree_g, idx_g=idx_g):
                    found = tree_g.query_pairs(1.0, p=np.inf, output_type="ndarray")
                    if not len(found):
                        return np.zeros((0, 2), dtype=np.int64)
                    return finish([key_of(idx_g[found[:, 0]], idx_g[found[:, 1]])])
                if deferred is not None:
                    deferred[g] = rest
            if len(pairs):
                keys.append(key_of(idx_g[pairs[:, 0]], idx_g[pairs[:, 1]]))
            for h in order[i + 1:]:  # across groups (and the ungrouped)
                tree_h, idx_h = trees[h]
                hits = tree_g.query_ball_tree(tree_h, 1.0, p=np.inf)
                counts = np.fromiter(map(len, hits), dtype=np.int64, count=len(hits))
                if counts.sum():
                    other = idx_h[np.fromiter((j for hit in hits for j in hit), dtype=np.int64,
                                              count=int(counts.sum()))]
                    keys.append(key_of(np.repeat(idx_g, counts), other))
    is_big = np.zeros(n_total, dtype=bool)
    is_big[big_idx] = True
    for b in big_idx:  # few parts (the metal of a pave): test against all, each pair once
        others = members[(members != b) & (~is_big[members] | (members > b))]
        keys.append(np.minimum(others, b) * n_total + np.maximum(others, b))
    if not keys:
        return np.zeros((0, 2), dtype=np.int64)
    return finish(keys)


_CHUNK = 8192


def _separation(proj: _Projected, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A separating plane normal per pair (a on its n- side, b on its n+ side) and whether one
    was found: the world axes (bounds apart), else the centre axis (bounding spheres apart).
    For disjoint convex sets, a ray along d that meets both meets a first iff n . d > 0."""
    a, b = pairs[:, 0], pairs[:, 1]
    delta = proj.centre[b] - proj.centre[a]
    dist = np.linalg.norm(delta, axis=1)
    tol = 1e-7
    sep_n = np.zeros_like(delta)
    found = np.zeros(len(pairs), dtype=bool)
    ba, bb = proj.bounds[a], proj.bounds[b]
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = 1.0
        plus = ~found & (ba[:, 1, axis] <= bb[:, 0, axis] + tol)
        minus = ~found & ~plus & (bb[:, 1, axis] <= ba[:, 0, axis] + tol)
        sep_n[plus], found[plus] = e, True
        sep_n[minus], found[minus] = -e, True
    ok = ~found & (dist >= proj.radius[a] + proj.radius[b] - tol) & (dist > 1e-12)
    sep_n[ok] = delta[ok] / dist[ok, None]
    found |= ok
    return sep_n, found


def _order_pairs(proj: _Projected, pairs: np.ndarray, d: np.ndarray, alpha: float,
                 dirs: np.ndarray | None = None):
    """For each pair (a, b): whether b lies behind a (a in front, overlapping on screen) for
    some sampled direction, whether a lies behind b, and whether one may contain the other's
    silhouette for every direction (8-DOP test; confirmed on hulls by :func:`_contained`).
    Returns boolean arrays and the per-pair padding (worst over directions).

    ``dirs``: test only these of the sampled directions (indices into ``d``), with the same
    padding: the relations found are then a subset of those of the full test, and no
    containment is concluded (it must hold for every direction). See :func:`_tested_pairs`.

    Shortcut: a pair whose separating plane keeps the same side towards the camera for every
    direction (e.g. a stone in front of a stone on the far side of a band) has a fixed order,
    and where neither can contain the other (checked on the view axis) its broad-phase overlap
    (continuous, conservative) is kept without the per-direction test."""
    m = len(pairs)
    out_ba = np.zeros(m, dtype=bool)
    out_ab = np.zeros(m, dtype=bool)
    in_ab = np.zeros(m, dtype=bool)  # a inside b
    in_ba = np.zeros(m, dtype=bool)
    pad_out = np.zeros(m)
    if m == 0:
        return out_ba, out_ab, in_ab, in_ba, pad_out
    sep_n, found = _separation(proj, pairs)
    nd = sep_n @ d.T
    slack = math.sin(alpha) + 1e-9
    front = found & np.all(nd > slack, axis=1)
    back = found & np.all(nd < -slack, axis=1)
    j0 = int(np.argmax(d @ np.array([0.0, -1.0, 0.0])))
    a, b = pairs[:, 0], pairs[:, 1]
    wa = proj.hi[a, :4, j0] - proj.lo[a, :4, j0]
    wb = proj.hi[b, :4, j0] - proj.lo[b, :4, j0]
    nested = np.all(wa <= wb, axis=1) | np.all(wb <= wa, axis=1)
    fixed = (front | back) & ~nested
    out_ba[fixed], out_ab[fixed] = front[fixed], back[fixed]
    rest = np.flatnonzero(~fixed)
    if dirs is None:
        lo, hi, d_test = proj.lo, proj.hi, d
    else:
        lo, hi, d_test = proj.lo[:, :, dirs], proj.hi[:, :, dirs], d[dirs]
    for s in range(0, len(rest), _CHUNK):
        idx = rest[s:s + _CHUNK]
        r = _order_chunk(proj, pairs[idx], d_test, alpha, sep_n[idx], found[idx], lo, hi,
                         contain=dirs is None)
        out_ba[idx], out_ab[idx], in_ab[idx], in_ba[idx], pad_out[idx] = r
    return out_ba, out_ab, in_ab, in_ba, pad_out


def _order_chunk(proj: _Projected, pairs: np.ndarray, d: np.ndarray, alpha: float,
                 sep_n: np.ndarray, found: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 contain: bool = True):
    """:func:`_order_pairs` on pairs without a fixed order, per direction of ``d``, whose
    projections are ``lo`` and ``hi`` (:class:`_Projected`'s, or those directions' of them);
    no containment unless ``contain``."""
    a, b = pairs[:, 0], pairs[:, 1]
    delta = proj.centre[b] - proj.centre[a]
    dist = np.linalg.norm(delta, axis=1)
    # Between samples the screen offset of the centres moves by at most
    # alpha * (|delta . d| + alpha |delta|) + alpha^2 / 2 |delta|, each part's extents by alpha r.
    along = np.abs(delta @ d.T)  # (m, k)
    pad = (alpha * (proj.radius[a][:, None] + proj.radius[b][:, None] + along
                    + alpha * dist[:, None]) + 0.5 * alpha * alpha * dist[:, None]
           + 1e-6).astype(np.float32)
    lo_a, hi_a = lo[a, :4], hi[a, :4]  # (m, 4, k): the 2D 8-DOP
    lo_b, hi_b = lo[b, :4], hi[b, :4]
    overlap = np.ones(pad.shape, dtype=bool)
    for ax in range(4):
        overlap &= lo_a[:, ax] < hi_b[:, ax] + pad
        overlap &= lo_b[:, ax] < hi_a[:, ax] + pad
    nd = sep_n @ d.T  # (m, k)
    slack = math.sin(alpha) + 1e-9
    b_behind = nd > -slack
    a_behind = nd < slack
    rest = np.flatnonzero(~found)  # no separating plane: compare depth intervals
    if len(rest):
        da_lo, da_hi = lo[a[rest], 4], hi[a[rest], 4]
        db_lo, db_hi = lo[b[rest], 4], hi[b[rest], 4]
        b_behind[rest] = db_hi > da_lo - pad[rest]
        a_behind[rest] = da_hi > db_lo - pad[rest]
    # Containment is only possible where they overlap for every direction.
    a_in_b = overlap.all(axis=1) if contain else np.zeros(len(pairs), dtype=bool)
    b_in_a = a_in_b.copy()
    rows = np.flatnonzero(a_in_b)
    if len(rows):
        # necessary on the first direction: only the pairs that pass it are tested on all
        # (the same result; a pave's equal stones never pass, and skip the big test)
        p0 = pad[rows, 0][:, None]
        la, ha, lb, hb = lo_a[rows, :, 0], hi_a[rows, :, 0], lo_b[rows, :, 0], hi_b[rows, :, 0]
        a_in_b[rows] = np.all((la >= lb + p0) & (ha <= hb - p0), axis=1)
        b_in_a[rows] = np.all((lb >= la + p0) & (hb <= ha - p0), axis=1)
        for inside, lo_i, hi_i, lo_o, hi_o in ((a_in_b, lo_a, hi_a, lo_b, hi_b),
                                               (b_in_a, lo_b, hi_b, lo_a, hi_a)):
            sel = np.flatnonzero(inside)
            if len(sel):
                p = pad[sel][:, None, :]
                inside[sel] = np.all((lo_i[sel] >= lo_o[sel] + p) & (hi_i[sel] <= hi_o[sel] - p),
                                     axis=(1, 2))
    return (np.any(overlap & b_behind, axis=1), np.any(overlap & a_behind, axis=1),
            a_in_b, b_in_a, pad.max(axis=1).astype(np.float64))


def _contained(proj: _Projected, inner: int, outer: int, pad: float) -> bool:
    """True if part ``inner``'s silhouette lies inside convex part ``outer``'s for every
    sampled direction, with margin ``pad``. The outer hulls are cached per direction."""
    pts_in = proj.points[proj.offsets[inner]:proj.offsets[inner] + proj.counts[inner]]
    for j in range(proj.axes.shape[0]):
        eq = _hull_2d(proj, outer, j)
        if eq is None:
            return False
        basis = proj.axes[j, :2].T  # (3, 2)
        if np.any((pts_in @ basis) @ eq[:, :2].T + eq[:, 2] > -pad):  # n . x + c <= 0 inside
            return False
    return True


def _hull_2d(proj: _Projected, part: int, j: int) -> np.ndarray | None:
    from scipy.spatial import ConvexHull, QhullError

    cache = proj.__dict__.setdefault("hulls", {})
    key = (part, j)
    if key not in cache:
        pts = proj.points[proj.offsets[part]:proj.offsets[part] + proj.counts[part]]
        try:
            cache[key] = ConvexHull(pts @ proj.axes[j, :2].T).equations
        except (QhullError, ValueError):
            cache[key] = None
    return cache[key]


NEIGHBOUR_FACTOR = 1.5
"""Pairs of instances whose centres are closer than this times the sum of their radii are
*neighbours* (tested first, see :func:`_tested_pairs`)."""


def _instance_groups(parts: list[Part], refr: np.ndarray, cycle_rule: str) -> np.ndarray:
    """Part -> index of its group of identical refractive instances, or -1 (merge rule only)."""
    group_of = np.full(len(parts), -1, dtype=np.int64)
    if cycle_rule != "merge":
        return group_of
    sizes: dict[str, int] = {}
    for i, p in enumerate(parts):
        if refr[i] and p.instance_of:
            sizes[p.instance_of] = sizes.get(p.instance_of, 0) + 1
    gid = {g: k for k, g in enumerate(sorted(g for g, m in sizes.items() if m > 1))}
    for i, p in enumerate(parts):
        if refr[i] and p.instance_of in gid:
            group_of[i] = gid[p.instance_of]
    return group_of


def _tested_pairs(proj: _Projected, parts: list[Part], pairs: np.ndarray, d: np.ndarray,
                  alpha: float, refr: np.ndarray, group_of: np.ndarray, deferred: dict, log: list):
    """The narrow phase (:func:`_order_pairs`) on the candidate pairs, with one shortcut for
    identical instances (:attr:`Part.instance_of`: a pave's stones) under the ``merge`` rule.

    Inside such a group only *neighbour* pairs (:data:`NEIGHBOUR_FACTOR`) come from the broad
    phase (:func:`_candidate_pairs`), and they are first tested on a few of the sampled
    directions only (:func:`_coarse_directions`): what that finds is a subset of what all of
    them would. If those dependencies already join every stone of the group into one strongly
    connected component, the group is one merged unit whatever the full test and the other
    pairs inside it would add (a dependency between two parts of one component changes neither
    the component nor what it reads from outside): they are neither searched nor tested, and
    this is logged. What the full test of such a pair could still have shown is that one
    stone's silhouette lies inside the other's for every direction (no edge against the video,
    so no mask blur): skipping it only keeps a blur that might have been left out
    (conservative), and two stones of one size that are neighbours or not practically never
    qualify. Otherwise the group's neighbour pairs are tested on every direction, and its other
    candidate pairs are searched and tested too.
    Pairs with a part outside the group are always tested on every direction. Returns the
    tested pairs and :func:`_order_pairs`' arrays for them (canonical order)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(parts)
    if not deferred:
        return pairs, _order_pairs(proj, pairs, d, alpha)
    a, b = pairs[:, 0], pairs[:, 1]
    inner = (group_of[a] >= 0) & (group_of[a] == group_of[b])
    result = (*(np.zeros(len(pairs), dtype=bool) for _ in range(4)), np.zeros(len(pairs)))
    for mask, dirs in ((~inner, None), (inner, _coarse_directions(d))):
        idx = np.flatnonzero(mask)
        for x, y in zip(result, _order_pairs(proj, pairs[idx], d, alpha, dirs)):
            x[idx] = y
    src = np.concatenate([a[result[0]], b[result[1]]])
    dst = np.concatenate([b[result[0]], a[result[1]]])
    dep = refr[src]
    graph = coo_matrix((np.ones(int(dep.sum())), (src[dep], dst[dep])), shape=(n, n)).tocsr()
    _, comp = connected_components(graph, directed=True, connection="strong")
    extra = []
    redo = np.zeros(len(pairs), dtype=bool)
    for g in sorted(deferred):
        members = np.flatnonzero(group_of == g)
        if len(np.unique(comp[members])) == 1:
            log.append(LogEntry("instances_one_cycle", (parts[members[0]].instance_of,),
                                f"{len(members)} identical instances seen through each other "
                                "already among neighbours: one merged unit, the other pairs "
                                "inside it neither searched nor tested"))
            continue
        redo |= inner & (group_of[a] == g)
        more = deferred[g]()
        if len(more):
            more = more[~np.isin(more[:, 0] * n + more[:, 1], a * n + b)]
        if len(more):
            extra.append(more)
    idx = np.flatnonzero(redo)
    if len(idx):
        for x, y in zip(result, _order_pairs(proj, pairs[idx], d, alpha)):
            x[idx] = y
    if not extra:
        return pairs, result
    more = np.concatenate(extra)
    r2 = _order_pairs(proj, more, d, alpha)
    allp = np.concatenate([pairs, more])
    order = np.lexsort((allp[:, 1], allp[:, 0]))
    return allp[order], tuple(np.concatenate([x, y])[order] for x, y in zip(result, r2))


def _coarse_directions(d: np.ndarray) -> np.ndarray:
    """Indices of the sampled directions at the smallest, middle and largest yaw (every pitch
    of each): the corners and edges of the range, where neighbours overlap most."""
    yaw = np.round(np.degrees(np.arctan2(d[:, 0], -d[:, 1])), 6)
    levels = np.unique(yaw)
    keep = levels[[0, len(levels) // 2, len(levels) - 1]]
    return np.flatnonzero(np.isin(yaw, keep))


def outer_points(points: np.ndarray, count: int = 32) -> np.ndarray | None:
    """At most ``count`` points whose convex hull contains ``points``' (a subset by farthest
    point sampling, scaled about its centroid just enough), or None when ``points`` has no more
    than ``count`` points or is degenerate: a cheaper, slightly larger stand-in for the 8-DOP
    extents of a many-faceted stone (:attr:`Geometry.outer`)."""
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= count:
        return None
    c = points.mean(axis=0)
    chosen = [int(np.argmax(np.linalg.norm(points - c, axis=1)))]
    gap = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < count:
        k = int(np.argmax(gap))
        chosen.append(k)
        gap = np.minimum(gap, np.linalg.norm(points - points[k], axis=1))
    subset = points[np.sort(chosen)]
    try:
        eq = ConvexHull(subset).equations  # n . x + offset <= 0 inside
    except (QhullError, ValueError):
        return None
    centre = subset.mean(axis=0)
    depth = -(eq[:, :3] @ centre + eq[:, 3])  # distance of the facets from the centre
    if np.any(depth <= 1e-12):
        return None
    ratio = ((points - centre) @ eq[:, :3].T) / depth
    scale = max(1.0, float(ratio.max())) * (1.0 + 1e-9)
    return centre + scale * (subset - centre)


# --------------------------------------------------------------------------------------------
# Decomposition
# --------------------------------------------------------------------------------------------
def decompose(scene: Scene) -> Decomposition:
    """Classify the parts, find who must read whom over the range of directions, resolve
    mutual dependencies, group into branches.

    * ``A`` depends on ``B`` if ``A`` transmits light (refractive) and, for some direction in
      the range, ``B`` overlaps ``A`` on screen and lies behind it. Opaque and reflective parts
      read no other part (their look depends on the cube map only).
    * Mutual dependencies (strongly connected components of that relation, which needs two
      transmissive parts each seen through the other) would need ray tracing. Rule ``merge``
      (default): the parts of a component are drawn in one pass with the depth buffer, each
      refracting only what lies behind the whole component. Rule ``impostor``: inside a
      component, a part reads the parts farther along the view axis in the current frame and
      the nearer ones from the previous frame's output (one frame late). Logged per component.
    * Identical instances (:attr:`Part.instance_of`, a pave's stones) under the ``merge`` rule
      are searched among neighbours first: when those already join them into one cycle, the
      other pairs inside the group are skipped (see :func:`_tested_pairs`); the work then grows
      linearly with the number of stones.
    * Jewels whose bounds are farther apart than ``jewel_distance_mm`` are never tested
      against each other. Each jewel is its own branch; jewels that depend on each other
      (close, overlapping, one seen through the other) share a branch, which is logged.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    _check_scene(scene)
    opts = scene.options
    log: list[LogEntry] = []
    hidden = sorted(p.id for p in scene.parts if not p.visible)
    if hidden:
        log.append(LogEntry("invisible", tuple(hidden), "not visible: no pass draws it"))
    parts = sorted((p for p in scene.parts if p.visible), key=lambda p: p.id)
    d, u, v, alpha = view_directions(opts.view)
    n = len(parts)
    ids = [p.id for p in parts]
    shading = {p.id: classify(p.material) for p in parts}
    jewel_of = {p.id: p.jewel for p in parts}
    role_of = {p.id: p.role for p in parts}
    if n == 0:
        _check_finite(scene, None)
        empty = np.zeros(0, dtype=np.int64)
        return Decomposition([], shading, ([], empty, empty, empty.astype(bool)), {}, log, opts, d,
                             jewel_of, role_of)
    proj = _Projected(parts, d, u, v)
    _check_finite(scene, proj)

    # Interaction clusters: jewels whose bounds are within the distance threshold.
    jewels = sorted({p.jewel for p in parts})
    jindex = {j: i for i, j in enumerate(jewels)}
    part_jewel = np.array([jindex[p.jewel] for p in parts])
    jb = np.stack([np.stack([proj.bounds[part_jewel == i, 0].min(0),
                             proj.bounds[part_jewel == i, 1].max(0)]) for i in range(len(jewels))])
    gap = np.maximum(0.0, np.maximum(jb[None, :, 0] - jb[:, None, 1], jb[:, None, 0] - jb[None, :, 1]))
    near = np.linalg.norm(gap, axis=2) <= opts.jewel_distance_mm
    n_cl, cluster_of_jewel = _components(near)
    far_pairs = [(jewels[i], jewels[k]) for i in range(len(jewels))
                 for k in range(i + 1, len(jewels)) if cluster_of_jewel[i] != cluster_of_jewel[k]]
    if far_pairs and len(far_pairs) <= 64:
        for ja, jk in far_pairs:
            log.append(LogEntry("distant_jewels", (ja, jk),
                                f"farther apart than {opts.jewel_distance_mm:g} mm: not tested"))
    elif far_pairs:
        log.append(LogEntry("distant_jewels", tuple(jewels),
                            f"{len(far_pairs)} jewel pairs farther apart than "
                            f"{opts.jewel_distance_mm:g} mm: not tested"))

    refr = np.array([shading[i] == "refractive" for i in ids])
    group_of = _instance_groups(parts, refr, opts.cycle_rule)
    deferred: dict = {}
    pair_list = []
    for c in range(n_cl):
        members = np.flatnonzero(cluster_of_jewel[part_jewel] == c)
        pair_list.append(_candidate_pairs(proj, members, opts.view, group_of, deferred))
    pairs = np.concatenate(pair_list) if pair_list else np.zeros((0, 2), dtype=np.int64)
    pairs, (b_behind_a, a_behind_b, a_in_b, b_in_a, pad) = _tested_pairs(
        proj, parts, pairs, d, alpha, refr, group_of, deferred, log)
    src = np.concatenate([pairs[b_behind_a, 0], pairs[a_behind_b, 1]])
    dst = np.concatenate([pairs[b_behind_a, 1], pairs[a_behind_b, 0]])
    dep_mask = refr[src]
    dsrc, ddst = src[dep_mask], dst[dep_mask]

    # Edge against the video: inside a convex part's silhouette for every direction?
    video_edge = np.ones(n, dtype=bool)
    convex = np.array([p.geometry.convex for p in parts])
    for mask, inner_col, outer_col in ((a_in_b, 0, 1), (b_in_a, 1, 0)):
        sel = np.flatnonzero(mask & convex[pairs[:, outer_col]])
        for m in sel.tolist():
            inner, outer = int(pairs[m, inner_col]), int(pairs[m, outer_col])
            if video_edge[inner] and _contained(proj, inner, outer, float(pad[m])):
                video_edge[inner] = False
    inside = [ids[i] for i in np.flatnonzero(~video_edge)]
    if inside:
        log.append(LogEntry("inside_silhouette", tuple(inside),
                            "silhouette inside a convex part's for every direction: "
                            "no edge against the video"))

    # Mutual dependencies.
    graph = coo_matrix((np.ones(len(dsrc)), (dsrc, ddst)), shape=(n, n)).tocsr()
    _, comp = connected_components(graph, directed=True, connection="strong")
    comp_members: dict[int, list[int]] = {}
    for i, c in enumerate(comp.tolist()):
        comp_members.setdefault(c, []).append(i)
    depth = -proj.centre[:, 1]  # along the view axis -Y: larger = farther
    cycles = sorted((sorted(m) for m in comp_members.values() if len(m) > 1), key=lambda m: m[0])
    unit_of = np.arange(n)
    cut = np.zeros(len(dsrc), dtype=bool)
    rank_of = np.empty(n, dtype=np.int64)  # farther first, then by id (ids are sorted)
    rank_of[np.lexsort((np.arange(n), -depth))] = np.arange(n)
    for members in cycles:
        names = tuple(ids[i] for i in members)
        if opts.cycle_rule == "merge":
            unit_of[members] = members[0]
            log.append(LogEntry("cycle_merge", names,
                                f"{len(members)} parts seen through each other: drawn in one pass "
                                "with the depth buffer, refracting only what lies behind them all"))
        else:
            here = (comp[dsrc] == comp[members[0]]) & (comp[ddst] == comp[members[0]]) \
                & (rank_of[ddst] > rank_of[dsrc])
            cut |= here
            cuts = sorted((ids[s], ids[t]) for s, t in zip(dsrc[here].tolist(), ddst[here].tolist()))
            shown = ", ".join(f"{s}<-{t}" for s, t in cuts[:32]) + (", ..." if len(cuts) > 32 else "")
            log.append(LogEntry("cycle_impostor", names,
                                f"{len(cuts)} dependencies read from the previous frame "
                                f"(reader<-nearer part): {shown}"))

    # Units.
    order_idx = np.argsort(unit_of, kind="stable")
    bounds_idx = np.flatnonzero(np.diff(unit_of[order_idx])) + 1
    groups = (sorted(int(i) for i in g) for g in np.split(order_idx, bounds_idx))
    members_of = {m[0]: m for m in groups}  # keyed by the unit's representative part
    rank = {"opaque": 0, "reflective": 1, "refractive": 2}
    name_of = {}
    for uidx, mem in members_of.items():
        name_of[uidx] = ids[mem[0]] if len(mem) == 1 else f"merged:{ids[mem[0]]}:{len(mem)}"
    reads: dict[int, set[int]] = {uidx: set() for uidx in members_of}
    reads_prev: dict[int, set[int]] = {uidx: set() for uidx in members_of}
    us_all, ut_all = unit_of[dsrc], unit_of[ddst]
    for is_cut, target in ((False, reads), (True, reads_prev)):
        sel = (cut == is_cut) & (us_all != ut_all)
        for us, ut in _unique_pairs(us_all[sel], ut_all[sel], n).tolist():
            target[us].add(ut)
    # Branches: one per jewel, joined where a dependency crosses jewels.
    ju, jv = part_jewel[dsrc], part_jewel[ddst]
    _, jbranch = _components(coo_matrix((np.ones(len(ju)), (ju, jv)), shape=(len(jewels),) * 2))
    branch_jewels: dict[int, list[str]] = {}
    for i, b in enumerate(jbranch.tolist()):
        branch_jewels.setdefault(b, []).append(jewels[i])
    branch_name = {}
    branches: dict[str, tuple[str, ...]] = {}
    for b, js in branch_jewels.items():
        name = "+".join(js)
        branch_name[b] = name
        branches[name] = tuple(js)
        if len(js) > 1:
            log.append(LogEntry("jewels_interact", tuple(js),
                                "close and seen through each other: one branch"))
    # (a merged unit never spans branches: its parts depend on each other)

    units_by_idx = {}
    for uidx, mem in members_of.items():
        sh = max((shading[ids[i]] for i in mem), key=rank.__getitem__)
        units_by_idx[uidx] = Unit(
            id=name_of[uidx],
            parts=tuple(ids[i] for i in mem),
            branch=branch_name[int(jbranch[part_jewel[mem[0]]])],
            shading=sh,
            dispersive=any(parts[i].material.dispersive for i in mem if shading[ids[i]] == "refractive"),
            reads=(),
            reads_previous=(),
            video_edge=bool(video_edge[mem].any()),
            casts_shadow=any(parts[i].casts_shadow for i in mem),
            depth=float(depth[mem].mean()),
        )
    trial: list[LogEntry] = []
    units = _order_units(units_by_idx, reads, reads_prev, name_of, unit_of, src, dst,
                         bool(opts.batch), trial)
    samplers = 1 + 2 * len(units)  # video + colour and blurred mask per layer (upper bound)
    if opts.batch is None and samplers > opts.composite_samplers:
        trial = []
        units = _order_units(units_by_idx, reads, reads_prev, name_of, unit_of, src, dst, True, trial)
        log.append(LogEntry("sampler_budget", (), f"up to {samplers} textures for the composition "
                            f"(budget {opts.composite_samplers}): units batched"))
    log.extend(trial)
    samplers = 1 + 2 * len(units)
    if samplers > opts.composite_samplers:
        log.append(LogEntry("sampler_budget_exceeded", (), f"the composition may read up to "
                            f"{samplers} textures (budget {opts.composite_samplers}): the runtime "
                            "must compose in several passes"))
    return Decomposition(
        units=units,
        shading=shading,
        edges=(ids, src, dst, dep_mask),
        branches=dict(sorted(branches.items())),
        log=log,
        options=opts,
        directions=d,
        jewel_of=jewel_of,
        role_of=role_of,
        stats={"parts": n, "directions": len(d), "candidate_pairs": len(pairs),
               "behind_relations": int(len(src)), "dependencies": int(len(dsrc)),
               "units": len(units)},
    )


def _components(graph) -> tuple[int, np.ndarray]:
    """Connected components of an undirected graph on jewels (scipy's; one jewel, the usual
    export, is its own: scipy spends 0.2 ms checking a 1x1 graph)."""
    from scipy.sparse.csgraph import connected_components

    if graph.shape[0] == 1:
        return 1, np.zeros(1, dtype=np.int32)
    return connected_components(graph, directed=False)


def _unique_pairs(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Sorted unique rows of (a, b), entries in [0, n)."""
    keys = np.unique(a.astype(np.int64) * n + b)
    return np.stack([keys // n, keys % n], 1)


def _grouped(src: np.ndarray, dst: np.ndarray, ids: list[str]) -> dict[str, tuple[str, ...]]:
    """{ids[s]: sorted ids[t] for each edge s -> t} (ids are sorted, so index order is id order)."""
    order = np.lexsort((dst, src))
    s_sorted, t_sorted = src[order], dst[order]
    cuts = np.searchsorted(s_sorted, np.arange(len(ids) + 1))
    t_list = t_sorted.tolist()
    return {ids[i]: tuple(ids[t] for t in t_list[cuts[i]:cuts[i + 1]]) for i in range(len(ids))}


def _order_units(units_by_idx, reads, reads_prev, name_of, unit_of, src, dst, batch, log):
    """Order the units for rendering and composition, find mutual occlusions, batch.

    Constraints: a unit comes after every unit it reads; a unit comes after every unit that
    lies behind it (composition back to front), except inside a group of units occluding each
    other mutually (strongly connected under "behind"), which get a ``depth_group`` and are
    ordered per pixel by the composition. Ties: farther first, then by id (with ``batch``:
    lower level first, so that units that can share a pass are consecutive).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    keys = sorted(units_by_idx)
    pos = {u: i for i, u in enumerate(keys)}
    m = len(keys)
    pos_arr = np.full(len(unit_of), -1, dtype=np.int64)
    pos_arr[keys] = np.arange(m)
    us, ut = pos_arr[unit_of[src]], pos_arr[unit_of[dst]]  # ut lies behind us
    diff = us != ut
    occ = _unique_pairs(ut[diff], us[diff], m)
    dep = np.array([(pos[r], pos[u]) for u, rs in reads.items() for r in rs],
                   dtype=np.int64).reshape(-1, 2)
    both = np.concatenate([occ, dep])
    graph = coo_matrix((np.ones(len(both)), (both[:, 0], both[:, 1])), shape=(m, m)).tocsr()
    _, scc = connected_components(graph, directed=True, connection="strong")
    sizes = np.bincount(scc, minlength=m)
    keep = scc[occ[:, 0]] != scc[occ[:, 1]] if len(occ) else np.zeros(0, dtype=bool)
    edges = np.concatenate([occ[keep], dep])
    # levels (longest read chain), peeling the read graph layer by layer (vectorised Kahn)
    lv = np.zeros(m, dtype=np.int64)
    dep_in = np.bincount(dep[:, 1], minlength=m) if len(dep) else np.zeros(m, dtype=np.int64)
    dep_start, dep_target = _adjacency(dep, m)  # dep holds no duplicates (from sets)
    frontier = np.flatnonzero(dep_in == 0)
    remaining = dep_in.copy()
    depth_now = 0
    while len(frontier):
        lv[frontier] = depth_now
        lens = dep_start[frontier + 1] - dep_start[frontier]
        hit = dep_target[np.repeat(dep_start[frontier] - (np.cumsum(lens) - lens), lens)
                         + np.arange(int(lens.sum()))]
        np.subtract.at(remaining, hit, 1)
        frontier = np.unique(hit[remaining[hit] == 0])
        depth_now += 1
    level = {u: int(lv[i]) for i, u in enumerate(keys)}
    starts, targets = _adjacency(edges, m)
    starts, targets = starts.tolist(), targets.tolist()
    after = {i: targets[starts[i]:starts[i + 1]] for i in range(m)}
    indeg = np.bincount(edges[:, 1], minlength=m).tolist() if len(edges) else [0] * m

    def key(i):
        u = units_by_idx[keys[i]]
        return ((level[keys[i]],) if batch else ()) + (-u.depth, u.id, i)

    heap = [key(i) for i in range(m) if indeg[i] == 0]
    heapq.heapify(heap)
    ordered = []
    while heap:
        i = heapq.heappop(heap)[-1]
        ordered.append(i)
        for y in after[i]:
            indeg[y] -= 1
            if indeg[y] == 0:
                heapq.heappush(heap, key(y))
    if len(ordered) != m:  # pragma: no cover - constraints are acyclic by construction
        raise AssertionError("ordering constraints left a cycle")
    groups: dict[int, int] = {}
    units = []
    for i in ordered:
        u = units_by_idx[keys[i]]
        u.reads = tuple(sorted(name_of[r] for r in reads[keys[i]]))
        u.reads_previous = tuple(sorted(name_of[r] for r in reads_prev[keys[i]]))
        u.level = level[keys[i]]
        if sizes[scc[i]] > 1:
            u.depth_group = groups.setdefault(int(scc[i]), len(groups))
        units.append(u)
    for g in range(len(groups)):
        members = tuple(p for u in units if u.depth_group == g for p in u.parts)
        log.append(LogEntry("mutual_occlusion", members,
                            f"{len(members)} parts each in front of another for some direction: "
                            "their colour passes write depth, the composition orders them per "
                            f"pixel (depth group {g})"))
    if batch:
        units = _batch(units, log)
    return units


def _adjacency(edges: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Edges (e, 2) on nodes 0..m-1 as adjacency lists: node i's targets are
    ``targets[starts[i]:starts[i + 1]]``, in the order the edges were given."""
    order = np.argsort(edges[:, 0], kind="stable")
    return np.searchsorted(edges[order, 0], np.arange(m + 1)), edges[order, 1]


def _batch(units: list[Unit], log) -> list[Unit]:
    """Merge runs of consecutive units with the same branch, shading, dispersion, level and
    depth group: none reads another (same level), so one pass with the depth buffer draws them."""
    runs: list[list[Unit]] = []
    for u in units:
        last = runs[-1][-1] if runs else None
        if last is not None and (last.branch, last.shading, last.dispersive, last.level,
                                 last.depth_group) == (u.branch, u.shading, u.dispersive,
                                                       u.level, u.depth_group):
            runs[-1].append(u)
        else:
            runs.append([u])
    new_id = {}
    for run in runs:
        name = run[0].id if len(run) == 1 else f"batch:{run[0].id}:{len(run)}"
        for u in run:
            new_id[u.id] = name
    out = []
    for run in runs:
        if len(run) == 1:
            u = run[0]
            u.reads = tuple(sorted({new_id[r] for r in u.reads}))
            u.reads_previous = tuple(sorted({new_id[r] for r in u.reads_previous}))
            out.append(u)
            continue
        parts = tuple(p for u in run for p in u.parts)
        out.append(Unit(
            id=new_id[run[0].id], parts=parts, branch=run[0].branch, shading=run[0].shading,
            dispersive=run[0].dispersive,
            reads=tuple(sorted({new_id[r] for u in run for r in u.reads})),
            reads_previous=tuple(sorted({new_id[r] for u in run for r in u.reads_previous})),
            video_edge=any(u.video_edge for u in run), casts_shadow=any(u.casts_shadow for u in run),
            depth=float(np.mean([u.depth for u in run])), level=run[0].level,
            depth_group=run[0].depth_group))
        log.append(LogEntry("batched", tuple(u.id for u in run),
                            f"{len(run)} units of one level and shading drawn in one pass"))
    return out


# --------------------------------------------------------------------------------------------
# From built jewels (the authoring side) to a scene
# --------------------------------------------------------------------------------------------
def hull_points(points: np.ndarray) -> np.ndarray:
    """The vertices of the convex hull of ``points`` (all of them if degenerate): the only
    points the geometry tests need."""
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= 8:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return points


_HULLS: OrderedDict = OrderedDict()
_HULLS_KEPT = 256


def _hull_of_mesh(mesh) -> tuple[np.ndarray, np.ndarray | None]:
    """(:func:`hull_points`, :func:`outer_points`) of ``mesh.vertices``, remembered for the
    very same vertex array (the build cache hands the same mesh to every export of an
    unchanged part; a rebuilt part has a new array), the last :data:`_HULLS_KEPT` meshes."""
    vertices = mesh.vertices
    key = id(vertices)
    hit = _HULLS.get(key)
    if hit is not None and hit[0] is vertices:
        _HULLS.move_to_end(key)
        return hit[1], hit[2]
    hull = hull_points(vertices)
    outer = outer_points(hull)
    if isinstance(vertices, np.ndarray):
        _HULLS[key] = (vertices, hull, outer)  # holds the array: its id is not reused
        while len(_HULLS) > _HULLS_KEPT:
            _HULLS.popitem(last=False)
    return hull, outer


def scene_from_built(jewels, material_of, options: SceneOptions | None = None,
                     to_mirror=None, node_id: str = "{jewel}/{part}",
                     instance_id: str = "{jewel}/{part}#{k:04d}") -> Scene:
    """A :class:`Scene` from built jewels (duck-typed on :class:`~.build.BuiltJewel`:
    ``config.name`` and ``parts``, each with ``id``, ``role``, ``material``, ``mesh.vertices``,
    ``instances`` and ``world_matrices()``).

    ``material_of(built_part) -> Material`` maps the catalogue onto what the decomposition needs.
    ``to_mirror`` is the 4x4 matrix from the jewel's frame to the mirror frame of this module
    (how the jewel is worn: e.g. a brooch modelled with its front towards +Z is turned by
    ``Rx(-90 deg)`` so that it faces the camera at +Y); identity if None. Instanced parts (a
    pave's stones) give one part per instance, named by ``instance_id``; the hull of the
    instanced mesh is computed once. Stones are convex; metal parts are not assumed convex.
    """
    to_mirror = np.eye(4) if to_mirror is None else np.asarray(to_mirror, dtype=np.float64)
    parts = []
    for jewel in (jewels if isinstance(jewels, (list, tuple)) else [jewels]):
        jid = jewel.config.name
        for bp in jewel.parts:
            hull, outer = _hull_of_mesh(bp.mesh)  # once per mesh, shared by its instances
            role = bp.role if bp.role in ROLES else "other"
            material = material_of(bp)
            mats = to_mirror[None] @ np.asarray(bp.world_matrices(), dtype=np.float64)
            single = getattr(bp, "instances", None) is None
            group = None if single else node_id.format(jewel=jid, part=bp.id)
            # every instance at once: (k, points, 3), and the bounds with them
            rot, shift = mats[:, :3, :3], mats[:, :3, 3, None]
            cols = rot @ hull.T + shift  # (k, 3, points): batched matmul, contiguous reductions
            bounds_all = np.stack([cols.min(axis=2), cols.max(axis=2)], axis=1)
            # contiguous once for all instances: each Geometry then takes its rows as they are
            # (a strided view per instance was copied by Geometry, 1000 small copies)
            pts_all = np.ascontiguousarray(cols.transpose(0, 2, 1))
            out_all = None if outer is None else \
                np.ascontiguousarray((rot @ outer.T + shift).transpose(0, 2, 1))
            convex = role == "stone"
            part_id = bp.id
            outs = itertools.repeat(None) if out_all is None else out_all
            local = hull if outer is None else outer
            rotations, shifts = np.ascontiguousarray(rot), np.ascontiguousarray(shift[:, :, 0])
            for k, (pts, bnd, out) in enumerate(zip(pts_all, bounds_all, outs)):
                pid = node_id.format(jewel=jid, part=part_id) if single else \
                    instance_id.format(jewel=jid, part=part_id, k=k)
                frame = None if single else (local, rotations, shifts, k)
                parts.append(Part(pid, jid, role, material,
                                  _geometry_of_rows(pts, bnd, convex, out, frame),
                                  instance_of=group))
    return Scene(parts, options or SceneOptions())


# --------------------------------------------------------------------------------------------
# Sample scenes (the paper's brooch, a pave band): used by tests, the benchmark and the docs
# --------------------------------------------------------------------------------------------
def round_stone_points(centre, diameter: float, axis=(0.0, 1.0, 0.0), segments: int = 16) -> np.ndarray:
    """Hull points of a round brilliant-like stone: girdle circle, table, culet. ``axis`` points
    from the culet to the table (the stone's front)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    r = diameter / 2
    t = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2
    girdle = r * ring
    table = 0.55 * r * ring[::2] + 0.16 * diameter * axis
    culet = -0.43 * diameter * axis[None, :]
    return np.asarray(centre, dtype=np.float64) + np.concatenate([girdle, table, culet])


def disc_points(centre, radius: float, thickness: float, segments: int = 24) -> np.ndarray:
    """A disc facing +Y, front face at ``centre``'s y, ``thickness`` behind it."""
    t = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(t), np.zeros_like(t), radius * np.sin(t)], 1)
    back = ring - np.array([0.0, thickness, 0.0])
    return np.asarray(centre, dtype=np.float64) + np.concatenate([ring, back])


GOLD = Material("metal", ior=1.5, metallic=1.0, roughness=0.15, base_colour=(1.0, 0.78, 0.34),
                name="gold_750_yellow")
CRYSTAL = Material("gem", ior=1.544, transmission=1.0, abbe=70.0, roughness=0.0, name="quartz")
DIAMOND = Material("gem", ior=2.417, transmission=1.0, dispersion_bg=0.044, name="diamond")


def brooch_scene(options: SceneOptions | None = None, crystal_diameter: float = 12.0,
                 plate_convex: bool = True) -> Scene:
    """The paper's Fig. 4: a reflective metal part under a refractive, reflective crystal."""
    metal = Part("brooch/metal", "brooch", "metal", GOLD,
                 Geometry(disc_points((0, 0, 0), 8.0, 1.5), convex=plate_convex))
    crystal = Part("brooch/crystal", "brooch", "stone", CRYSTAL,
                   Geometry(round_stone_points((0, 0.5 + 0.43 * crystal_diameter, 0),
                                               crystal_diameter), convex=True))
    return Scene([metal, crystal], options or SceneOptions())


def pave_band_scene(n_parts: int, options: SceneOptions | None = None,
                    stone_diameter: float = 1.3) -> Scene:
    """A band (axis X, outer radius 9 mm) paved with ``n_parts - 1`` round stones in rows around
    it, plus the band itself as one metal part. Stones sit on the surface with a 0.15 mm gap."""
    n_stones = max(0, n_parts - 1)
    radius = 9.0
    pitch = stone_diameter + 0.15
    per_row = max(1, int(2 * np.pi * radius / pitch))
    rows = max(1, math.ceil(n_stones / per_row))
    width = rows * pitch
    parts = []
    t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    ring = np.stack([np.zeros_like(t), radius * np.cos(t), radius * np.sin(t)], 1)
    band_pts = np.concatenate([ring + [-width / 2 - 0.5, 0, 0], ring + [width / 2 + 0.5, 0, 0]])
    parts.append(Part("band/metal", "band", "metal", GOLD, Geometry(band_pts, convex=False)))
    for k in range(n_stones):
        row, col = divmod(k, per_row)
        ang = 2 * np.pi * (col + 0.5 * (row % 2)) / per_row
        normal = np.array([0.0, np.cos(ang), np.sin(ang)])
        x = -width / 2 + (row + 0.5) * pitch
        centre = np.array([x, 0, 0]) + normal * (radius + 0.43 * stone_diameter - 0.3)
        parts.append(Part(f"band/stone_{k:05d}", "band", "stone", DIAMOND,
                          Geometry(round_stone_points(centre, stone_diameter, normal, 12),
                                   convex=True), instance_of="band/stone"))
    return Scene(parts, options or SceneOptions())
