# SPDX-License-Identifier: GPL-3.0-or-later
"""Export one jewel: ``NAME.glb`` (or ``.gltf`` + ``.bin``) through Blender's own exporter,
``NAME.passgraph.json``, ``NAME.report.json`` and, when asked (``xml=True``),
``NAME.passgraph.xml``, all written atomically.

**Materials.** Our materials are thin instances of the ``JM Gem`` / ``JM Metal`` node groups
(:mod:`jewel_mirror.nodes.materials`); io_scene_gltf2 does not look into group nodes. Each of
them therefore carries its *glTF form* (:func:`jewel_mirror.nodes.materials.gltf_form`): a
Principled BSDF on the active output, which the exporter reads, while Cycles and EEVEE render
the group through outputs of their own targets. The export only checks it (a material made
before the form existed gets it, once) and changes nothing in the material: adding and
removing nodes around every export re-evaluated the shading of every object using the
material, and swapping the meshes' materials for export copies (before that) re-evaluated the
objects themselves, about 60 ms for a 1000-stone pave. The exporter writes
``KHR_materials_transmission`` and ``_ior`` itself, with its own unit conversions and
extension declarations; the hooks (:mod:`.hooks`) add what it cannot write (dispersion, pass
ids, an explicit specular) and ``KHR_materials_volume`` of a gem (colour and density of its
absorption, the stone's thickness), with the values, order and single-sidedness the exporter
would give it from a Volume Absorption and its ``glTF Material Output`` group node
(:func:`.hooks.gem_volume`): that group node is not put into the material, because assigning
a node group to a node changes the file's ID relations and the next scene update rebuilds the
dependency graph of every object (about 30 ms for a 1000-stone pave). The exporter still keeps
``extensionsUsed``, the ``ior``-only-with-transmission rule and the volume-needs-transmission
rule consistent (it applies them to what the hooks wrote too). The hook still fills the
extensions from the catalogue when a gem material reaches it without its glTF form (a designer
made another output active), so either path gives a correct file.

**Variants** (``KHR_materials_variants``): metal and stone alternatives of one design, in the
jewel file under ``options.variants``::

    "options": {"variants": {
        "rose":  {"metal": "gold_18k_rose"},
        "white": {"metal": "gold_18k_white", "stone": "sapphire"},
        "ruby_centre": {"parts": {"centre": "ruby"}}
    }}

Each variant (name: ``[A-Za-z0-9_-]+``) may give ``metal`` (a catalogue metal key for every
metal part), ``stone`` (a catalogue gem key for every stone) and ``parts`` (part id -> metal or
gem key for that part, by its role; wins over ``metal``/``stone``). The design as configured is
written as the first variant, ``default``, so a viewer can switch back. Variants go out through
the exporter's own KHR_materials_variants support (its scene/mesh variant data, set up for the
export and removed afterwards). In Blender the same object is kept as JSON text in the root
Empty's custom property ``jewel_variants``.

**Frame.** The jewel is modelled with its front towards ``+Z`` (brooch faces, ring heads,
pendants); the decomposition's mirror looks along ``-Y``, so the jewel is turned by
:data:`WEAR` = ``Rx(-90 deg)`` for the pass graph (what the mirror sees). The glTF holds the
model frame (the exporter's usual ``+Y`` up conversion); the runtime places it on the anchor.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..domain.decomposition import SceneOptions
from ..domain.errors import JewelError
from ..domain.passgraph import PassGraph, export_log, to_json
from ..domain.passgraph_xml import to_xml
from .mapping import (
    DEFAULT_VARIANT,
    EXPORT_FORMAT,
    EXPORT_VERSION,
    FORMATS,
    METAL_ROUGHNESS,
    VARIANT_NAME,
    VARIANTS_PROPERTY,
    WEAR,
    material_of,
    parse_variants,
    passgraph_of,
)

__all__ = [
    "DEFAULT_VARIANT",
    "EXPORT_FORMAT",
    "EXPORT_VERSION",
    "FORMATS",
    "METAL_ROUGHNESS",
    "VARIANT_NAME",
    "VARIANTS_PROPERTY",
    "WEAR",
    "material_of",
    "parse_variants",
    "passgraph_of",
]


# --------------------------------------------------------------------------------------------
# Blender: glTF forms of our materials, variants, the exporter call
# --------------------------------------------------------------------------------------------
@dataclass
class ExportResult:
    name: str
    paths: list[Path]
    graph: PassGraph
    log: list[str]
    seconds: dict[str, float] = field(default_factory=dict)


def jewel_objects(root) -> list:
    """The root Empty and every object below it (one pass over the file's objects:
    ``Object.children`` scans all objects on every call, quadratic for a 1000-stone pave)."""
    import bpy

    below: dict[str, list] = {}
    for o in bpy.data.objects:
        if o.parent is not None:
            below.setdefault(o.parent.name, []).append(o)
    out, stack = [root], [root]
    while stack:
        for child in below.get(stack.pop().name, ()):
            out.append(child)
            stack.append(child)
    return out


def _bounds_min_extent(mesh) -> float:
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    return float((co.max(0) - co.min(0)).min()) if len(co) else 0.0


class _Swap:
    """The variant data in for the export and back out afterwards; our materials' glTF form
    (:func:`~jewel_mirror.nodes.materials.gltf_form`) checked, and the gems' volume thickness
    found, on the way in."""

    def __init__(self, objects, variants, bare: bool):
        self.objects = [o for o in objects if o.type == "MESH"]
        self.variants = variants
        self.bare = bare
        self.forms: set[str] = set()
        self.variant_meshes: list = []
        self.scene_variants_added = 0
        self.pref_before = None
        self._names: dict[str, frozenset] = {}
        self.thickness: dict[str, float] = {}
        """Gem material name -> KHR_materials_volume thickness (metres), for the hook."""
        self.meshes: dict[str, tuple] = {}
        """Mesh name -> (mesh, number of the exported objects using it)."""

    def _material_names(self, me) -> frozenset:
        names = self._names.get(me.name)
        if names is None:
            names = self._names[me.name] = frozenset(m.name for m in me.materials if m is not None)
        return names

    def in_gltf_form(self, mat):
        """``mat``, its glTF form checked (once per material and export) and, for a gem, the
        thickness of its KHR_materials_volume found (:attr:`thickness`)."""
        if mat is None or mat.name in self.forms:
            return mat
        from ..nodes import materials

        self.forms.add(mat.name)
        if materials.gltf_form(mat) is not None and mat.jewel_material.kind == "gem":
            # one extent per mesh datablock (a pave's 1000 stones share one mesh), the mean
            # over the objects using it
            extent = weight = 0.0
            for me, users in self.meshes.values():
                if mat.name in self._material_names(me):
                    extent += users * _bounds_min_extent(me)
                    weight += users
            self.thickness[mat.name] = extent / weight if weight else 0.001
        return mat

    def __enter__(self):
        if self.bare:
            return self
        meshes = self.meshes
        for o in self.objects:
            me = o.data
            hit = meshes.get(me.name)
            meshes[me.name] = (me, 1 if hit is None else hit[1] + 1)
        try:
            for me, _ in meshes.values():
                for mat in me.materials:
                    self.in_gltf_form(mat)
            if self.variants:
                self._variants_in()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _variants_in(self) -> None:
        import bpy

        from ..nodes import materials

        prefs = bpy.context.preferences.addons["io_scene_gltf2"].preferences
        self.pref_before = prefs.KHR_materials_variants_ui
        prefs.KHR_materials_variants_ui = True
        scene = bpy.data.scenes[0]
        base = len(scene.gltf2_KHR_materials_variants_variants)
        for k, (name, _) in enumerate(self.variants):
            v = scene.gltf2_KHR_materials_variants_variants.add()
            v.name, v.variant_idx = name, base + k
        self.scene_variants_added = len(self.variants)
        for o in self.objects:
            pid = o.jewel_part.part_id if o.jewel_part.is_part else o.jewel_part.instance_of
            me = o.data
            if not pid or me in self.variant_meshes or not me.materials:
                continue
            role = "stone" if me.materials[0].jewel_material.kind == "gem" else "metal"
            by_material: dict[str, list[int]] = {}
            for k, (_, chosen) in enumerate(self.variants):
                key = chosen.get((pid, role))
                if key is None:
                    continue
                by_material.setdefault(key, []).append(base + k)
            if not by_material:
                continue
            self.variant_meshes.append(me)
            for key, idxs in sorted(by_material.items()):
                entry = me.gltf2_variant_mesh_data.add()
                entry.material_slot_index = 0
                entry.material = self.in_gltf_form(materials.material_for(role, key))
                for idx in idxs:
                    entry.variants.add().variant.variant_idx = idx

    def __exit__(self, *exc):
        import bpy

        for me in self.variant_meshes:
            me.gltf2_variant_mesh_data.clear()
        if self.scene_variants_added:
            coll = bpy.data.scenes[0].gltf2_KHR_materials_variants_variants
            for _ in range(self.scene_variants_added):
                coll.remove(len(coll) - 1)
        if self.pref_before is not None:
            bpy.context.preferences.addons["io_scene_gltf2"].preferences.KHR_materials_variants_ui = self.pref_before
        self.forms.clear()
        return False


def _package_name() -> str:
    return __package__.rpartition(".")[0]


def _enabled_for_exporter():
    """Make io_scene_gltf2 find our user extension: it scans the enabled add-ons
    (``preferences.addons``) for a module attribute ``glTF2ExportUserExtension``. Inside
    Blender the extension is enabled already; a headless ``bpy`` registers our classes without
    an add-on entry, so one is added (what ``addon_utils.enable`` does, without calling
    ``register`` a second time). Returns the entry added, to remove afterwards, or None."""
    import bpy

    name = _package_name()
    addons = bpy.context.preferences.addons
    if addons.get(name) is not None:
        return None
    entry = addons.new()
    entry.module = name
    return entry


@contextlib.contextmanager
def _exporter_log_warnings():
    """The exporter's log at warnings and errors for one export, where it has no pre-export
    hook to do so (:meth:`.hooks.glTF2ExportUserExtension.pre_export_hook`; Blender 4.2): it
    takes its level from ``bpy.app.debug_value`` (0: info, 1: warnings), restored afterwards."""
    import bpy

    from ..addon import compat

    if compat.has("exporter_pre_export_hook") or bpy.app.debug_value != 0:
        yield
        return
    bpy.app.debug_value = 1
    try:
        yield
    finally:
        bpy.app.debug_value = 0


def export_objects(objects, path: Path, fmt: str = "glb", variants=(), context=None, bare: bool = False) -> None:
    """Run Blender's glTF exporter on ``objects`` only, with our hooks (unless ``bare``)."""
    import bpy

    from . import hooks

    if fmt not in FORMATS:
        raise JewelError("format", fmt, " or ".join(FORMATS))
    added = None if bare else _enabled_for_exporter()
    selected = {o.name: o.select_get() for o in bpy.context.view_layer.objects}
    active = bpy.context.view_layer.objects.active
    hooks.CONTEXT = context if context is not None else hooks.ExportContext(bare=bare)
    hooks.CONTEXT.bare = bare
    hooks.ERRORS.clear()
    try:
        with _Swap(objects, list(variants), bare) as swap, _exporter_log_warnings():
            hooks.CONTEXT.gem_thickness = swap.thickness
            for o in bpy.context.view_layer.objects:
                o.select_set(False)
            for o in objects:
                o.select_set(True)
            result = bpy.ops.export_scene.gltf(
                filepath=str(path),
                export_format="GLB" if fmt == "glb" else "GLTF_SEPARATE",
                use_selection=True,
                export_yup=True,
                export_apply=False,
                export_extras=False,
                export_cameras=False,
                export_lights=False,
                export_animations=False,
                export_materials="EXPORT",
                export_texcoords=True,
                export_normals=True,
                export_tangents=False,
                will_save_settings=False,
            )
        if "FINISHED" not in result:
            raise RuntimeError(f"Blender's glTF exporter returned {sorted(result)}")
        if hooks.ERRORS:
            raise RuntimeError("glTF export hook failed: " + hooks.ERRORS[0])
    finally:
        hooks.CONTEXT = None
        for o in bpy.context.view_layer.objects:
            o.select_set(selected.get(o.name, False))
        bpy.context.view_layer.objects.active = active
        if added is not None:
            bpy.context.preferences.addons.remove(added)


def context_for(graph: PassGraph, name: str, variants, passgraph_file: str):
    """The hooks' view of the pass graph: which passes draw which node and material."""
    from . import hooks

    ctx = hooks.ExportContext()
    for p in graph.passes:
        for nid in p.draws:
            ctx.node_passes.setdefault(nid, []).append(p.id)
    ctx.node_shading = {n.id: n.shading for n in graph.nodes}
    ctx.root_extras = {
        "format": EXPORT_FORMAT,
        "version": EXPORT_VERSION,
        "jewel": name,
        "passgraph": passgraph_file,
        "passgraph_version": graph.version,
        "frame": "model (front +Z, Blender Z up; glTF +Y up)",
        "variants": [v for v, _ in variants],
        # what every node's extras.jewel_mirror holds: its jewel, role and shading
        # are the pass graph's nodes[], the passes drawing it those listing it
        "node_extras": ["id"],
    }
    return ctx


def _material_passes(ctx, objects) -> None:
    from . import hooks

    hooks.jewel_nodes(objects, ctx)
    nodes = ctx.jewel_nodes

    def id_of(o):
        hit = nodes.get(o.name)
        return hit[0] if hit is not None else hooks.stable_id(o)

    collect_material_passes(ctx, objects, id_of)


def collect_material_passes(ctx, objects, id_of) -> None:
    """``ctx.material_passes``: for every material, the sorted ids of the passes that draw an
    object using it (``id_of(object)`` is the object's glTF node id in ``ctx.node_passes``)."""
    done: set = set()  # (mesh, passes) already collected: a pave's stones share both
    for o in objects:
        if o.type != "MESH":
            continue
        passes = ctx.node_passes.get(id_of(o))
        if not passes:
            continue
        me = o.data
        key = (me.name, tuple(passes))
        if key in done:
            continue
        done.add(key)
        for mat in me.materials:
            if mat is not None:
                known = ctx.material_passes.setdefault(mat.name, [])
                known.extend(p for p in passes if p not in known)
    for v in ctx.material_passes.values():
        v.sort()


def _edited(graph: PassGraph, name: str) -> PassGraph:
    """The jewel's pass-graph node tree (:mod:`jewel_mirror.nodes.passgraph_tree`) when it has
    one whose passes match ``graph``'s (the parameters edited there win); a tree that no longer
    matches the geometry (different passes, inputs or drawn nodes) is rebuilt from ``graph``."""
    from ..nodes import passgraph_tree

    tree = passgraph_tree.tree_for(name)
    if tree is None:
        return graph
    try:
        edited = passgraph_tree.graph_from_tree(tree)
    except (JewelError, KeyError, ValueError):
        edited = None

    def shape(g):
        return [(p.id, p.kind, p.inputs, p.draws, p.output, p.depth) for p in g.passes]

    if edited is not None and shape(edited) == shape(graph):
        return edited
    passgraph_tree.build_tree(graph, name, tree)
    return graph


_BUILT: dict[int, tuple] = {}
_BUILT_KEPT = 8


def _built(root, cfg):
    """The domain build of the jewel under ``root`` (:func:`~jewel_mirror.addon.scene.built_jewel`),
    remembered with the configuration it came from: a build depends on the configuration only,
    so re-exporting an unchanged jewel does not rebuild it (stones are rebuilt on every call
    there); any edit changes the configuration read back from Blender, and the build is redone."""
    from ..addon import scene

    hit = _BUILT.get(root.session_uid)
    if hit is not None and hit[0] == cfg:
        return hit[1]
    built = scene.built_jewel(root)
    _BUILT.pop(root.session_uid, None)
    _BUILT[root.session_uid] = (cfg, built)
    while len(_BUILT) > _BUILT_KEPT:
        _BUILT.pop(next(iter(_BUILT)))
    return built


def write_outputs(
    objects,
    out_dir: Path,
    name: str,
    fmt: str,
    parsed,
    ctx,
    graph: PassGraph,
    graph_json: str,
    rep_json: str | None,
    xml: bool = False,
) -> dict:
    """Export ``objects`` with Blender's exporter and write the pass graph (JSON; XML too if
    ``xml``) and the report beside it, all into a temporary folder in ``out_dir`` first and moved into place
    (``os.replace``) only when all of it succeeded: a failed export leaves any earlier output
    untouched. Returns {"gltf": s, "write": s, "paths": [final paths]}."""
    t2 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", suffix=".tmp", dir=out_dir))
    try:
        model = tmp / f"{name}.{fmt}"
        export_objects(objects, model, fmt, parsed, ctx)
        t3 = time.perf_counter()
        (tmp / f"{name}.passgraph.json").write_text(graph_json, encoding="utf-8", newline="\n")
        if xml:  # ``graph`` is the one ``graph_json`` was written from: validated there
            (tmp / f"{name}.passgraph.xml").write_text(to_xml(graph, validated=True), encoding="utf-8", newline="\n")
        if rep_json is not None:
            (tmp / f"{name}.report.json").write_text(rep_json, encoding="utf-8", newline="\n")
        produced = sorted(p for p in tmp.iterdir() if p.is_file())
        if not model.exists():
            raise RuntimeError(f"the exporter wrote no {model.name}")
        paths = []
        # the model last: a reader that sees the new model finds its new pass graph beside it
        for p in sorted(produced, key=lambda p: p.name == model.name):
            dest = out_dir / p.name
            os.replace(p, dest)
            paths.append(dest)
        with contextlib.suppress(OSError):  # empty now: a quarter of a millisecond less than
            tmp.rmdir()  # rmtree (which takes whatever else is left)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return {"gltf": t3 - t2, "write": time.perf_counter() - t3, "paths": paths}


def export_jewel(
    root,
    out_dir,
    fmt: str = "glb",
    variants=None,
    options: SceneOptions | None = None,
    report: bool = True,
    xml: bool = False,
) -> ExportResult:
    """Export the jewel under ``root`` to ``out_dir``: ``NAME.glb`` (or ``NAME.gltf`` +
    ``NAME.bin``), ``NAME.passgraph.json``, ``NAME.report.json`` and, if ``xml``,
    ``NAME.passgraph.xml`` (the paper-style second writer, opt-in).

    Everything is written into a temporary folder beside the outputs first and moved into
    place (``os.replace``) only when all of it succeeded: a failed export leaves any earlier
    output untouched. ``variants`` is the raw ``options.variants`` object; None: the root's
    ``jewel_variants`` property."""
    from ..addon import scene
    from ..domain import report as jreport
    from ..domain import weights

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    cfg = scene.config_from_blender(root)
    if variants is None:
        text = root.get(VARIANTS_PROPERTY, "")
        variants = json.loads(text) if text else None
    parsed = parse_variants(variants, cfg)
    built = _built(root, cfg)
    graph = passgraph_of(built, options)
    name = cfg.name
    graph = _edited(graph, name)
    # validated once: by build_passgraph, or (edited in the node tree) by from_dict
    graph_json = to_json(graph, validated=True)
    t1 = time.perf_counter()
    rep_json = jreport.to_json(jreport.product_report(built, weights.jewel_weights(built))) if report else None
    t2 = time.perf_counter()
    objects = jewel_objects(root)
    ctx = context_for(graph, name, parsed, f"{name}.passgraph.json")
    _material_passes(ctx, objects)
    timing = write_outputs(objects, out_dir, name, fmt, parsed, ctx, graph, graph_json, rep_json, xml)
    t4 = time.perf_counter()
    paths = timing.pop("paths")
    t3 = t4 - timing["write"]
    return ExportResult(
        name,
        paths,
        graph,
        export_log(graph),
        {"decompose_passgraph": t1 - t0, "report": t2 - t1, "gltf": t3 - t2, "write": t4 - t3, "total": t4 - t0},
    )
