# SPDX-License-Identifier: GPL-3.0-or-later
"""Dispersion by per-channel IORs: which stones of a scene disperse, their R, G, B indices
(:func:`jewel_mirror.domain.optics.channel_iors`) and the one image made of three renders
(channel ``c`` of the render at the channel-``c`` IORs). Renders nothing itself: the mirror
preview (:mod:`.render`) and the Cycles reference (:mod:`.reference`) render with it."""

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


def ior_sockets(mat):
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
                log.append(
                    f"dispersion: {key} (B-G {spread:g}) rendered per channel at IOR "
                    f"R/G/B {iors[0]:.4f}/{iors[1]:.4f}/{iors[2]:.4f} (3 renders a frame)"
                )
        elif first:
            log.append(f"left out: dispersion of {key} (B-G {spread:g} <= {threshold:g}): " "one render at its IOR")
    return stones, log
