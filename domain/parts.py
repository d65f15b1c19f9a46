# SPDX-License-Identifier: GPL-3.0-or-later
"""The part kinds a jewel is made of: their role, parameters and geometry.

Each :class:`Kind` says what its part is (its role: stone, metal or other), which parameters it
takes (:class:`~.params.Param` tables, from :mod:`.mounts` and :mod:`.scatter`), whether it is
built around one held stone (settings) or places a row or field of its own stones (pave,
halo, channel), and how its geometry is made from those parameters. The configuration reader,
the builder and the Blender panel all read this one table.

Frames: every part has an ``origin`` anchor (its own frame) and a default anchor where children
attach unless they name another: the top of a ring band, the front of a brooch plate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import JewelError
from .mesh import Mesh, concatenate, sweep
from .params import Param


@dataclass
class Geometry:
    """What a kind's builder returns, in the part's own frame (millimetres)."""

    mesh: Mesh
    anchors: dict[str, np.ndarray] = field(default_factory=dict)
    placements: np.ndarray | None = None
    """(N, 4, 4) frames of the stones a row kind places."""
    stone: Any = None
    """The :class:`~.cuts.Stone` of a stone part, or of the stones a row kind places."""


@dataclass
class Context:
    """What a builder may use besides its own parameters."""

    seat: Any = None
    """:class:`~.mounts.Seat` of the held stone (settings) or of the row's stones."""
    stone: Any = None
    parent_kind: str | None = None
    parent_params: dict = field(default_factory=dict)
    parent_geometry: Geometry | None = None


@dataclass(frozen=True)
class Kind:
    name: str
    role: str
    description: str
    params: Callable[[], dict[str, Param]]
    build: Callable[[dict, Context], Geometry] | None
    holds: bool = False
    """Built around one stone named by the part's ``holds``."""
    row: bool = False
    """Places stones of its own (the part's ``stone`` and ``proportions`` describe them)."""
    parent_kinds: tuple[str, ...] = ()
    """Kinds its parent must be (empty: any parent, or none)."""
    attach: str = "default"
    """Anchor of the parent this kind attaches to unless the part names one."""
    reads_parent: bool = False
    """Its geometry depends on the parent's (a pave on its band, a halo around its stone)."""


def translation(offset) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = offset
    return m


# --- mounts -------------------------------------------------------------------------------
def _mount_params(kind: str) -> Callable[[], dict[str, Param]]:
    def params():
        from . import mounts

        return {k: v for k, v in mounts.PARAMS[kind].items() if k not in _FROM_PARENT.get(kind, ())}

    return params


_FROM_PARENT = {"signet": ("band_radius",)}
"""Mount parameters that come from the parent part rather than from the file."""


def _band_radius(ctx: Context) -> float:
    if ctx.parent_kind != "shank":
        raise JewelError("parent", ctx.parent_kind, "a shank: a signet face sits on its band")
    return ctx.parent_params["inner_diameter"] / 2.0 + ctx.parent_params["thickness"]


def _signet(params: dict, ctx: Context) -> Geometry:
    from . import mounts

    return Geometry(mounts.signet(**params, band_radius=_band_radius(ctx)))


def _mount(kind: str, anchors: Callable[[dict], dict] | None = None):
    def build(params: dict, ctx: Context) -> Geometry:
        from . import mounts

        generator = mounts.GENERATORS[kind]
        mesh = generator(ctx.seat, **params) if kind in mounts.NEEDS_SEAT else generator(**params)
        return Geometry(mesh, anchors(params) if anchors else {})

    return build


def _shank_anchors(p: dict) -> dict:
    return {"default": translation((0.0, 0.0, p["inner_diameter"] / 2.0 + p["thickness"]))}


def _channel(params: dict, ctx: Context) -> Geometry:
    from . import mounts

    mesh = mounts.channel(ctx.seat, **params)
    return Geometry(mesh, {}, mounts.channel_placements(ctx.seat, **params), ctx.stone)


# --- pave and halo ------------------------------------------------------------------------
def _beads() -> dict[str, Param]:
    return {
        "beads": Param("beads", True, description="Shared prongs (beads) between neighbouring stones", type="bool"),
        "bead_diameter": Param("bead_diameter", 0.5, 0.2, 2.0, "mm", "Bead diameter"),
        "bead_height": Param("bead_height", 0.4, 0.05, 3.0, "mm", "Bead height above the girdle"),
        "bead_depth": Param("bead_depth", 0.6, 0.05, 5.0, "mm", "Bead length below the girdle"),
    }


def _pave_params() -> dict[str, Param]:
    from . import scatter

    band = scatter.PARAMS["pave_band"]
    keep = ("gap", "count", "rows", "start_angle", "end_angle", "margin", "stagger", "lift")
    return {**{k: band[k] for k in keep}, **_beads()}


def _halo_params() -> dict[str, Param]:
    from . import scatter

    curve = scatter.PARAMS["pave_curve"]
    return {
        "offset": Param(
            "offset", 0.15, 0.0, 5.0, "mm", "Gap between the centre stone's girdle and the halo stones' girdles"
        ),
        **{k: curve[k] for k in ("gap", "count", "lift")},
        "rail": Param("rail", 0.6, 0.2, 3.0, "mm", "Width and height of the rail under the halo"),
        **_beads(),
    }


def _scatter_params() -> dict[str, Param]:
    from . import scatter

    surface = scatter.PARAMS["pave_surface"]
    return {
        **{k: surface[k] for k in ("gap", "count", "seed", "lift", "candidates")},
        "facing": Param(
            "facing",
            0.7,
            -1.0,
            1.0,
            "",
            "Scatter over the parent's faces whose normal has at least this +Z "
            "component (1: only faces looking straight up; -1: everywhere)",
        ),
        **_beads(),
    }


def _scatter(params: dict, ctx: Context) -> Geometry:
    from . import scatter

    parent = ctx.parent_geometry
    if parent is None or not len(parent.mesh.faces):
        raise JewelError("parent", ctx.parent_kind, "a part with a surface to scatter stones over")
    faces = parent.mesh.face_normals()[:, 2] >= params["facing"]
    if not faces.any():
        raise JewelError(
            "params.facing", params["facing"], "a value the parent's faces reach (no face looks that far up)"
        )
    lay = {k: params[k] for k in ("gap", "count", "seed", "lift", "candidates")}
    try:
        placements = scatter.over_surface(parent.mesh, ctx.stone.width, faces=faces, **lay)
    except JewelError as err:
        raise _stone_width_error(err) from None
    return Geometry(concatenate(_bead_mesh(params, placements, ctx.stone)), {}, placements, ctx.stone)


def _stone_width_error(err: JewelError) -> JewelError:
    """The layouts call the stones' width ``diameter``; in a file it is ``stone.width``."""
    if err.field == "diameter":
        return JewelError("stone.width", err.value, err.expected, err.file)
    return err


def _bead_mesh(params: dict, placements: np.ndarray, stone) -> list[Mesh]:
    from . import scatter

    if not params["beads"] or len(placements) < 2:
        return []
    return [
        scatter.shared_prongs(
            placements, stone.width, params["gap"], params["bead_diameter"], params["bead_height"], params["bead_depth"]
        )
    ]


def _pave(params: dict, ctx: Context) -> Geometry:
    from . import scatter

    if ctx.parent_kind != "shank":
        raise JewelError("parent", ctx.parent_kind, "a shank: a pave runs around its band")
    band = ctx.parent_params
    stone = ctx.stone
    lay = {k: params[k] for k in ("gap", "count", "rows", "start_angle", "end_angle", "margin", "stagger", "lift")}
    try:
        placements = scatter.around_band(
            band["inner_diameter"] / 2.0 + band["thickness"], band["width"], stone.width, **lay
        )
    except JewelError as err:
        raise _stone_width_error(err) from None
    meshes = _bead_mesh(params, placements, stone)
    return Geometry(concatenate(meshes), {}, placements, stone)


def _halo(params: dict, ctx: Context) -> Geometry:
    from . import scatter

    centre = ctx.parent_geometry.stone if ctx.parent_geometry is not None else None
    if ctx.parent_kind != "stone" or centre is None:
        raise JewelError("parent", ctx.parent_kind, "a stone: a halo surrounds its parent stone")
    stone = ctx.stone
    outline = np.asarray(centre.outline, dtype=np.float64)
    distance = params["offset"] + stone.width / 2.0
    path = _offset_outline(outline, distance)
    path3 = np.column_stack([path, np.full(len(path), params["lift"])])
    try:
        placements = scatter.along_curve(path3, stone.width, params["gap"], params["count"], closed=True)
    except JewelError as err:
        raise _stone_width_error(err) from None
    # A rail under the halo stones: a square wire along the same path, below their culets.
    rail = params["rail"]
    z = params["lift"] + float(stone.culet_z) + 0.25 * rail
    ring = np.column_stack([path, np.full(len(path), z)])
    tangent = np.roll(ring, -1, axis=0) - np.roll(ring, 1, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    up = np.tile([0.0, 0.0, 1.0], (len(ring), 1))
    side = np.cross(tangent, up)
    square = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]) * rail
    meshes = [sweep(square, ring, side, up, closed=True)] + _bead_mesh(params, placements, stone)
    return Geometry(concatenate(meshes), {}, placements, stone)


def _offset_outline(outline: np.ndarray, distance: float, samples: int = 96) -> np.ndarray:
    """Points at ``distance`` outside a star-shaped outline, resampled evenly by angle."""
    angles = np.arctan2(outline[:, 1], outline[:, 0])
    order = np.argsort(angles)
    a, r = angles[order], np.linalg.norm(outline[order], axis=1)
    wanted = np.linspace(-np.pi, np.pi, samples, endpoint=False)
    radius = np.interp(wanted, a, r, period=2 * np.pi)
    pts = np.column_stack([np.cos(wanted), np.sin(wanted)]) * radius[:, None]
    # Push each point out along the local normal of the resampled outline.
    tangent = np.roll(pts, -1, axis=0) - np.roll(pts, 1, axis=0)
    normal = np.column_stack([tangent[:, 1], -tangent[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return pts + normal * distance


def _stone_params() -> dict[str, Param]:
    return {}


KINDS: dict[str, Kind] = {
    k.name: k
    for k in (
        Kind(
            "stone",
            "stone",
            "A cut stone (its cut, size and gem in `stone`, its proportions in " "`proportions`)",
            _stone_params,
            None,
        ),
        Kind(
            "prong_head",
            "metal",
            "Prongs holding one stone",
            _mount_params("prong_head"),
            _mount("prong_head"),
            holds=True,
        ),
        Kind("bezel", "metal", "A collar holding one stone", _mount_params("bezel"), _mount("bezel"), holds=True),
        Kind(
            "earring_stud",
            "metal",
            "A stud earring: cup, post and optional butterfly",
            _mount_params("earring_stud"),
            _mount("earring_stud"),
            holds=True,
        ),
        Kind(
            "pendant",
            "metal",
            "A pendant frame with bail around one stone",
            _mount_params("pendant"),
            _mount("pendant"),
            holds=True,
        ),
        Kind("channel", "metal", "Two rails holding a row of stones", _mount_params("channel"), _channel, row=True),
        Kind(
            "pave",
            "metal",
            "Stones around a ring band with shared beads",
            _pave_params,
            _pave,
            row=True,
            parent_kinds=("shank",),
            attach="origin",
            reads_parent=True,
        ),
        Kind(
            "scatter",
            "metal",
            "Stones scattered over the upward faces of their parent, with a minimum "
            "gap (Poisson disk), with shared beads",
            _scatter_params,
            _scatter,
            row=True,
            parent_kinds=("brooch_base", "pendant", "signet", "shank", "bezel", "bail"),
            attach="origin",
            reads_parent=True,
        ),
        Kind(
            "halo",
            "metal",
            "A ring of stones around a centre stone, on a rail with beads",
            _halo_params,
            _halo,
            row=True,
            parent_kinds=("stone",),
            attach="origin",
            reads_parent=True,
        ),
        Kind(
            "shank",
            "metal",
            "A ring band sized by inner diameter (see ring_size)",
            _mount_params("shank"),
            _mount("shank", _shank_anchors),
        ),
        Kind(
            "signet",
            "metal",
            "A signet face on top of its band",
            _mount_params("signet"),
            _signet,
            parent_kinds=("shank",),
            reads_parent=True,
        ),
        Kind("bail", "metal", "A loop for a chain", _mount_params("bail"), _mount("bail")),
        Kind(
            "brooch_base",
            "metal",
            "A brooch plate with pin and catch (front face at z = 0)",
            _mount_params("brooch_base"),
            _mount("brooch_base"),
        ),
    )
}


def kind(name: str, field: str = "kind") -> Kind:
    try:
        return KINDS[name]
    except (KeyError, TypeError):
        raise JewelError(field, name, "one of " + ", ".join(KINDS)) from None
