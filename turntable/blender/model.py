# SPDX-License-Identifier: GPL-3.0-or-later
"""Reconstruction outputs into Blender (bpy): a mesh object (mm -> m) with the atlas uv and the
"JM Image-Based" material, parented to a turntable Empty, and its .glb."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import numpy as np

from ...domain.errors import JewelError

CAPTURE_FOLDER = "jewel_mirror_capture"
"""Custom property of an imported image-based jewel: its reconstruction folder."""


def read_obj(path: Path):
    v, vt, faces, fuv = [], [], [], []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        p = line.split()
        if not p:
            continue
        if p[0] == "v":
            v.append([float(x) for x in p[1:4]])
        elif p[0] == "vt":
            vt.append([float(x) for x in p[1:3]])
        elif p[0] == "f":
            idx = [q.split("/") for q in p[1:4]]
            faces.append([int(q[0]) - 1 for q in idx])
            if len(idx[0]) > 1 and idx[0][1]:
                fuv.append([int(q[1]) - 1 for q in idx])
    return np.array(v), np.array(faces, int), (np.array(vt) if vt else None), (np.array(fuv, int) if fuv else None)


def import_model(folder, name: str | None = None, blend: str | None = None, steepness: float | None = None):
    """Import a reconstruction folder (``model.json``, ``hull.obj``, ``strip.png``)."""
    import bpy

    from ...nodes import ibr

    folder = Path(folder)
    mpath = folder / "model.json"
    if not mpath.is_file():
        raise JewelError("model", str(mpath), "a turntable reconstruction folder (model.json)", str(mpath))
    m = json.loads(mpath.read_text(encoding="utf-8"))
    v, f, vt, fuv = read_obj(folder / m["mesh"])
    if len(f) == 0:
        raise JewelError("mesh", str(folder / m["mesh"]), "a non-empty mesh", str(folder / m["mesh"]))
    name = name or folder.name
    me = bpy.data.meshes.new(name)
    me.from_pydata((v * 0.001).tolist(), [], f.tolist())
    if vt is not None:
        uvl = me.uv_layers.new(name="UVMap")
        loops = (fuv if fuv is not None else f).reshape(-1)
        uvl.data.foreach_set("uv", vt[loops].reshape(-1).astype(np.float32))
    me.update()
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    img = _image(folder / m["strip"])
    node = m["pass_node"]
    captures = node.get("textures", {}).get("captures")
    group = None
    if captures and node.get("camera") and node.get("capture_layout") and (folder / captures).is_file():
        depth = node["textures"].get("capture_depth")
        group = ibr.build_projective_group(
            node,
            _image(folder / captures, raw=True),
            _image(folder / depth, raw=True) if depth and (folder / depth).is_file() else None,
            strip=img,
        )
    mat = ibr.image_based_material(
        f"JM Image-Based {name}",
        m["angles"],
        m["layout"],
        img,
        blend or m.get("blend", "bezier"),
        m.get("steepness", 4.0) if steepness is None else steepness,
        group=group,
    )
    me.materials.append(mat)
    if group is not None and node["camera"].get("grow"):
        _grow(obj, node["camera"]["grow"])
    obj["jm_image_based"] = json.dumps(m["pass_node"])
    obj[CAPTURE_FOLDER] = str(folder.resolve())  # what the Mirror Preview re-imports
    return obj


GROW_MODIFIER = "JM Grown Hull"


def _grow(obj, grow: dict) -> None:
    """Draw the hull ``grow["scale"]`` times larger about ``grow["centre"]`` (mm), as the
    runtime draws it (a pixel is drawn where the hull covers it, and the outline's pixels of a
    hull carved to the silhouettes' outline lie half outside it; the silhouettes' alpha trims
    what the growth adds): a Geometry Nodes modifier, so that the mesh itself, and the glTF
    export, keep the hull as carved."""
    import bpy

    s = float(grow.get("scale", 1.0))
    c = [0.001 * float(x) for x in grow.get("centre", (0.0, 0.0, 0.0))]
    tree = bpy.data.node_groups.new(GROW_MODIFIER, "GeometryNodeTree")
    tree.interface.new_socket(name="Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket(name="Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    if hasattr(tree, "is_modifier"):
        tree.is_modifier = True
    gin, gout = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    tf = tree.nodes.new("GeometryNodeTransform")
    tf.inputs["Translation"].default_value = [ci * (1.0 - s) for ci in c]
    tf.inputs["Scale"].default_value = (s, s, s)
    tree.links.new(gin.outputs[0], tf.inputs["Geometry"])
    tree.links.new(tf.outputs[0], gout.inputs[0])
    mod = obj.modifiers.new(GROW_MODIFIER, "NODES")
    mod.node_group = tree


def _image(path: Path, raw: bool = False):
    """An image of the reconstruction folder, packed into the .blend; ``raw``: read as its
    stored values (Non-Color), as the projective group blends them."""
    import bpy

    img = bpy.data.images.load(str(path.resolve()), check_existing=False)
    if raw:
        img.colorspace_settings.name = "Non-Color"
        img.alpha_mode = "STRAIGHT"
    img.pack()
    return img


def image_based_jewel(obj):
    """The :class:`~.export.ImageBasedJewel` of an imported reconstruction (:func:`import_model`
    stored its folder), named after the object, with the blend mode and steepness its
    material has now (the designer may have changed them)."""
    from dataclasses import replace

    from ...nodes import ibr
    from ..export import load_reconstruction

    jewel = load_reconstruction(obj[CAPTURE_FOLDER], name=obj.name)
    mat = obj.active_material
    group = ibr.group_node(mat) if mat is not None and mat.node_tree else None
    if group is None:
        return jewel
    node = dict(jewel.node, steepness=float(group.inputs["Steepness"].default_value))
    mode = {v: k for k, v in ibr.MODES.items()}.get(int(round(group.inputs["Blend Mode"].default_value)))
    if mode is not None:
        node["blend"] = mode
    return replace(jewel, node=node)


@contextlib.contextmanager
def _strip_fed_to_emission(mat):
    """For the glTF exporter: the material's Emission fed by the strip's Image Texture itself.

    The exporter finds the emissive texture by searching back from the Emission's colour through
    every node and socket, and Blender's ``NodeSocket.links`` scans all the tree's links at each
    step: through the image-based group (hundreds of math nodes) that search took minutes. What
    it finds at the end is the strip; linked directly, it finds it at once and writes the same
    material. The group's link is given back after."""
    from ...nodes import ibr

    tree = mat.node_tree if mat is not None else None
    group = ibr.group_node(mat) if tree is not None else None
    emission = next((n for n in tree.nodes if n.type == "EMISSION"), None) if tree is not None else None
    strip = group.node_tree.nodes.get(ibr.STRIP_NODE) if group is not None and group.node_tree is not None else None
    if emission is None or strip is None:
        yield
        return
    tex = tree.nodes.new("ShaderNodeTexImage")
    tex.image, tex.interpolation, tex.extension = strip.image, strip.interpolation, strip.extension
    tree.links.new(tex.outputs["Color"], emission.inputs["Color"])
    try:
        yield
    finally:
        tree.nodes.remove(tex)
        tree.links.new(group.outputs["Color"], emission.inputs["Color"])


def export_glb(obj, path, node: dict | None = None) -> str:
    """Write ``obj`` (an imported image-based jewel) alone to ``path`` (.glb)."""
    import bpy

    if node is not None:
        obj["jm_image_based"] = json.dumps(node)
    # found like a modelled jewel's nodes: by extras.jewel_mirror.id (= its pass-graph draws id)
    obj["jewel_mirror"] = {"id": obj.name}
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    with _strip_fed_to_emission(obj.active_material):
        bpy.ops.export_scene.gltf(
            filepath=str(path),
            export_format="GLB",
            use_selection=True,
            export_extras=True,
            export_yup=True,
            export_apply=False,  # the hull as carved: the runtime grows it itself
        )
    return str(path)
