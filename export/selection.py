# SPDX-License-Identifier: GPL-3.0-or-later
"""Export of ordinary Blender objects with materials (a designer's own model, not made by the
extension): classified from their materials, decomposed, exported like a jewel.

* **Classification** (:func:`material_of_blender`), from the Principled BSDF that feeds the
  material's output: ``Metallic`` >= 0.5 -> ``metal`` (reflective); ``Transmission Weight`` > 0
  -> ``gem`` (a stone: refractive, IOR from ``IOR``); otherwise ``diffuse`` (opaque). Blender's
  Principled BSDF has no dispersion input: a custom property ``dispersion`` on the material (the
  glTF meaning, ``20 / V_d``) or ``abbe`` (V_d) gives it, written as KHR_materials_dispersion.
  A material without a Principled BSDF is opaque. A mesh without any material is an error.
* **Branches**: each object belongs to the jewel named after its top-most ancestor;
  a top-level object belongs to its first collection other than the scene's (so a collection
  of loose objects is one jewel), else it is a jewel of its own. Jewels far apart are separate
  branches of the pass graph, as for jewels of the extension.
* **Ids**: ``JEWEL/OBJECT`` (the object's Blender name; ``JEWEL`` for the top-level parent the
  jewel is named after), the glTF node name and extras.
* **Frame**: as for our jewels, the model's front faces ``+Z`` (it is turned by
  :data:`.mapping.WEAR` for the mirror); Blender metres become millimetres for the decomposition.
* **Reuse**: linked duplicates (one mesh datablock) get their hull computed once.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..domain.decomposition import Geometry, Material, Part, Scene, SceneOptions, hull_points
from ..domain.errors import JewelError
from ..domain.passgraph import build_passgraph, export_log, to_json
from ..domain.units import m_to_mm
from .mapping import WEAR

SELECTION_REPORT_FORMAT = "jewel_mirror.selection_report"
METALLIC_THRESHOLD = 0.5


def material_of_blender(mat) -> Material:
    """What the decomposition needs of an ordinary Blender material (see the module doc)."""
    from ..nodes.materials import principled_bsdf

    bsdf = principled_bsdf(mat)
    if bsdf is None:
        colour = tuple(float(c) for c in mat.diffuse_color[:3]) if mat is not None else (0.8,) * 3
        return Material("diffuse", base_colour=colour, name=mat.name if mat is not None else "")

    def value(name):
        return bsdf.inputs[name].default_value

    colour = tuple(float(c) for c in value("Base Color")[:3])
    metallic = float(value("Metallic"))
    transmission = float(value("Transmission Weight"))
    roughness = float(value("Roughness"))
    ior = float(value("IOR"))
    if metallic >= METALLIC_THRESHOLD:
        return Material("metal", metallic=metallic, roughness=roughness, base_colour=colour, name=mat.name)
    if transmission > 0.0:
        if not 1.0 <= ior <= 4.0:
            raise JewelError(f"materials[{mat.name!r}].IOR", ior, "an IOR from 1 to 4 for a stone")
        return Material(
            "gem",
            ior=ior,
            transmission=min(transmission, 1.0),
            abbe=abbe_of(mat),
            roughness=roughness,
            base_colour=colour,
            name=mat.name,
        )
    return Material("diffuse", roughness=roughness, base_colour=colour, name=mat.name)


def abbe_of(mat) -> float | None:
    """The Abbe number from the material's custom ``abbe`` or ``dispersion`` (20 / V_d)."""
    for key in ("abbe", "dispersion"):
        if key in mat.keys():
            raw = mat[key]
            if not isinstance(raw, (int, float)) or raw < 0:
                raise JewelError(f"materials[{mat.name!r}][{key!r}]", raw, "a number >= 0")
            if raw == 0:
                return None
            return float(raw) if key == "abbe" else 20.0 / float(raw)
    return None


def selection_objects(objects) -> list:
    """The objects and every descendant of them (parents first), without duplicates."""
    import bpy

    below: dict[str, list] = {}
    for o in bpy.data.objects:
        if o.parent is not None:
            below.setdefault(o.parent.name, []).append(o)
    seen: dict[str, object] = {}
    stack = list(reversed(sorted(objects, key=lambda o: o.name)))
    while stack:
        o = stack.pop()
        if o.name in seen:
            continue
        seen[o.name] = o
        stack.extend(sorted(below.get(o.name, ()), key=lambda c: c.name, reverse=True))
    return list(seen.values())


def jewel_of_object(obj) -> str:
    """The jewel (branch) an object belongs to: see the module doc. Ancestors that are not
    exported still name the jewel (selecting a ring's meshes without its Empty exports the
    same ring)."""
    top = obj
    while top.parent is not None:
        top = top.parent
    if top is not obj:
        return top.name
    import bpy

    scene_coll = bpy.context.scene.collection
    for coll in obj.users_collection:
        if coll != scene_coll:
            return coll.name
    return obj.name


def stable_ids(objects) -> dict[str, str]:
    """{object name: ``JEWEL/OBJECT``, or ``JEWEL`` for the object the jewel is named after}."""
    out = {}
    for o in objects:
        jewel = jewel_of_object(o)
        out[o.name] = jewel if jewel == o.name else f"{jewel}/{o.name}"
    return out


def scene_of_selection(objects, options: SceneOptions | None = None, to_mirror=None) -> tuple[Scene, dict]:
    """The decomposition's :class:`Scene` of ``objects`` (with descendants): one part per mesh
    object; returns it and {object name: stable id}."""
    import bpy

    to_mirror = WEAR if to_mirror is None else np.asarray(to_mirror, dtype=np.float64)
    bpy.context.view_layer.update()  # world matrices of objects moved since the last update
    objects = selection_objects(objects)
    meshes = [o for o in objects if o.type == "MESH"]
    if not meshes:
        raise JewelError(
            "selection", sorted(o.name for o in objects) or "nothing", "at least one mesh object with a material"
        )
    ids = stable_ids(objects)
    hulls: dict[str, np.ndarray] = {}
    materials: dict[str, Material] = {}
    parts = []
    for o in sorted(meshes, key=lambda o: ids[o.name]):
        mats = [m for m in o.data.materials if m is not None]
        if not mats:
            raise JewelError(
                f"objects[{o.name!r}].material_slots",
                "no material",
                "a material on every exported mesh (Principled BSDF)",
            )
        if not o.data.vertices:
            raise JewelError(f"objects[{o.name!r}].data.vertices", 0, "a mesh with vertices")
        hull = hulls.get(o.data.name)
        if hull is None:  # linked duplicates share it
            co = np.empty(len(o.data.vertices) * 3, dtype=np.float64)
            o.data.vertices.foreach_get("co", co)
            hull = hulls[o.data.name] = hull_points(co.reshape(-1, 3))
        mat = mats[0]
        material = materials.get(mat.name)
        if material is None:
            material = materials[mat.name] = material_of_blender(mat)
        world = to_mirror @ np.array(o.matrix_world, dtype=np.float64)
        pts = m_to_mm(hull @ world[:3, :3].T + world[:3, 3])
        role = {"gem": "stone", "metal": "metal"}.get(material.kind, "other")
        parts.append(Part(ids[o.name], jewel_of_object(o), role, material, Geometry(pts, convex=role == "stone")))
    return Scene(parts, options or SceneOptions()), ids


def _report(scene: Scene, name: str) -> str:
    parts = [
        {
            "id": p.id,
            "jewel": p.jewel,
            "role": p.role,
            "kind": p.material.kind,
            "material": p.material.name,
            "ior": round(p.material.ior, 6),
            "transmission": round(p.material.transmission, 6),
            "abbe": None if p.material.abbe is None else round(p.material.abbe, 4),
            "metallic": round(p.material.metallic, 6),
            "bounds_mm": [[round(float(x), 4) for x in row] for row in p.geometry.bounds],
        }
        for p in scene.parts
    ]
    doc = {
        "format": SELECTION_REPORT_FORMAT,
        "version": 1,
        "name": name,
        "jewels": sorted({p.jewel for p in scene.parts}),
        "parts": parts,
    }
    return json.dumps(doc, indent=2, sort_keys=True) + "\n"


def export_selection(
    objects, out_dir, name: str, fmt: str = "glb", options: SceneOptions | None = None, xml: bool = False
):
    """Export ordinary objects (with their descendants) as ``NAME.glb`` (or ``.gltf``),
    ``NAME.passgraph.json`` (``.xml`` too if ``xml``) and ``NAME.report.json`` (a parts report: role,
    material, IOR; no catalogue weights), atomically like :func:`.gltf.export_jewel`."""
    from . import gltf

    if not isinstance(name, str) or not gltf.VARIANT_NAME.match(name):
        raise JewelError("name", name, "a file name of letters, digits, '_' and '-'")
    t0 = time.perf_counter()
    scene, ids = scene_of_selection(objects, options)
    graph = build_passgraph(scene_decomposed(scene))
    graph_json = to_json(graph, validated=True)  # build_passgraph validated it
    t1 = time.perf_counter()
    objs = selection_objects(objects)
    ctx = gltf.context_for(graph, name, [], f"{name}.passgraph.json")
    ctx.node_ids = ids
    ctx.root_extras["node_extras"] = ["id", "object"]  # see hooks._ordinary_node
    ctx.node_jewel = {o.name: jewel_of_object(o) for o in objs}
    ctx.node_role = {p.id: p.role for p in scene.parts}
    ctx.dispersion = {m.name: m.abbe for m in {p.material.name: p.material for p in scene.parts}.values() if m.abbe}
    thickness: dict[str, list[float]] = {}
    for o in objs:
        if o.type == "MESH":
            for m in o.data.materials:
                if m is not None and m.name in ctx.dispersion:
                    thickness.setdefault(m.name, []).append(float(min(o.dimensions)))
    ctx.thickness = {k: round(float(np.mean(v)), 6) or 0.001 for k, v in thickness.items()}
    gltf.collect_material_passes(ctx, objs, lambda o: ids[o.name])
    seconds = gltf.write_outputs(objs, Path(out_dir), name, fmt, [], ctx, graph, graph_json, _report(scene, name), xml)
    paths = seconds.pop("paths")
    seconds["decompose_passgraph"] = t1 - t0
    seconds["total"] = time.perf_counter() - t0
    return gltf.ExportResult(name, paths, graph, export_log(graph), seconds)


def scene_decomposed(scene: Scene):
    from ..domain.decomposition import decompose

    return decompose(scene)
