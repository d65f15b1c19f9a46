# SPDX-License-Identifier: GPL-3.0-or-later
"""Sample scenes (the paper's brooch, a pave band): used by tests, the benchmark and the docs."""

from __future__ import annotations

import math

import numpy as np

from .model import Geometry, Material, Part, Scene, SceneOptions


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


GOLD = Material("metal", ior=1.5, metallic=1.0, roughness=0.15, base_colour=(1.0, 0.78, 0.34), name="gold_750_yellow")
CRYSTAL = Material("gem", ior=1.544, transmission=1.0, abbe=70.0, roughness=0.0, name="quartz")
DIAMOND = Material("gem", ior=2.417, transmission=1.0, dispersion_bg=0.044, name="diamond")


def brooch_scene(
    options: SceneOptions | None = None, crystal_diameter: float = 12.0, plate_convex: bool = True
) -> Scene:
    """The paper's Fig. 4: a reflective metal part under a refractive, reflective crystal."""
    metal = Part(
        "brooch/metal", "brooch", "metal", GOLD, Geometry(disc_points((0, 0, 0), 8.0, 1.5), convex=plate_convex)
    )
    crystal = Part(
        "brooch/crystal",
        "brooch",
        "stone",
        CRYSTAL,
        Geometry(round_stone_points((0, 0.5 + 0.43 * crystal_diameter, 0), crystal_diameter), convex=True),
    )
    return Scene([metal, crystal], options or SceneOptions())


def pave_band_scene(n_parts: int, options: SceneOptions | None = None, stone_diameter: float = 1.3) -> Scene:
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
        parts.append(
            Part(
                f"band/stone_{k:05d}",
                "band",
                "stone",
                DIAMOND,
                Geometry(round_stone_points(centre, stone_diameter, normal, 12), convex=True),
                instance_of="band/stone",
            )
        )
    return Scene(parts, options or SceneOptions())
