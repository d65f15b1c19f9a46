# SPDX-License-Identifier: GPL-3.0-or-later
"""Decomposition of jewels into parts without non-local reflection or transparency.

Paper, section 3.2: each jewel is split into parts whose shading depends only on the environment
cube map, the live mirror video and the outputs of earlier passes. This module takes plain data
(a :class:`Scene` of :class:`Part`) and returns a :class:`Decomposition`: what each part needs,
which part must read which other part's output, how mutual dependencies were resolved, and the
log of those decisions. :mod:`jewel_mirror.domain.passgraph` turns it into passes.

Its parts: :mod:`.model` (input, output, checks), :mod:`.geometry` (directions, projections,
pairwise tests), :mod:`.ordering` (:func:`decompose`), :mod:`.from_built` (a built jewel as a
scene) and :mod:`.samples` (the brooch, a pave band).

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

from .from_built import hull_points, scene_from_built
from .geometry import NEIGHBOUR_FACTOR, outer_points, view_directions
from .model import (
    CUBE_FACES,
    CYCLE_RULES,
    MATERIAL_KINDS,
    REFLECTION_FACES,
    ROLES,
    SHADINGS,
    TRANSMISSION_FACES,
    Decomposition,
    Environment,
    Geometry,
    LogEntry,
    Material,
    Part,
    Scene,
    SceneOptions,
    Unit,
    ViewRange,
    classify,
)
from .ordering import decompose
from .samples import CRYSTAL, DIAMOND, GOLD, brooch_scene, disc_points, pave_band_scene, round_stone_points

__all__ = [
    "CRYSTAL",
    "CUBE_FACES",
    "CYCLE_RULES",
    "DIAMOND",
    "Decomposition",
    "Environment",
    "GOLD",
    "Geometry",
    "LogEntry",
    "MATERIAL_KINDS",
    "Material",
    "NEIGHBOUR_FACTOR",
    "Part",
    "REFLECTION_FACES",
    "ROLES",
    "SHADINGS",
    "Scene",
    "SceneOptions",
    "TRANSMISSION_FACES",
    "Unit",
    "ViewRange",
    "brooch_scene",
    "classify",
    "decompose",
    "disc_points",
    "hull_points",
    "outer_points",
    "pave_band_scene",
    "round_stone_points",
    "scene_from_built",
    "view_directions",
]
