# SPDX-License-Identifier: GPL-3.0-or-later
"""The pass graph as a custom node tree (``JewelPassGraphTree``): visible and editable in
Blender's node editor.

* one node (``JewelPassNode``) per pass, in the graph's (topological) order, laid out in
  columns by dependency depth and rows by branch;
* one link per current-frame dependency: the writer pass's ``output`` socket to the reader's
  input socket named by the input's role (``background``, ``mask``, ``coverage``, ...);
* the parameters a designer tunes are node properties: ``blur_radius`` (blur passes),
  ``shadow_strength``, ``shadow_offset`` and ``shadow_scale`` (the composition's shadow layers),
  ``mask_threshold`` (mask passes). Everything else of the pass is kept on the node as JSON.

:func:`build_tree` makes the tree from a :class:`~jewel_mirror.domain.passgraph.PassGraph`,
:func:`graph_from_tree` reads it back (with the edited parameters, validated like any graph);
``graph_from_tree(build_tree(g))`` serialises byte-identically to ``g``. The export
(:func:`jewel_mirror.export.gltf.export_jewel`) uses a jewel's tree when one exists
(:func:`tree_for`), so an edit there changes the exported pass graph. Links are drawn from the
inputs; editing links in the editor does not change the dependencies (they follow from the
geometry), the parameters do.
"""

from __future__ import annotations

import json

import bpy

from ..domain import passgraph as pg

TREE_TYPE = "JewelPassGraphTree"
NODE_TYPE = "JewelPassNode"
SOCKET_TYPE = "JewelPassSocket"
JEWEL_KEY = "jewel"
GRAPH_KEY = "jm_graph"
KIND_COLOUR = {
    "environment_cubemap": (0.35, 0.55, 0.85),
    "colour": (0.85, 0.6, 0.3),
    "mask": (0.55, 0.55, 0.55),
    "blur": (0.45, 0.7, 0.5),
    "shadow": (0.3, 0.3, 0.3),
    "composite": (0.8, 0.35, 0.45),
}


def _q(x: float) -> float:
    return pg._q(x)


class JewelPassGraphTree(bpy.types.NodeTree):
    """Jewel Mirror's rendering passes and their dependencies"""

    bl_idname = TREE_TYPE
    bl_label = "Jewel Pass Graph"
    bl_icon = "NODETREE"


class JewelPassSocket(bpy.types.NodeSocket):
    """A pass's input or output (a render target, the video, the cube map)"""

    bl_idname = SOCKET_TYPE
    bl_label = "Pass resource"

    resource: bpy.props.StringProperty(name="Resource")

    def draw(self, context, layout, node, text):
        layout.label(text=text)

    @classmethod
    def draw_color_simple(cls):
        return (0.9, 0.8, 0.3, 1.0)


class JewelPassNode(bpy.types.Node):
    """One elementary pass"""

    bl_idname = NODE_TYPE
    bl_label = "Pass"

    pass_id: bpy.props.StringProperty(name="Pass")
    kind: bpy.props.StringProperty(name="Kind")
    branch: bpy.props.StringProperty(name="Branch")
    shader: bpy.props.StringProperty(name="Shader")
    output: bpy.props.StringProperty(name="Output")
    depth_target: bpy.props.StringProperty(name="Depth target")
    order: bpy.props.IntProperty(name="Order")
    draws_json: bpy.props.StringProperty(name="Draws (JSON)")
    inputs_json: bpy.props.StringProperty(name="Inputs (JSON)")
    params_json: bpy.props.StringProperty(name="Other parameters (JSON)")
    blur_radius: bpy.props.FloatProperty(
        name="Blur radius", min=0.0, soft_max=32.0, subtype="PIXEL", description="Mask blur radius in pixels"
    )
    shadow_strength: bpy.props.FloatProperty(name="Shadow strength", min=0.0, max=1.0)
    shadow_offset: bpy.props.FloatVectorProperty(
        name="Shadow offset", size=2, description="Shift in screen fractions (x right, y up)"
    )
    shadow_scale: bpy.props.FloatProperty(name="Shadow scale", min=0.0, soft_max=2.0)
    mask_threshold: bpy.props.FloatProperty(name="Mask threshold", min=0.0, max=1.0)

    @classmethod
    def poll(cls, ntree):
        return ntree.bl_idname == TREE_TYPE

    def draw_buttons(self, context, layout):
        layout.label(text=f"{self.kind}: {self.shader}")
        if self.kind == "blur":
            layout.prop(self, "blur_radius")
        elif self.kind == "mask":
            layout.prop(self, "mask_threshold")
        elif self.kind == "composite" and json.loads(self.params_json or "{}").get("shadows"):
            layout.prop(self, "shadow_strength")
            layout.prop(self, "shadow_offset")
            layout.prop(self, "shadow_scale")
        draws = json.loads(self.draws_json or "[]")
        if draws:
            layout.label(text=", ".join(draws[:3]) + (f" (+{len(draws) - 3})" if len(draws) > 3 else ""))

    def draw_label(self):
        return self.pass_id


CLASSES = (JewelPassGraphTree, JewelPassSocket, JewelPassNode)


# --------------------------------------------------------------------------------------------
def tree_name(jewel: str) -> str:
    return f"JM Passes {jewel}"


def tree_for(jewel: str):
    """The pass-graph tree of a jewel, or None."""
    for tree in bpy.data.node_groups:
        if tree.bl_idname == TREE_TYPE and tree.get(JEWEL_KEY) == jewel:
            return tree
    return None


def build_tree(graph: pg.PassGraph, jewel: str, tree=None):
    """A node tree showing ``graph`` (replacing the content of ``tree`` if given)."""
    data = pg.to_dict(graph)
    if tree is None:
        tree = tree_for(jewel) or bpy.data.node_groups.new(tree_name(jewel), TREE_TYPE)
    tree.nodes.clear()
    tree[JEWEL_KEY] = jewel
    rest = {k: v for k, v in data.items() if k != "passes"}
    tree[GRAPH_KEY] = json.dumps(rest, sort_keys=True)
    writer = graph.writer()
    column: dict[str, int] = {}
    rows: dict[int, int] = {}
    nodes = {}
    for i, (p, raw) in enumerate(zip(graph.passes, data["passes"])):
        node = tree.nodes.new(NODE_TYPE)
        node.name = p.id
        node.pass_id, node.kind, node.branch, node.shader = p.id, p.kind, p.branch, p.shader
        node.output, node.depth_target, node.order = p.output, p.depth, i
        node.draws_json = json.dumps(raw["draws"])
        node.inputs_json = json.dumps(raw["inputs"], sort_keys=True)
        params = dict(raw["params"])
        if p.kind == "blur":
            node.blur_radius = params.pop("radius_px")
        elif p.kind == "mask":
            node.mask_threshold = params.pop("threshold")
        elif p.kind == "composite" and params.get("shadows"):
            first = params["shadows"][0]
            node.shadow_strength, node.shadow_scale = first["strength"], first["scale"]
            node.shadow_offset = first["offset"]
        node.params_json = json.dumps(params, sort_keys=True)
        node.use_custom_color = True
        node.color = KIND_COLOUR.get(p.kind, (0.5, 0.5, 0.5))
        node.width = 220
        seen_roles = set()
        for inp in p.inputs:
            if inp.frame != "current" or inp.resource not in writer:
                continue
            label = f"{inp.role}: {inp.resource}"
            if label in seen_roles:
                continue
            seen_roles.add(label)
            sock = node.inputs.new(SOCKET_TYPE, label)
            sock.resource = inp.resource
        out = node.outputs.new(SOCKET_TYPE, p.output)
        out.resource = p.output
        preds = [
            graph.passes[writer[inp.resource]].id
            for inp in p.inputs
            if inp.frame == "current" and inp.resource in writer
        ]
        column[p.id] = 1 + max((column[q] for q in preds), default=-1)
        row = rows.get(column[p.id], 0)
        rows[column[p.id]] = row + 1
        node.location = (column[p.id] * 300.0, -row * 220.0)
        nodes[p.id] = node
    by_output = {n.output: n for n in nodes.values()}
    by_output.update({n.depth_target: n for n in nodes.values() if n.depth_target})
    for node in nodes.values():
        for sock in node.inputs:
            src = by_output.get(sock.resource)
            if src is not None:
                tree.links.new(src.outputs[0], sock)
    return tree


def graph_from_tree(tree) -> pg.PassGraph:
    """The pass graph a tree describes, with its nodes' (edited) parameters; validated."""
    data = json.loads(tree[GRAPH_KEY])
    passes = []
    for node in sorted((n for n in tree.nodes if n.bl_idname == NODE_TYPE), key=lambda n: n.order):
        params = json.loads(node.params_json or "{}")
        if node.kind == "blur":
            params["radius_px"] = _q(node.blur_radius)
        elif node.kind == "mask":
            params["threshold"] = _q(node.mask_threshold)
        elif node.kind == "composite" and params.get("shadows"):
            for s in params["shadows"]:
                s["strength"], s["scale"] = _q(node.shadow_strength), _q(node.shadow_scale)
                s["offset"] = [_q(node.shadow_offset[0]), _q(node.shadow_offset[1])]
        passes.append(
            {
                "id": node.pass_id,
                "kind": node.kind,
                "branch": node.branch,
                "inputs": json.loads(node.inputs_json or "[]"),
                "draws": json.loads(node.draws_json or "[]"),
                "shader": node.shader,
                "params": params,
                "output": node.output,
                "depth": node.depth_target,
            }
        )
    data["passes"] = passes
    return pg.from_dict(data)
