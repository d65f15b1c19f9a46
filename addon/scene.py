# SPDX-License-Identifier: GPL-3.0-or-later
"""The conversion between domain jewels and Blender data.

A jewel in Blender is an Empty (the root, ``Object.jewel``) in a collection of its own, and one
mesh object per part (``Object.jewel_part``) parented as the part tree says. Stones placed by a
pave or channel are linked duplicates of one stone mesh. The properties on the objects are the
configuration: :func:`config_from_blender` reads them back into a validated
:class:`~jewel_mirror.domain.config.JewelConfig`, and a property edit regenerates only the
parts whose inputs changed (:func:`on_part_changed`). Millimetres become metres here and
nowhere else.
"""

from __future__ import annotations

import bpy
import numpy as np

from ..domain import build as jbuild
from ..domain import config as jconfig
from ..domain.errors import JewelError
from ..domain.mesh import Mesh, facet_polygons
from ..domain.units import M_PER_MM
from .values import blender_value, param_value, suspended_updates

_CACHES: dict[int, jbuild.BuildCache] = {}
"""Runtime build caches by jewel root (``session_uid``); never saved, rebuilt on demand."""

MM_TO_M = np.diag([M_PER_MM, M_PER_MM, M_PER_MM, 1.0])


def to_blender_matrix(matrix_mm: np.ndarray):
    """A 4x4 millimetre matrix as a Blender (metre) Matrix."""
    from mathutils import Matrix

    m = np.array(matrix_mm, dtype=np.float64)
    m[:3, 3] *= M_PER_MM
    return Matrix(m.tolist())


# --- meshes -------------------------------------------------------------------------------
def write_mesh(me: bpy.types.Mesh, mesh: Mesh, flat: bool) -> None:
    """Replace the geometry of ``me`` with ``mesh`` (millimetres -> metres); planar facets of
    cut stones become n-gons, shaded flat."""
    polygons = facet_polygons(mesh) if mesh.facets is not None else None
    me.clear_geometry()
    if not len(mesh.faces):  # a part with no metal of its own (a pave without beads)
        return
    v = (mesh.vertices * M_PER_MM).astype(np.float32)
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.ravel())
    if polygons is None:
        loops = mesh.faces.ravel()
        sizes = np.full(len(mesh.faces), 3)
    else:
        loops = np.concatenate(polygons)
        sizes = np.array([len(p) for p in polygons])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    me.loops.add(len(loops))
    me.loops.foreach_set("vertex_index", loops.astype(np.int32))
    me.polygons.add(len(sizes))
    me.polygons.foreach_set("loop_start", starts.astype(np.int32))
    me.update(calc_edges=True)
    me.validate(clean_customdata=False)
    if flat:
        me.shade_flat()
    else:
        me.shade_smooth()
        me.set_sharp_from_angle(angle=np.radians(40.0))


def _material(role: str, key: str):
    from ..nodes import materials

    return materials.material_for(role, key)


def _assign_material(obj, mat) -> None:
    if obj.data.materials:
        obj.data.materials[0] = mat
    else:
        obj.data.materials.append(mat)


# --- properties <-> config ----------------------------------------------------------------
def find_root(obj):
    """The jewel root Empty of ``obj`` (itself if it is one), or None."""
    while obj is not None:
        if obj.jewel.is_jewel:
            return obj
        obj = obj.parent
    return None


def part_objects(root) -> list:
    """The part objects of a jewel (not the instanced pave stones), in creation order."""
    out = []

    def walk(o):
        # parts first, then their order: a pave's thousand stones are children too
        for c in sorted((c for c in o.children if c.jewel_part.is_part), key=lambda c: c.get("jewel_order", 0)):
            out.append(c)
            walk(c)

    walk(root)
    return out


def _set_params(group, values: dict, params: dict) -> None:
    for name, value in values.items():
        setattr(group, name, blender_value(params[name], value))


def _get_params(group, params: dict) -> dict:
    return {name: _plain(param_value(p, getattr(group, name))) for name, p in params.items()}


def write_part_properties(obj, part: jconfig.PartConfig) -> None:
    from ..domain import cuts

    props = obj.jewel_part
    with suspended_updates():
        props.is_part = True
        props.part_id = part.id
        props.kind = part.kind
        props.metal = part.metal or "JEWEL"
        props.holds = part.holds or ""
        props.parent_id = part.parent or ""
        props.at = part.at or ""
        props.location = part.location
        props.rotation = part.rotation
        props.ring_system = part.ring_size["system"] if part.ring_size else "NONE"
        props.ring_size = str(part.ring_size["size"]) if part.ring_size else ""
        if part.stone:
            _set_params(props.stone, part.stone, jconfig.stone_params())
            _set_params(props.proportions, part.proportions, cuts.cut_params(part.stone["cut"]))
        if part.kind != "stone":
            _set_params(getattr(props, f"params_{part.kind}"), part.params, jconfig.kind_params(part.kind))


def read_part_properties(obj) -> dict:
    """The raw (file-shaped) dictionary of one part object."""
    from ..domain import cuts

    props = obj.jewel_part
    kind = props.kind
    raw: dict = {"id": props.part_id, "kind": kind}
    for key in ("parent_id", "at", "holds"):
        value = getattr(props, key)
        if value:
            raw["parent" if key == "parent_id" else key] = value
    if any(props.location):
        raw["location"] = [_plain(x) for x in props.location]
    if any(props.rotation):
        raw["rotation"] = [_plain(x) for x in props.rotation]
    if kind != "stone" and props.metal != "JEWEL":
        raw["metal"] = props.metal
    if kind in jconfig.STONE_KINDS or kind in jconfig.ROW_KINDS:
        raw["stone"] = _get_params(props.stone, jconfig.stone_params())
        raw["proportions"] = _get_params(props.proportions, cuts.cut_params(props.stone.cut))
    if kind != "stone":
        raw["params"] = _get_params(getattr(props, f"params_{kind}"), jconfig.kind_params(kind))
    if kind == "shank" and props.ring_system != "NONE":
        size = props.ring_size.strip()
        try:
            size = float(size)
            size = int(size) if size.is_integer() else size
        except ValueError:
            pass  # letter sizes (UK) stay strings
        raw["ring_size"] = {"system": props.ring_system, "size": size}
        del raw["params"]["inner_diameter"]
    return raw


def _plain(value):
    """A property value as plain data; floats to the 7 significant digits a Blender (float32)
    property holds, so 40.8 reads back as 40.8."""
    return float(f"{value:.7g}") if isinstance(value, float) else value


def config_from_blender(root) -> jconfig.JewelConfig:
    """The validated configuration that the jewel's properties describe."""
    data = {
        "format": jconfig.FORMAT,
        "version": jconfig.VERSION,
        "name": root.name,
        "metal": root.jewel.metal,
        "parts": [read_part_properties(o) for o in part_objects(root)],
        "options": {"min_gap": _plain(root.jewel.min_gap)},
    }
    if root.jewel.description:
        data["description"] = root.jewel.description
    return jconfig.parse(data, file=f"jewel {root.name!r}")


# --- building -----------------------------------------------------------------------------
def create_jewel(cfg: jconfig.JewelConfig, collection=None, source_file: str = "") -> bpy.types.Object:
    """Build ``cfg`` into new Blender objects in a new collection; return the root Empty.

    An existing jewel of the same name is never touched: Blender names the new one uniquely.
    """
    built = jbuild.build(cfg)
    parent_collection = collection or bpy.context.scene.collection
    coll = bpy.data.collections.new(cfg.name)
    parent_collection.children.link(coll)
    root = bpy.data.objects.new(cfg.name, None)
    root.empty_display_type = "PLAIN_AXES"
    root.empty_display_size = 0.005
    coll.objects.link(root)
    with suspended_updates():
        root.jewel.is_jewel = True
        root.jewel.metal = cfg.metal
        root.jewel.description = cfg.description
        root.jewel.min_gap = float(cfg.options.get("min_gap", 0.1))
        root.jewel.source_file = source_file
    objects: dict[str, bpy.types.Object] = {}
    for order, part in enumerate(cfg.parts):
        me = bpy.data.meshes.new(f"{root.name}:{part.id}")
        obj = bpy.data.objects.new(f"{root.name}:{part.id}", me)
        obj["jewel_order"] = order
        coll.objects.link(obj)
        write_part_properties(obj, part)
        objects[part.id] = obj
    _apply(root, built, objects, built.rebuilt)
    _CACHES.pop(root.session_uid, None)
    return root


def _blender_parent(root, built_part, objects):
    return objects.get(built_part.parent, root) if built_part.parent else root


def _apply(root, built: jbuild.BuiltJewel, objects: dict, rebuilt: set[str]) -> None:
    """Write the meshes of the parts in ``rebuilt``; materials and placement of every part."""
    world = {p.id: p.matrix for p in built.parts}
    for bp in built.parts:
        mat = _material(bp.role, bp.material)
        if bp.instances is not None:
            _apply_instances(root, bp, objects, mat, bp.source in rebuilt)
            continue
        obj = objects[bp.id]
        if bp.source in rebuilt:
            write_mesh(obj.data, bp.mesh, flat=bp.role == "stone")
        _assign_material(obj, mat)
        parent = _blender_parent(root, bp, objects)
        if obj.parent != parent:
            obj.parent = parent
        parent_world = world.get(bp.parent, np.eye(4)) if parent is not root else np.eye(4)
        obj.matrix_parent_inverse.identity()
        obj.matrix_basis = to_blender_matrix(np.linalg.inv(parent_world) @ bp.matrix)
        obj.jewel_part.error = ""


def _apply_instances(root, bp: jbuild.BuiltPart, objects: dict, mat, rebuilt: bool) -> None:
    """The stones of a row part: linked duplicates of one mesh under the row's object."""
    owner = objects[bp.source]
    name = f"{root.name}:{bp.id}"
    me = bpy.data.meshes.get(name)
    if me is None or rebuilt:
        me = me or bpy.data.meshes.new(name)
        write_mesh(me, bp.mesh, flat=True)
    if me.materials:
        me.materials[0] = mat
    else:
        me.materials.append(mat)
    existing = sorted((c for c in owner.children if c.jewel_part.instance_of == bp.source), key=lambda c: c.name)
    n = len(bp.instances)
    for extra in existing[n:]:
        bpy.data.objects.remove(extra)
    collection = owner.users_collection[0]
    for i in range(len(existing), n):
        obj = bpy.data.objects.new(f"{name}[{i:04d}]", me)
        obj.jewel_part.instance_of = bp.source
        collection.objects.link(obj)
        obj.parent = owner
        existing.append(obj)
    for obj, placement in zip(existing[:n], bp.instances):
        obj.data = me
        obj.matrix_parent_inverse.identity()
        obj.matrix_basis = to_blender_matrix(placement)


def on_part_changed(obj) -> None:
    """Regenerate the part of ``obj`` and the parts that depend on it."""
    root = find_root(obj)
    if root is None or not (obj.jewel_part.is_part or obj is root):
        return
    try:
        regenerate(root)
    except JewelError as err:
        target = _blamed(root, err) or (obj if obj is not root else None)
        if target is not None:
            target.jewel_part.error = str(err)


def _blamed(root, err: JewelError):
    """The part object an error's field points at (``parts[i]...``), if any."""
    import re

    match = re.match(r"parts\[(\d+)\]", err.field)
    objects = part_objects(root)
    if match and int(match.group(1)) < len(objects):
        return objects[int(match.group(1))]
    return None


def regenerate(root, everything: bool = False) -> set[str]:
    """Rebuild the parts whose inputs changed (``everything``: all of them); move every part
    to its place. Return the ids whose geometry was rebuilt."""
    cfg = config_from_blender(root)
    if everything:
        _CACHES.pop(root.session_uid, None)
    cache = _CACHES.setdefault(root.session_uid, jbuild.BuildCache())
    built = jbuild.build(cfg, cache=cache)
    objects = {o.jewel_part.part_id: o for o in part_objects(root)}
    _apply(root, built, objects, built.rebuilt)
    return built.rebuilt


def built_jewel(root) -> jbuild.BuiltJewel:
    """The domain build of a Blender jewel (from its properties, using the runtime cache)."""
    cfg = config_from_blender(root)
    cache = _CACHES.setdefault(root.session_uid, jbuild.BuildCache())
    return jbuild.build(cfg, cache=cache)


def clear_caches() -> None:
    _CACHES.clear()
