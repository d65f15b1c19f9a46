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


def combine_channels(renders) -> np.ndarray:
    """``renders[c]`` rendered with the channel-``c`` IORs -> one image, channel ``c`` of each."""
    renders = [np.asarray(r) for r in renders]
    if len(renders) != 3 or any(r.shape != renders[0].shape for r in renders):
        raise ValueError("three renders of one shape are needed")
    out = np.empty_like(renders[0])
    for c in range(3):
        out[..., c] = renders[c][..., c]
    return out


def stone_materials(scene):
    """``{material: (n_R, n_G, n_B)}`` for the gem materials of ``scene``'s objects."""
    from ..domain import catalogue
    from ..domain.optics import channel_iors

    out = {}
    for o in scene.objects:
        for slot in getattr(o, "material_slots", []):
            m = slot.material
            if m is None or m in out or m.jewel_material.kind != "gem":
                continue
            stone = catalogue.stone(m.jewel_material.key)
            ior = float(m.jewel_material.ior or stone.ior)
            spread = float(m.jewel_material.dispersion_bg or 0.0)
            out[m] = channel_iors(_Stone(ior, spread)) if spread > 0 else (ior, ior, ior)
    return out


class _Stone:
    def __init__(self, ior, dispersion_bg):
        self.ior, self.dispersion_bg = ior, dispersion_bg


def _ior_sockets(mat):
    return [n.inputs["IOR"] for n in mat.node_tree.nodes if "IOR" in n.inputs]


def dispersive_stones(scene, threshold: float = 0.0):
    """``(stones, log)``: ``{material: (n_R, n_G, n_B)}`` for the gem materials whose
    dispersion (B-G) is above ``threshold``, and one log line per gem material."""
    stones, log, said = {}, [], set()
    for m, iors in stone_materials(scene).items():
        spread = float(m.jewel_material.dispersion_bg or 0.0)
        key = m.jewel_material.key
        first = key not in said  # one line per gem (the preview has a copy per stone depth)
        said.add(key)
        if spread > threshold and len(set(iors)) > 1:
            stones[m] = iors
            if first:
                log.append(f"dispersion: {key} (B-G {spread:g}) rendered per channel at IOR "
                           f"R/G/B {iors[0]:.4f}/{iors[1]:.4f}/{iors[2]:.4f} (3 renders a frame)")
        elif first:
            log.append(f"left out: dispersion of {key} (B-G {spread:g} <= {threshold:g}): "
                       "one render at its IOR")
    return stones, log


def render_channels(scene, frame: int, png: str, stones) -> np.ndarray:
    """One frame with the scene's engine as it is set: one render if ``stones`` is empty, else
    three renders with every stone of ``stones`` at its channel-``c`` IOR, channel ``c`` of
    render ``c`` kept (:func:`combine_channels`); the IORs are restored afterwards."""
    from . import render
    from .setup import state_of

    if not stones:
        return render.render_frame(scene, frame, png)
    saved = {m: [s.default_value for s in _ior_sockets(m)] for m in stones}
    outs = []
    try:
        for c in range(3):
            for m, iors in stones.items():
                for s in _ior_sockets(m):
                    s.default_value = iors[c]
            st = state_of(scene)
            if st is not None:
                st.last_frame = None
            outs.append(render.render_frame(scene, frame, png))
    finally:
        for m, values in saved.items():
            for s, v in zip(_ior_sockets(m), values):
                s.default_value = v
    return combine_channels(outs)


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
