# SPDX-License-Identifier: GPL-3.0-or-later
"""Cycles path-traced reference with dispersion, by per-channel IORs.

Blender 4.5's shaders have no dispersion input. The reference renders the scene three times
with Cycles, each time with every stone's IOR set to its index at one channel's wavelength
(:func:`jewel_mirror.domain.optics.channel_iors`: Cauchy model through ``n_D`` and the stone's
B-G spread, at the R, G, B wavelengths of ``RGB_WAVELENGTHS_NM``), and keeps channel ``c`` of
render ``c`` (:func:`combine_channels`). This is exact for a renderer whose channels do not mix:
the output (compositing over the video, view transform "Standard") is per channel, so each
channel sees the light paths of its own wavelength. It is a 3-wavelength approximation of the
spectrum (fringes are three-banded, not a rainbow) and costs three renders.
"""

from __future__ import annotations

import numpy as np

from .dispersion import combine_channels, dispersive_stones, stone_materials
from .render import render_channels

__all__ = ["combine_channels", "dispersive_stones", "render_channels", "render_dispersive", "stone_materials"]


def render_dispersive(scene, frame: int, png: str, samples: int) -> np.ndarray:
    """The reference frame (RGB uint8): three Cycles renders at per-channel IORs, combined.
    The scene's engine and the materials' IORs are restored afterwards."""
    old_engine, old_samples = scene.render.engine, scene.cycles.samples
    scene.render.engine = "CYCLES"
    scene.cycles.samples = int(samples)
    try:
        stones, _log = dispersive_stones(scene, 0.0)
        return render_channels(scene, frame, png, stones)
    finally:
        scene.render.engine, scene.cycles.samples = old_engine, old_samples
