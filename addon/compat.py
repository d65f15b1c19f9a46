# SPDX-License-Identifier: GPL-3.0-or-later
"""What differs between the Blenders the extension supports (4.2 LTS, 4.5 LTS, 5.0), by feature.

Every place whose code depends on the Blender it runs in asks this module by the name of a
feature (:func:`has`), never by a version number; the table below is the one place that says
which Blender brought what, and each feature is looked up in the running Blender itself (its
RNA, its node types, its glTF exporter) wherever that can be done without side effects. Where a
feature is missing and the user would see a difference, its :attr:`Feature.without` says what the
extension does instead: the sidebar's Jewel panel and the preferences show it, operators that
take such a path report it, and a headless run prints it once on stderr (:func:`notice`).

=========================== ======= ===================================================
feature                     since   what needs its own code path
=========================== ======= ===================================================
``metallic_bsdf``           4.3     ``JM Metal``: the Metallic BSDF (physical conductor)
``blur_size_pixels``        4.5     the preview's blur: Size input in pixels
``transform_of_blur``       4.5     the preview's shadow: a Transform of a blurred mask
``layered_actions``         4.4     keyframes of the preview's anchors (channel bags)
``eevee_next_renamed``      5.0     EEVEE's engine id ``BLENDER_EEVEE`` again
``nodes_always``            5.0     materials and worlds are node trees (no use_nodes)
``compositor_node_group``   5.0     the preview's compositor tree is a node group
``compositor_shared_nodes`` 5.0     Math/Mix are the shader nodes, options are sockets
``exporter_pre_export_hook`` 4.3    the exporter's log quieted by our pre-export hook
``exporter_dispersion``     5.2     the glTF exporter writes KHR_materials_dispersion
``principled_dispersion``   --      a Dispersion input on the Principled BSDF
=========================== ======= ===================================================
"""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass
from functools import cache

import bpy

SUPPORTED = ((4, 2), (4, 5), (5, 0))
"""The Blender versions the test matrix runs on (``make test``); the manifest's minimum is the
first."""


@dataclass(frozen=True)
class Feature:
    name: str
    since: tuple[int, int] | None
    """The Blender release that brought it (None: none yet)."""
    what: str
    without: str = ""
    """What the extension does on a Blender without it, for the user ("" when nothing shows)."""


FEATURES = {
    f.name: f
    for f in (
        Feature(
            "metallic_bsdf",
            (4, 3),
            "the Metallic BSDF's physical conductor Fresnel for metals",
            "metals render with the Principled BSDF's F82 tint from the catalogue's colours, an "
            "approximation of the conductor's complex IOR (the export is the same)",
        ),
        Feature("blur_size_pixels", (4, 5), "the Blur node's Size input in pixels"),
        Feature(
            "transform_of_blur",
            (4, 5),
            "a compositor Transform of a blurred image without "
            "garbage along the picture's border (4.2 has it; 4.3 and 4.4 are not tested)",
        ),
        Feature("layered_actions", (4, 4), "layered actions (F-curves in channel bags)"),
        Feature("eevee_next_renamed", (5, 0), "EEVEE Next under its engine id BLENDER_EEVEE"),
        Feature("nodes_always", (5, 0), "materials and worlds always node trees (use_nodes deprecated)"),
        Feature("compositor_node_group", (5, 0), "the compositor as a node group of the scene"),
        Feature(
            "compositor_shared_nodes",
            (5, 0),
            "compositor Math and Mix as the shader nodes, node options as input sockets",
        ),
        Feature("exporter_pre_export_hook", (4, 3), "the glTF exporter's pre_export_hook"),
        Feature("exporter_dispersion", (5, 2), "KHR_materials_dispersion written by the glTF exporter"),
        Feature("principled_dispersion", None, "a Dispersion input on the Principled BSDF"),
    )
}


def _module_exists(name: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(name) is not None
    except ImportError:  # a parent package missing
        return False


GLTF_EXPORT_MODULES = ("io_scene_gltf2.blender.exp.export", "io_scene_gltf2.blender.exp.gltf2_blender_export")
"""The glTF exporter's export module: its name from Blender 4.3 on, and in 4.2."""


def import_gltf_exporter():
    """The glTF exporter's export module, imported (what a warm worker loads before its first
    job), whichever Blender's name it has."""
    import importlib

    name = next((m for m in GLTF_EXPORT_MODULES if _module_exists(m)), GLTF_EXPORT_MODULES[0])
    return importlib.import_module(name)


def _exporter_source() -> str:
    """The text of io_scene_gltf2's operator module (where it calls the export hooks)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("io_scene_gltf2")
    return Path(spec.origin).read_text(encoding="utf-8") if spec and spec.origin else ""


def _rna(cls, prop: str) -> bool:
    return prop in cls.bl_rna.properties


def _principled_input(name: str) -> bool:
    """Whether the Principled BSDF has an input ``name`` (sockets exist on nodes only: one is
    made in a scratch node group, removed again)."""
    tree = bpy.data.node_groups.new(".jewel_mirror probe", "ShaderNodeTree")
    try:
        return name in tree.nodes.new("ShaderNodeBsdfPrincipled").inputs
    finally:
        bpy.data.node_groups.remove(tree)


_PROBES = {
    "metallic_bsdf": lambda: hasattr(bpy.types, "ShaderNodeBsdfMetallic"),
    "layered_actions": lambda: _rna(bpy.types.Action, "layers"),
    "eevee_next_renamed": lambda: "BLENDER_EEVEE_NEXT"
    not in {e.identifier for e in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items},
    "compositor_node_group": lambda: _rna(bpy.types.Scene, "compositing_node_group"),
    "nodes_always": lambda: not _rna(bpy.types.Material, "use_nodes")
    or getattr(bpy.types.Material.bl_rna.properties["use_nodes"], "is_deprecated", False),
    "compositor_shared_nodes": lambda: not hasattr(bpy.types, "CompositorNodeMath"),
    "exporter_pre_export_hook": lambda: "pre_export_hook" in _exporter_source(),
    "exporter_dispersion": lambda: _module_exists("io_scene_gltf2.blender.exp.material.extensions.dispersion"),
    "principled_dispersion": lambda: _principled_input("Dispersion"),
}
"""How a feature is found in the running Blender; one without a probe is known by its
release."""


def version() -> tuple[int, int]:
    return tuple(bpy.app.version[:2])


_DISABLED: set[str] = set()


def has(name: str) -> bool:
    """Whether the running Blender has feature ``name`` (a key of :data:`FEATURES`)."""
    return name not in _DISABLED and found(name)


@cache
def found(name: str) -> bool:
    """Whether the running Blender has feature ``name``, by its probe, or by its release where
    it has none (:func:`has` is this unless the feature is :func:`disabled`)."""
    feature = FEATURES[name]
    probe = _PROBES.get(name)
    if probe is not None:
        return bool(probe())
    return feature.since is not None and version() >= feature.since


@contextlib.contextmanager
def disabled(*names: str):
    """Take the code paths of a Blender without ``names`` for the duration (the tests run the
    older Blenders' paths on every version with it)."""
    unknown = set(names) - set(FEATURES)
    if unknown:
        raise KeyError(f"unknown features {sorted(unknown)}")
    before = set(_DISABLED)
    _DISABLED.update(names)
    try:
        yield
    finally:
        _DISABLED.clear()
        _DISABLED.update(before)


def missing() -> list[Feature]:
    """The features this Blender lacks whose absence the user can notice."""
    return [f for f in FEATURES.values() if f.without and not has(f.name)]


def limitations() -> list[str]:
    """One line per :func:`missing` feature: what this Blender does instead."""
    return [f"Blender {bpy.app.version_string}: {f.without}" for f in missing()]


def wrap_lines(text: str, width: int) -> list[str]:
    """``text`` in lines of at most ``width`` characters (a panel's labels)."""
    import textwrap

    return textwrap.wrap(text, width) or [""]


def draw_limitations(layout) -> None:
    """What this Blender does differently (:func:`limitations`), in a box; nothing on a Blender
    that has every feature."""
    lines = limitations()
    if not lines:
        return
    box = layout.box()
    for line in lines:
        for i, part in enumerate(wrap_lines(line, 48)):
            box.label(text=part, icon="INFO" if i == 0 else "BLANK1")


_NOTICED: set[str] = set()
_REPORTED: set[str] = set()


def report_limitations(operator) -> None:
    """``operator`` reports this Blender's :func:`limitations` as warnings, each once per
    session (the first jewel built shows them in the status bar; the Jewel panel always)."""
    for feature, line in zip(missing(), limitations()):
        if feature.name not in _REPORTED:
            _REPORTED.add(feature.name)
            operator.report({"WARNING"}, line)


def notice(name: str) -> str | None:
    """A code path for a missing feature ``name`` was taken: its line (:func:`limitations`),
    printed once per process on stderr in a headless run (the command line's notes), for an
    operator to report in the UI. None when the feature is there or nothing shows."""
    feature = FEATURES[name]
    if has(name) or not feature.without:
        return None
    line = f"Blender {bpy.app.version_string}: {feature.without}"
    if name not in _NOTICED:
        _NOTICED.add(name)
        if bpy.app.background:
            print(f"note: {line}", file=sys.stderr, flush=True)
    return line


# --- small helpers for the code paths the table names ----------------------------------------
def eevee_engine() -> str:
    """The render engine id of EEVEE (Next)."""
    return "BLENDER_EEVEE" if has("eevee_next_renamed") else "BLENDER_EEVEE_NEXT"


def action_fcurves(action) -> list:
    """Every F-curve of ``action``: its own list before layered actions, else those of the
    channel bags of its layers' strips (4.4 and 4.5 have both, 5.0 only the bags)."""
    if not has("layered_actions") or len(getattr(action, "fcurves", ())):
        return list(action.fcurves)
    return [
        fc
        for layer in action.layers
        for strip in layer.strips
        for bag in getattr(strip, "channelbags", ())
        for fc in bag.fcurves
    ]


def use_nodes(idblock) -> None:
    """Make a material or world shade with its node tree (always so from 5.0)."""
    if not has("nodes_always"):
        idblock.use_nodes = True


def uses_nodes(idblock) -> bool:
    """Whether a material or world shades with its node tree."""
    return has("nodes_always") or bool(idblock.use_nodes)


def compositor_tree(scene, create: bool = False):
    """The scene's compositor node tree (None if it has none and not ``create``): its
    ``compositing_node_group`` from 5.0, its own ``node_tree`` before."""
    if has("compositor_node_group"):
        tree = scene.compositing_node_group
        if tree is None and create:
            tree = bpy.data.node_groups.new(f"{scene.name} Compositor", "CompositorNodeTree")
            scene.compositing_node_group = tree
        return tree
    if create:
        scene.use_nodes = True
    return scene.node_tree
