# SPDX-License-Identifier: GPL-3.0-or-later
"""Gem and metal materials as shared shader node groups.

Two node groups carry the physics, every material is a thin instance of one of them:

* ``JM Gem``: Principled BSDF with full transmission, the stone's IOR and body colour, plus a
  Volume Absorption for coloured stones. The dispersion has no shader input in Blender 4.5; it is
  kept on the material (``Material.jewel_material.abbe`` / ``dispersion_bg``) because the
  export (KHR_materials_dispersion) and the per-channel reference renders need it.
* ``JM Metal``: Metallic BSDF with the physical-conductor Fresnel (complex IOR n + ik at R, G,
  B from the metal catalogue). A Blender without the Metallic BSDF (4.2; feature
  ``metallic_bsdf`` of :mod:`jewel_mirror.addon.compat`) gets the Principled BSDF's metallic
  lobe instead, Hoffman's F82 tint model: base colour = the catalogue's normal-incidence
  reflectance F0, Specular Tint = its F82 tint (both computed from n, k), through two more
  group inputs (``Base Colour``, ``F82 Tint``).

One material per catalogue entry (``JM Gem diamond``, ``JM Metal yellow_gold_18k``) is shared by
every part that uses it.

Every material also carries its **glTF form** (:func:`gltf_form`): Blender's glTF exporter does
not look into group nodes and reads the material's *active* output, so a Principled BSDF
(``JM glTF``: gem: transmission 1, the stone's IOR and colour, roughness 0; metal: metallic 1,
base colour = the catalogue's normal-incidence reflectance F0, the material's roughness) feeds
the active output ``JM glTF Output`` (target All), while Cycles and EEVEE each render the group
through an output of their own (targets Cycles and EEVEE: an engine takes the output of its own
target before one for All). Any glTF export of our jewels (ours, or a plain File > Export)
then writes transmission and IOR from it; nothing is added to or removed from the material
during an export (that re-evaluated the shading of every object using it, every time).
"""

from __future__ import annotations

import bpy

from ..addon import compat

GEM_GROUP = "JM Gem"
GLTF_NODE = "JM glTF"
"""The Principled BSDF of a material's glTF form."""
GLTF_OUTPUT = "JM glTF Output"
RENDER_TARGETS = ("CYCLES", "EEVEE")
_BELOW = {"CYCLES": 180, "EEVEE": 360}
"""Where each engine's own output goes in the node editor: below the output it copies."""
METAL_GROUP = "JM Metal"
MATERIAL_PREFIX = {"gem": "JM Gem ", "metal": "JM Metal "}


def _socket(group, name, in_out, socket_type, default=None, minimum=None, maximum=None):
    sock = group.interface.new_socket(name=name, in_out=in_out, socket_type=socket_type)
    if default is not None:
        sock.default_value = default
    if minimum is not None:
        sock.min_value = minimum
    if maximum is not None:
        sock.max_value = maximum
    return sock


def ensure_gem_group() -> bpy.types.ShaderNodeTree:
    group = bpy.data.node_groups.get(GEM_GROUP)
    if group is not None:
        return group
    group = bpy.data.node_groups.new(GEM_GROUP, "ShaderNodeTree")
    _socket(group, "Colour", "INPUT", "NodeSocketColor", (1.0, 1.0, 1.0, 1.0))
    _socket(group, "IOR", "INPUT", "NodeSocketFloat", 2.417, 1.0, 4.0)
    _socket(group, "Roughness", "INPUT", "NodeSocketFloat", 0.0, 0.0, 1.0)
    _socket(group, "Absorption Colour", "INPUT", "NodeSocketColor", (1.0, 1.0, 1.0, 1.0))
    _socket(group, "Absorption Density", "INPUT", "NodeSocketFloat", 0.0, 0.0, 1.0e6)
    _socket(group, "Surface", "OUTPUT", "NodeSocketShader")
    _socket(group, "Volume", "OUTPUT", "NodeSocketShader")
    nodes, links = group.nodes, group.links
    inp = nodes.new("NodeGroupInput")
    out = nodes.new("NodeGroupOutput")
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Transmission Weight"].default_value = 1.0
    bsdf.inputs["Metallic"].default_value = 0.0
    absorb = nodes.new("ShaderNodeVolumeAbsorption")
    links.new(inp.outputs["Colour"], bsdf.inputs["Base Color"])
    links.new(inp.outputs["IOR"], bsdf.inputs["IOR"])
    links.new(inp.outputs["Roughness"], bsdf.inputs["Roughness"])
    links.new(inp.outputs["Absorption Colour"], absorb.inputs["Color"])
    links.new(inp.outputs["Absorption Density"], absorb.inputs["Density"])
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    links.new(absorb.outputs["Volume"], out.inputs["Volume"])
    inp.location, bsdf.location, absorb.location, out.location = (-400, 0), (0, 100), (0, -300), (300, 0)
    return group


def ensure_metal_group() -> bpy.types.ShaderNodeTree:
    group = bpy.data.node_groups.get(METAL_GROUP)
    if group is not None:
        return group
    group = bpy.data.node_groups.new(METAL_GROUP, "ShaderNodeTree")
    _socket(group, "IOR", "INPUT", "NodeSocketVector", (0.18, 0.42, 1.37))
    _socket(group, "Extinction", "INPUT", "NodeSocketVector", (3.42, 2.35, 1.77))
    _socket(group, "Roughness", "INPUT", "NodeSocketFloat", 0.08, 0.0, 1.0)
    conductor = compat.has("metallic_bsdf")
    if not conductor:
        compat.notice("metallic_bsdf")
        _socket(group, "Base Colour", "INPUT", "NodeSocketColor", (0.94, 0.78, 0.45, 1.0))
        _socket(group, "F82 Tint", "INPUT", "NodeSocketColor", (1.0, 1.0, 1.0, 1.0))
    _socket(group, "Surface", "OUTPUT", "NodeSocketShader")
    nodes, links = group.nodes, group.links
    inp = nodes.new("NodeGroupInput")
    out = nodes.new("NodeGroupOutput")
    if conductor:
        bsdf = nodes.new("ShaderNodeBsdfMetallic")
        bsdf.fresnel_type = "PHYSICAL_CONDUCTOR"
        links.new(inp.outputs["IOR"], bsdf.inputs["IOR"])
        links.new(inp.outputs["Extinction"], bsdf.inputs["Extinction"])
    else:  # the F82 tint model of the same metal (see the module doc)
        bsdf = nodes.new("ShaderNodeBsdfPrincipled")
        bsdf.inputs["Metallic"].default_value = 1.0
        links.new(inp.outputs["Base Colour"], bsdf.inputs["Base Color"])
        links.new(inp.outputs["F82 Tint"], bsdf.inputs["Specular Tint"])
    links.new(inp.outputs["Roughness"], bsdf.inputs["Roughness"])
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    inp.location, bsdf.location, out.location = (-400, 0), (0, 0), (300, 0)
    return group


def _material(name: str, group: bpy.types.ShaderNodeTree) -> tuple[bpy.types.Material, bpy.types.Node]:
    mat = bpy.data.materials.get(name)
    if mat is None:
        mat = bpy.data.materials.new(name)
    compat.use_nodes(mat)
    tree = mat.node_tree
    tree.nodes.clear()
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    node.name = "Jewel Mirror"
    out = tree.nodes.new("ShaderNodeOutputMaterial")  # one for All: see gltf_form
    out.location = (300, 0)
    tree.links.new(node.outputs["Surface"], out.inputs["Surface"])
    if "Volume" in node.outputs:
        tree.links.new(node.outputs["Volume"], out.inputs["Volume"])
    return mat, node


def _existing(name: str, key: str):
    """The material ``name`` if it is already our material of catalogue entry ``key``."""
    mat = bpy.data.materials.get(name)
    if (
        mat is not None
        and mat.node_tree is not None
        and "Jewel Mirror" in mat.node_tree.nodes
        and mat.jewel_material.key == key
    ):
        return mat
    return None


def _render_outputs(nt) -> None:
    """Give Cycles and EEVEE each a Material Output of its own target, rendering what it renders
    now (its links and values copied from the output it uses, when that one serves All)."""
    for target in RENDER_TARGETS:
        current = nt.get_output_node(target)
        if current is None or current.target == target:
            continue
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        out.name = out.label = f"JM {target.title()} Output"
        out.target = target
        out.location = (current.location[0], current.location[1] - _BELOW[target])
        for sock in current.inputs:
            for link in sock.links:
                nt.links.new(link.from_socket, out.inputs[sock.name])
            if hasattr(sock, "default_value") and not sock.is_linked:
                out.inputs[sock.name].default_value = sock.default_value


def _gltf_values(mat) -> dict[str, object]:
    """The glTF form's Principled BSDF inputs for our material ``mat``."""
    from ..domain import catalogue

    props = mat.jewel_material
    if props.kind == "gem":
        stone = catalogue.stone(props.key)
        return {
            "Base Color": (*map(float, stone.colour), 1.0),
            "Metallic": 0.0,
            "Roughness": 0.0,
            "IOR": float(stone.ior),
            "Transmission Weight": 1.0,
        }
    metal = catalogue.metal(props.key)
    return {"Base Color": (*map(float, metal.base_colour), 1.0), "Metallic": 1.0, "Roughness": float(mat.roughness)}


def gltf_form(mat):
    """The Principled BSDF of our material ``mat``'s glTF form (see the module doc), its inputs
    brought up to date (only those that changed are set: a set value re-evaluates the shading).
    A material without one (made before the form existed) gets it here: each engine keeps what
    it renders through an output of its own target, and the output it rendered through
    becomes the active ``JM glTF Output``. None for a material that is not ours."""
    if (
        mat is None
        or mat.jewel_material.kind not in ("gem", "metal")
        or not compat.uses_nodes(mat)
        or mat.node_tree is None
    ):
        return None
    nt = mat.node_tree
    bsdf = nt.nodes.get(GLTF_NODE)
    if bsdf is None:
        _render_outputs(nt)
        out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial" and n.target == "ALL"), None)
        if out is None:
            out = nt.nodes.new("ShaderNodeOutputMaterial")
        out.name = out.label = GLTF_OUTPUT
        for sock in out.inputs:
            for link in list(sock.links):
                nt.links.remove(link)
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        bsdf.name = bsdf.label = GLTF_NODE
        bsdf.location = (out.location[0] - 300, out.location[1] + 400)
        out.location = (out.location[0], out.location[1] + 400)
        nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
        for n in nt.nodes:
            if n.bl_idname == "ShaderNodeOutputMaterial":
                n.is_active_output = n == out  # wrappers differ: compare the nodes
    for name, value in _gltf_values(mat).items():
        sock = bsdf.inputs[name]
        current = sock.default_value
        pairs = zip(current, value) if isinstance(value, tuple) else ((current, value),)
        if any(abs(a - b) > 1e-6 for a, b in pairs):  # the socket holds single precision
            sock.default_value = value
    return bsdf


def gem_material(key: str, refresh: bool = False) -> bpy.types.Material:
    """The shared material of catalogue stone ``key`` (created, or rebuilt if ``refresh``)."""
    from ..domain import catalogue

    if not refresh and (mat := _existing(MATERIAL_PREFIX["gem"] + key, key)) is not None:
        return mat
    stone = catalogue.stone(key)
    mat, node = _material(MATERIAL_PREFIX["gem"] + key, ensure_gem_group())
    colour = (*stone.colour, 1.0)
    node.inputs["Colour"].default_value = colour
    node.inputs["IOR"].default_value = stone.ior
    node.inputs["Absorption Colour"].default_value = (*stone.absorption.colour, 1.0)
    # The catalogue gives the density per millimetre of path; Blender scenes are in metres.
    node.inputs["Absorption Density"].default_value = stone.absorption.density_per_m
    mat.diffuse_color = colour
    # EEVEE: refraction needs raytracing and a thickness; stones are solids.
    mat.use_raytrace_refraction = True
    mat.surface_render_method = "DITHERED"
    mat.thickness_mode = "SLAB"
    props = mat.jewel_material
    props.kind, props.key, props.ior = "gem", key, stone.ior
    props.abbe, props.dispersion_bg = stone.abbe, stone.dispersion_bg
    props.density = stone.density
    gltf_form(mat)
    return mat


def metal_material(key: str, refresh: bool = False) -> bpy.types.Material:
    """The shared material of catalogue metal ``key`` (created, or rebuilt if ``refresh``)."""
    from ..domain import catalogue

    if not refresh and (mat := _existing(MATERIAL_PREFIX["metal"] + key, key)) is not None:
        return mat
    metal = catalogue.metal(key)
    mat, node = _material(MATERIAL_PREFIX["metal"] + key, ensure_metal_group())
    node.inputs["IOR"].default_value = tuple(metal.n)
    node.inputs["Extinction"].default_value = tuple(metal.k)
    if "F82 Tint" in node.inputs:  # a Blender without the Metallic BSDF (ensure_metal_group)
        node.inputs["Base Colour"].default_value = (*metal.base_colour, 1.0)
        node.inputs["F82 Tint"].default_value = (*metal.f82_tint, 1.0)
    mat.diffuse_color = (*metal.base_colour, 1.0)
    mat.metallic = 1.0
    mat.roughness = 0.08
    props = mat.jewel_material
    props.kind, props.key, props.density = "metal", key, metal.density
    props.base_colour, props.edge_tint = metal.base_colour, metal.edge_tint
    gltf_form(mat)
    return mat


def material_for(role: str, key: str) -> bpy.types.Material:
    return gem_material(key) if role == "stone" else metal_material(key)


def principled_bsdf(mat):
    """The Principled BSDF feeding the active material output's surface, or any one."""
    if mat is None or not compat.uses_nodes(mat) or mat.node_tree is None:
        return None
    nodes = mat.node_tree.nodes
    outputs = [n for n in nodes if n.type == "OUTPUT_MATERIAL"]
    outputs.sort(key=lambda n: not n.is_active_output)
    for out in outputs:
        links = out.inputs["Surface"].links
        if links and links[0].from_node.type == "BSDF_PRINCIPLED":
            return links[0].from_node
    return next((n for n in nodes if n.type == "BSDF_PRINCIPLED"), None)
