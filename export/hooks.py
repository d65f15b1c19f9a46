# SPDX-License-Identifier: GPL-3.0-or-later
"""The io_scene_gltf2 user extension: what Blender's exporter does not write by itself.

The exporter instantiates :class:`glTF2ExportUserExtension` for every *enabled* add-on module
that exposes the name (``bpy.context.preferences.addons``); the package root exposes it lazily
(see ``jewel_mirror.__init__``) and :func:`.gltf.export_objects` makes the package count as
enabled in a headless ``bpy``. The hooks run for *any* glTF export while the extension is
enabled, also the plain File > Export > glTF 2.0; they read only Blender data
(``Object.jewel_part``, ``Material.jewel_material``, the catalogue) plus, when the export comes
from :mod:`.gltf`, the pass graph of the export (:data:`CONTEXT`).

* ``gather_node_hook``: the node's name becomes its *stable id* (``jewel/part``,
  ``jewel/part#0007`` for an instanced pave stone, ``jewel`` for the root; ``JEWEL/OBJECT`` for
  a designer's own objects, :mod:`.selection`), the id the pass graph references, and
  ``extras.jewel_mirror`` = ``{"id"}``, nothing else, in an export with a pass graph (:mod:`.gltf`,
  :mod:`.selection`; computed once beforehand, :func:`jewel_nodes`): the node's jewel, role and
  shading are in the pass graph's ``nodes``, the passes that draw it are those whose ``draws``
  list its id (a copy in every node added 150 KB of JSON to a 1000-stone pave). A designer's own
  node also carries its Blender ``object`` name, and its ``jewel`` and ``role`` when the graph
  has no node of it (an Empty). Without a pass graph (a plain File > Export of a jewel):
  ``{"id", "jewel", "role", "part" | "instance_of"}``.
* ``gather_material_hook``: ``KHR_materials_dispersion`` (glTF: ``dispersion = 20 / V_d``, the
  Abbe number) from the catalogue; ``KHR_materials_specular`` stated explicitly for stones (the
  exporter drops it when it has default values, the runtime should not have to guess);
  ``extras.jewel_mirror`` = ``{"kind", "key", "passes", ...}`` (a gem's ``ior``, ``abbe``,
  ``dispersion_bg``, per-channel ``iors`` and ``absorption_per_mm`` (Beer-Lambert, what Cycles'
  Volume Absorption gives: density x (1 - colour)), a metal's conductor ``n``, ``k`` and colours,
  each at ``wavelengths_nm``: R, G, B); ``KHR_materials_volume`` of a gem
  in its glTF form, as the exporter would write it from nodes (:func:`gem_volume`). A gem
  material exported *without*
  its glTF form (see :mod:`.gltf`: someone else's export of our group-node material) gets
  transmission, IOR and volume filled from the catalogue here, so the file is right either way.
  A designer's own material (:mod:`.selection`) gets dispersion (and the volume it needs) from
  its Abbe number, and its pass ids.
* ``gather_mesh_hook``: a stone's mesh gets its facet planes (``extras.jewel_mirror.planes``,
  :func:`stone_planes`), or the reason it has none; they are put on the mesh by
* ``gather_gltf_extensions_hook``, after the exporter's walk over its tree (which went through a
  mesh's extras again for every node using it), with ``extras.jewel_mirror`` at the root:
  format, version, the pass graph's file name, the variants.

Hook exceptions are swallowed by the exporter (it only logs them); every hook here records its
exception in :data:`ERRORS`, and :mod:`.gltf` fails the export when any was recorded.
"""

from __future__ import annotations

import re
import struct
import traceback
from dataclasses import dataclass, field

EXTRAS_KEY = "jewel_mirror"
INSTANCE_NAME = re.compile(r"^(?P<part>.+)\[(?P<k>\d+)\]$")


@dataclass
class ExportContext:
    """What the export in progress knows beyond the Blender data (set by :mod:`.gltf`)."""

    node_passes: dict[str, list[str]] = field(default_factory=dict)
    """Stable node id -> ids of the passes that draw it."""
    node_shading: dict[str, str] = field(default_factory=dict)
    material_passes: dict[str, list[str]] = field(default_factory=dict)
    """Catalogue material name (``JM Gem topaz``) -> ids of the passes drawing it."""
    root_extras: dict = field(default_factory=dict)
    node_ids: dict[str, str] = field(default_factory=dict)
    """Blender object name -> stable id, for ordinary objects (:mod:`.selection`)."""
    node_jewel: dict[str, str] = field(default_factory=dict)
    node_role: dict[str, str] = field(default_factory=dict)
    """Stable id -> role (``stone``, ``metal``, ``other``) of ordinary objects."""
    dispersion: dict[str, float] = field(default_factory=dict)
    """Ordinary material name -> Abbe number (its ``abbe``/``dispersion`` property)."""
    thickness: dict[str, float] = field(default_factory=dict)
    """Ordinary material name -> thickness (metres) for KHR_materials_volume, which
    KHR_materials_dispersion needs, when the exporter wrote no volume."""
    jewel_nodes: dict[str, tuple[str, dict]] = field(default_factory=dict)
    """Blender object name -> (stable id, node extras) of the jewels' objects of this export,
    computed once (:func:`jewel_nodes`); the node hook computes any other jewel object itself."""
    gem_thickness: dict[str, float] = field(default_factory=dict)
    """Gem material name (``JM Gem diamond``) -> KHR_materials_volume thickness (metres), set
    by :mod:`.gltf` for the materials it put in their glTF form (:func:`gem_volume`)."""
    bare: bool = False
    """True: do nothing (the benchmark's bare export of the same objects)."""


CONTEXT: ExportContext | None = None
ERRORS: list[str] = []


def stable_id(obj) -> str:
    """The stable id of a Blender object of a jewel (its glTF node name and pass-graph id):
    ``jewel`` for the root, ``jewel/part`` for a part, ``jewel/part#kkkk`` for the k-th
    instanced stone (what :func:`~jewel_mirror.domain.decomposition.scene_from_built` names
    them). Any other object keeps its Blender name."""
    root = _root_of(obj)
    if root is None:
        return obj.name
    return _stable_id_under(obj, root)


def _stable_id_under(obj, root, name: str | None = None, root_name: str | None = None) -> str:
    """:func:`stable_id` of ``obj`` (named ``name``, its ``obj.name`` if None) whose jewel
    root (:func:`_root_of`) is ``root`` (named ``root_name``, its ``root.name`` if None)."""
    if obj is root:
        return root.name
    if name is None:
        name = obj.name
    props = getattr(obj, "jewel_part", None)
    if props is None:
        return name
    if root_name is None:
        root_name = root.name
    if props.is_part:
        return f"{root_name}/{props.part_id}"
    if props.instance_of:
        prefix = f"{root_name}:"
        if name.startswith(prefix):
            m = INSTANCE_NAME.match(name[len(prefix) :])
            if m:
                return f"{root_name}/{m['part']}#{int(m['k']):04d}"
    return name


def jewel_node(obj, root, context: ExportContext | None) -> tuple[str, dict]:
    """(stable id, ``extras.jewel_mirror``) of the glTF node of ``obj``, an object of the jewel
    under ``root`` (:func:`_root_of`): ``{"id"}`` in an export with a pass graph (``context``
    with :attr:`ExportContext.root_extras`: the graph has the rest), else ``{"id", "jewel",
    "role", "part" | "instance_of"}``."""
    sid = _stable_id_under(obj, root)
    if context is not None and context.root_extras:
        return sid, {"id": sid}
    if obj is root:
        info = {"id": sid, "jewel": root.name, "role": "jewel"}
    else:
        props = obj.jewel_part
        info = {"id": sid, "jewel": root.name, "role": _role_of(obj)}
        if props.is_part:
            info["part"] = props.part_id
        else:
            info["instance_of"] = props.instance_of
    return sid, info


def jewel_nodes(objects, context: ExportContext) -> None:
    """:func:`jewel_node` of every object of ``objects`` (parents before their children, as
    :func:`~.gltf.jewel_objects` lists them) that belongs to a jewel, into
    ``context.jewel_nodes``: computed once per export, for the pass ids of the materials and
    for :meth:`glTF2ExportUserExtension.gather_node_hook`. The jewel root of each object is
    carried down from its parent (what :func:`_root_of` finds, without walking up again)."""
    roots: dict[str, tuple] = {}  # object name -> (its jewel root, the root's name)
    out = context.jewel_nodes
    ids_only = bool(context.root_extras)  # {"id"} only: see jewel_node
    for o in objects:
        name = o.name
        jewel = getattr(o, "jewel", None)
        if jewel is not None and jewel.is_jewel:
            hit = (o, name)
        else:
            parent = o.parent
            hit = roots.get(parent.name) if parent is not None else None
            if hit is None:
                root = _root_of(o)
                hit = None if root is None else (root, root.name)
        if hit is None:
            continue
        roots[name] = hit
        if ids_only:
            sid = _stable_id_under(o, hit[0], name, hit[1])
            out[name] = (sid, {"id": sid})
        else:
            out[name] = jewel_node(o, hit[0], context)


def _root_of(obj):
    while obj is not None:
        jewel = getattr(obj, "jewel", None)
        if jewel is not None and jewel.is_jewel:
            return obj
        obj = obj.parent
    return None


def _recorded(hook):
    def wrapper(self, *args):
        try:
            return hook(self, *args)
        except Exception:  # the exporter would only log it: record it, gltf.py fails the export
            ERRORS.append(f"{hook.__name__}: {traceback.format_exc(limit=4)}")
            raise

    wrapper.__name__ = hook.__name__
    wrapper.__doc__ = hook.__doc__
    return wrapper


def _extension(name: str, data: dict):
    from io_scene_gltf2.io.com.gltf2_io_extensions import Extension

    return Extension(name=name, extension=data, required=False)


def dispersion_of(abbe: float | None) -> float:
    """KHR_materials_dispersion: ``dispersion = 20 / V_d`` (the spec's definition, V_d the Abbe
    number); 0 = none."""
    return 20.0 / abbe if abbe and abbe > 0 else 0.0


def _extras(target) -> dict:
    if target.extras is None:
        target.extras = {}
    return target.extras


class glTF2ExportUserExtension:  # noqa: N801 - the name io_scene_gltf2 looks for
    def __init__(self):
        self.context = CONTEXT
        self.stone_meshes = []
        """(glTF mesh, its ``extras.jewel_mirror``) of the stones: written after the exporter
        has walked its tree (:meth:`gather_gltf_extensions_hook`)."""

    def pre_export_hook(self, export_settings):
        """Our exports (:mod:`.gltf`): the exporter's log on stderr, warnings and errors only,
        so that batch output keeps one line per jewel and stdout stays for results."""
        if self.context is None:
            return
        import logging
        import sys

        log = export_settings.get("log")
        if log is not None and hasattr(log, "logger"):
            log.logger.setLevel(logging.WARNING)
            if hasattr(log, "console_handler"):
                log.console_handler.setStream(sys.stderr)

    # --- nodes -------------------------------------------------------------------------------
    @_recorded
    def gather_node_hook(self, gltf2_object, blender_object, export_settings):
        if self.context is not None and self.context.bare:
            return
        ctx = self.context
        if ctx is not None and ctx.jewel_nodes:
            hit = ctx.jewel_nodes.get(blender_object.name)
            if hit is not None:
                gltf2_object.name = hit[0]
                _extras(gltf2_object)[EXTRAS_KEY] = hit[1]
                return
        root = _root_of(blender_object)
        if root is None:
            if ctx is not None and blender_object.name in ctx.node_ids:
                self._ordinary_node(gltf2_object, blender_object)
            return
        sid, info = jewel_node(blender_object, root, ctx)
        gltf2_object.name = sid
        _extras(gltf2_object)[EXTRAS_KEY] = info

    def _ordinary_node(self, gltf2_object, blender_object) -> None:
        ctx = self.context
        sid = ctx.node_ids[blender_object.name]
        gltf2_object.name = sid
        info = {"id": sid, "object": blender_object.name}
        if sid not in ctx.node_shading:  # no node of the pass graph (an Empty): say what it is
            info["jewel"] = ctx.node_jewel.get(blender_object.name, "")
            info["role"] = ctx.node_role.get(sid, "group")
        _extras(gltf2_object)[EXTRAS_KEY] = info

    # --- materials ---------------------------------------------------------------------------
    @_recorded
    def gather_material_hook(self, gltf2_material, blender_material, export_settings):
        if self.context is not None and self.context.bare:
            return
        props = getattr(blender_material, "jewel_material", None)
        if props is None or props.kind not in ("gem", "metal"):
            if self.context is not None and self.context.node_ids:
                self._ordinary_material(gltf2_material, blender_material)
            return
        name = blender_material.name
        gltf2_material.name = name
        info = {"kind": props.kind, "key": props.key}
        if gltf2_material.extensions is None:
            gltf2_material.extensions = {}
        ext = gltf2_material.extensions
        from ..domain import catalogue, optics

        if props.kind == "gem":
            stone = catalogue.stone(props.key)
            if "KHR_materials_transmission" not in ext:  # exported without its glTF form
                _fill_gem(gltf2_material, stone)
            elif "KHR_materials_volume" not in ext and self.context is not None and name in self.context.gem_thickness:
                gem_volume(gltf2_material, stone, self.context.gem_thickness[name])
            current = ext.get("KHR_materials_specular")
            if current is None or not getattr(current, "extension", None):
                # the exporter leaves an empty one when the values are glTF's defaults
                ext["KHR_materials_specular"] = _extension(
                    "KHR_materials_specular", {"specularFactor": 1.0, "specularColorFactor": [1.0, 1.0, 1.0]}
                )
            dispersion_extension(gltf2_material, dispersion_of(stone.abbe))
            info.update(
                ior=round(stone.ior, 6),
                abbe=round(stone.abbe, 4),
                dispersion_bg=round(stone.dispersion_bg, 6),
                iors=[round(n, 6) for n in optics.channel_iors(stone)],
                wavelengths_nm=list(optics.RGB_WAVELENGTHS_NM),
                absorption_per_mm=[
                    round(stone.absorption.density_per_mm * (1.0 - float(c)), 9) for c in stone.absorption.colour
                ],
            )
        else:
            metal = catalogue.metal(props.key)
            pbr = gltf2_material.pbr_metallic_roughness
            if pbr is not None and pbr.base_color_factor is None:
                pbr.base_color_factor = [*map(float, metal.base_colour), 1.0]
            info.update(
                base_colour=[round(float(c), 6) for c in metal.base_colour],
                edge_tint=[round(float(c), 6) for c in metal.edge_tint],
                n=[round(float(c), 6) for c in metal.n],
                k=[round(float(c), 6) for c in metal.k],
                wavelengths_nm=[float(w) for w in metal.wavelengths_nm],
            )
        if self.context is not None and name in self.context.material_passes:
            info["passes"] = list(self.context.material_passes[name])
        _extras(gltf2_material)[EXTRAS_KEY] = info

    def _ordinary_material(self, gltf2_material, blender_material) -> None:
        """A designer's own material: dispersion from its Abbe number, pass ids in extras."""
        ctx = self.context
        name = blender_material.name
        info = {"kind": "ordinary"}
        abbe = ctx.dispersion.get(name)
        if abbe:
            if gltf2_material.extensions is None:
                gltf2_material.extensions = {}
            ext = gltf2_material.extensions
            dispersion_extension(gltf2_material, dispersion_of(abbe))
            if "KHR_materials_volume" not in ext:  # dispersion is defined for volumes only
                ext["KHR_materials_volume"] = _extension(
                    "KHR_materials_volume", {"thicknessFactor": ctx.thickness.get(name, 0.001)}
                )
                gltf2_material.double_sided = False  # a volume's surface is closed, one-sided
            info["abbe"] = round(abbe, 4)
        if name in ctx.material_passes:
            info["passes"] = list(ctx.material_passes[name])
        _extras(gltf2_material)[EXTRAS_KEY] = info

    # --- meshes ------------------------------------------------------------------------------
    @_recorded
    def gather_mesh_hook(
        self, gltf2_mesh, blender_mesh, blender_object, vertex_groups, modifiers, materials, export_settings
    ):
        """A stone's mesh (a gem or any transmissive material) carries its facet planes in
        ``extras.jewel_mirror.planes`` (glTF axes, metres; :func:`stone_planes`), or why it has
        none (``planes_refused``: not convex, not planar): a runtime traces light inside it."""
        if self.context is not None and self.context.bare:
            return
        if not any(_refractive(m) for m in materials or () if m is not None):
            return
        planes, why = stone_planes(blender_mesh)
        if planes is not None and len(planes) > MAX_PLANES:
            planes, why = None, f"{len(planes)} facet planes (a runtime traces at most {MAX_PLANES})"
        info = (
            {"planes": None, "planes_refused": why}
            if planes is None
            else {"planes": [[float(f"{x:.9g}") for x in row] for row in planes]}
        )
        self.stone_meshes.append((gltf2_mesh, info))

    # --- root --------------------------------------------------------------------------------
    @_recorded
    def gather_gltf_extensions_hook(self, gltf2_plan, export_settings):
        """Called once the exporter has walked its tree (the nodes, meshes, materials, buffers):
        the stones' facet planes go onto their meshes now, as the walk went through a mesh's
        extras again for every node that uses it (a pave's 1000 copies of 100-odd planes made
        its export 3 times the bare exporter's); and the root's extras."""
        for mesh, info in self.stone_meshes:
            _extras(mesh)[EXTRAS_KEY] = info
        if self.context is None or self.context.bare or not self.context.root_extras:
            return
        _extras(gltf2_plan)[EXTRAS_KEY] = dict(self.context.root_extras)


def _refractive(mat) -> bool:
    """A stone's material: one of our gems, or a designer's material that transmits light."""
    props = getattr(mat, "jewel_material", None)
    if props is not None and props.kind == "gem":
        return True
    if props is not None and props.kind == "metal":
        return False
    from ..nodes.materials import principled_bsdf

    bsdf = principled_bsdf(mat)
    return (
        bsdf is not None
        and "Transmission Weight" in bsdf.inputs
        and float(bsdf.inputs["Transmission Weight"].default_value) > 0.0
    )


MAX_PLANES = 200
"""The most facet planes a stone mesh's table holds (the runtime's uniform array; the largest
cut has 134)."""


def stone_planes(mesh):
    """``(planes, why)`` of a Blender mesh, in glTF axes (Blender's ``(x, y, z)`` is glTF's
    ``(x, z, -y)``) and metres: :func:`jewel_mirror.domain.mesh.convex_planes` of its polygons
    (a cut stone's polygons are its facets)."""
    import numpy as np

    from ..domain.mesh import convex_planes

    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    gltf = np.stack([co[:, 0], co[:, 2], -co[:, 1]], axis=1)
    starts = np.empty(len(mesh.polygons), np.int64)
    totals = np.empty(len(mesh.polygons), np.int64)
    mesh.polygons.foreach_get("loop_start", starts)
    mesh.polygons.foreach_get("loop_total", totals)
    loops = np.empty(len(mesh.loops), np.int64)
    mesh.loops.foreach_get("vertex_index", loops)
    return convex_planes(gltf, [loops[a : a + n] for a, n in zip(starts, totals)])


def _role_of(obj) -> str:
    mat = obj.active_material
    kind = getattr(getattr(mat, "jewel_material", None), "kind", "") if mat else ""
    return {"gem": "stone", "metal": "metal"}.get(kind, "other")


def _f32(x) -> float:
    """``x`` as Blender stores it in a node socket (single precision), as the exporter reads it."""
    return struct.unpack("f", struct.pack("f", x))[0]


def gem_volume(gltf2_material, stone, thickness_m: float) -> None:
    """``KHR_materials_volume`` of a gem in its glTF form (:mod:`.gltf`): what the exporter's
    own ``export_volume`` writes for a Volume Absorption (the stone's absorption colour and
    density) and a ``glTF Material Output`` node with ``thickness_m``: the same single
    precision values, keys in its order, the extension right after
    ``KHR_materials_transmission`` (where the exporter puts it) and the material single-sided
    (the exporter's rule for volumes). Nothing if the thickness is 0 (the exporter's rule)."""
    thickness = _f32(thickness_m)
    if thickness == 0.0:
        return
    volume = {"attenuationColor": [_f32(float(c)) for c in stone.absorption.colour]}
    density = _f32(float(stone.absorption.density_per_m))
    volume["attenuationDistance"] = 1.0 / density if density != 0 else None
    volume["thicknessFactor"] = thickness
    ext = _extension("KHR_materials_volume", volume)
    items = list(gltf2_material.extensions.items())
    gltf2_material.extensions.clear()
    for key, value in items:
        gltf2_material.extensions[key] = value
        if key == "KHR_materials_transmission":
            gltf2_material.extensions["KHR_materials_volume"] = ext
    gltf2_material.double_sided = False


def dispersion_extension(gltf2_material, dispersion: float) -> None:
    """``KHR_materials_dispersion`` = ``dispersion`` as Blender's exporter writes it from a
    ``glTF Material Output`` node's Dispersion input (Blender 5.2 on, feature
    ``exporter_dispersion`` of :mod:`jewel_mirror.addon.compat`): the socket's single precision
    value, the extension just before ``KHR_materials_ior`` (the exporter's order). Where the
    exporter wrote one itself (a designer's material with that node), the exporter's is kept.
    Nothing for 0 (no dispersion, the exporter's rule)."""
    ext = gltf2_material.extensions
    value = _f32(dispersion)
    if "KHR_materials_dispersion" in ext or value == 0.0:
        return
    item = _extension("KHR_materials_dispersion", {"dispersion": value})
    items = list(ext.items())
    ext.clear()
    for key, extension in items:
        if key == "KHR_materials_ior":
            ext["KHR_materials_dispersion"] = item
        ext[key] = extension
    ext.setdefault("KHR_materials_dispersion", item)


def _fill_gem(gltf2_material, stone) -> None:
    """Transmission, IOR and volume from the catalogue, for a gem material the exporter could
    not read (our group-node material exported without its glTF form)."""
    from io_scene_gltf2.io.com import gltf2_io

    pbr = gltf2_material.pbr_metallic_roughness
    if pbr is None:
        pbr = gltf2_io.MaterialPBRMetallicRoughness(
            base_color_factor=None,
            base_color_texture=None,
            extensions=None,
            extras=None,
            metallic_factor=None,
            metallic_roughness_texture=None,
            roughness_factor=None,
        )
        gltf2_material.pbr_metallic_roughness = pbr
    pbr.base_color_factor = [*map(float, stone.colour), 1.0]
    pbr.metallic_factor = 0.0
    pbr.roughness_factor = 0.0
    ext = gltf2_material.extensions
    ext["KHR_materials_transmission"] = _extension("KHR_materials_transmission", {"transmissionFactor": 1.0})
    ext["KHR_materials_ior"] = _extension("KHR_materials_ior", {"ior": round(stone.ior, 6)})
    volume = {"thicknessFactor": 0.001}
    density = stone.absorption.density_per_m
    if density > 0:
        volume["attenuationDistance"] = 1.0 / density
        volume["attenuationColor"] = [*map(float, stone.absorption.colour)]
    ext["KHR_materials_volume"] = _extension("KHR_materials_volume", volume)
