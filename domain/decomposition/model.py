# SPDX-License-Identifier: GPL-3.0-or-later
"""The decomposition's data: its input (a :class:`Scene` of :class:`Part` with their
:class:`Material`, :class:`Geometry` and :class:`SceneOptions`), its output (a
:class:`Decomposition` of :class:`Unit`, with its :class:`LogEntry` log) and the checks of the input."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import JewelError, require_range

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
    :func:`.geometry.outer_points`): the 8-DOP extents and depth intervals are computed from them (fewer
    points, conservatively larger); ``points`` stay exact for the silhouette containment test."""

    frame: tuple[np.ndarray, np.ndarray, np.ndarray, int] | None = None
    """Optional ``(local, rotations, shifts, k)`` of instance ``k`` of a shared mesh: ``outer``
    (or ``points`` where ``outer`` is None) is ``local @ rotations[k].T + shifts[k]``, the
    three arrays the very same for every instance ((m, 3), (K, 3, 3), (K, 3);
    :func:`.from_built.scene_from_built` sets them). Lets :class:`.geometry._Projected` project ``local`` once per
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


def _geometry_of_rows(
    points: np.ndarray, bounds: np.ndarray, convex: bool, outer: np.ndarray | None, frame=None
) -> Geometry:
    """A :class:`Geometry` of arrays already in its form (C-contiguous float64 (n, 3) rows and
    (2, 3) bounds, as :func:`.from_built.scene_from_built` cuts them for every instance at once): what
    ``__post_init__`` would leave as it is, without checking it again per instance (a
    1000-stone pave: 2 ms)."""
    g = object.__new__(Geometry)
    g.points, g.bounds, g.convex, g.outer, g.frame = points, bounds, convex, outer, frame
    return g


def _rows3(a) -> np.ndarray:
    """``a`` as a C-contiguous float64 (n, 3) array; ``a`` itself when it already is one
    (:func:`.from_built.scene_from_built` hands every instance such rows: no conversion per instance)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.shape[1] == 3 and a.flags.c_contiguous:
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
    material (a pave's stones, named after the instanced part): see :func:`.ordering.decompose`."""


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
    """How mutual dependencies are resolved, see :func:`.ordering.decompose`."""
    batch: bool | None = None
    """Draw consecutive units of one branch, shading and level (none reads another) in one
    pass with the depth buffer: fewer passes and targets for paves (see :func:`.ordering._order_units`).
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


def _check_finite(scene: Scene, proj) -> None:
    """Every point of every part of ``scene`` finite: the visible parts' checked at once on the
    projections' concatenation of them (``proj``, None when no part is visible), before
    anything is computed from them."""

    def finite(p: Part) -> bool:
        return bool(np.isfinite(p.geometry.points).all() and np.isfinite(p.geometry.bounds).all())

    if (proj is None or (np.isfinite(proj.points).all() and np.isfinite(proj.bounds).all())) and all(
        finite(p) for p in scene.parts if not p.visible
    ):
        return
    i = next(i for i, p in enumerate(scene.parts) if not finite(p))
    raise JewelError(
        f"parts[{i}].geometry.points", scene.parts[i].geometry.points.shape, "a non-empty finite (n, 3) set"
    )


def classify(material: Material) -> str:
    """What a part needs, from its material: see :data:`SHADINGS`."""
    if material.kind == "diffuse":
        return "opaque"
    if material.kind == "gem" and material.transmission > 0.0:
        return "refractive"
    return "reflective"  # metals, opaque polished stones


def _grouped(src: np.ndarray, dst: np.ndarray, ids: list[str]) -> dict[str, tuple[str, ...]]:
    """{ids[s]: sorted ids[t] for each edge s -> t} (ids are sorted, so index order is id order)."""
    order = np.lexsort((dst, src))
    s_sorted, t_sorted = src[order], dst[order]
    cuts = np.searchsorted(s_sorted, np.arange(len(ids) + 1))
    t_list = t_sorted.tolist()
    return {ids[i]: tuple(ids[t] for t in t_list[cuts[i] : cuts[i + 1]]) for i in range(len(ids))}
