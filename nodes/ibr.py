# SPDX-License-Identifier: GPL-3.0-or-later
"""The "JM Image-Based" shader node group: view-dependent blending of turntable captures.

**View angle.** A Vector Transform node converts the camera's own origin (point (0, 0, 0) from
Camera to Object space) into the jewel object's space: that is the object-to-camera direction,
one value per object (not per pixel), so an object turned exactly to a capture angle shows that
capture exactly. With the capture convention (at angle ``a`` the jewel is turned by ``+a`` about
its Z axis and the camera looks from -Y) the angle is ``atan2(-x, -y)`` in degrees.
``Use Override`` / ``Angle Override`` replace it (scripts, tests, drivers).

**Two nearest captures.** The group bakes the capture angles ``A_0 < ... < A_{N-1}`` (uneven
steps allowed): the clamped angle ``c`` counts ``f = sum_{i=1}^{N-2} [c >= A_i]``; ``alpha_f`` and
``alpha_c`` are accumulated the same way, ``t = (c - alpha_f) / (alpha_c - alpha_f)``. Equal to
``A_k`` gives ``t = 0`` on tile ``k`` (or ``t = 1`` on the last one): that view exactly; beyond the
range it clamps.

**Textures.** Two Image Texture nodes sample the strip (:mod:`jewel_mirror.turntable.textures`
layout) at the atlas UV moved into tiles ``f`` and ``f + 1``.

**Blend** (group inputs, so they show on the material as its properties): ``Blend Mode`` 0
nearest, 1 linear, 2 Bezier; ``Steepness``: ``s = clamp(Steepness * |g_f - g_c|)`` on the grey
levels (Rec. 709 weights, on the linear colours Blender samples), weight
``w = 3k t(1-t)^2 + 3(1-k) t^2(1-t) + t^3``, ``k = (1 - s) / 3`` - the same formula as
:func:`jewel_mirror.turntable.blending.bezier_weight`. Outputs: ``Color``, ``Weight``, ``Angle``,
``Alpha`` (the two views' silhouettes from the strip's alpha, blended with the same weight: the
material is transparent where the conservative hull reaches beyond what the captures saw).

The per-view texture coordinates are the hull warp of
:func:`jewel_mirror.turntable.blending.warped_pair` (each tile is its capture projected onto
the hull); the residual optical-flow alignment and the per-pixel choice among hypotheses of
:func:`jewel_mirror.turntable.blending.render_view` are not in this real-time group (the
offline renderer and the benchmark use them).
"""

from __future__ import annotations

import math

import bpy

from ..addon import compat

GROUP = "JM Image-Based"
MODES = {"nearest": 0, "linear": 1, "bezier": 2}


def _math(nodes, links, op, a, b=None, c=None, clamp=False):
    n = nodes.new("ShaderNodeMath")
    n.operation = op
    n.use_clamp = clamp
    for k, v in enumerate((a, b, c)):
        if v is None:
            continue
        if isinstance(v, (int, float)):
            n.inputs[k].default_value = float(v)
        else:
            links.new(v, n.inputs[k])
    return n.outputs[0]


def build_group(angles, layout: dict, image, name: str = GROUP) -> bpy.types.ShaderNodeTree:
    """A new node group for these capture angles and this strip image."""
    A = [float(a) for a in angles]
    N = len(A)
    g = bpy.data.node_groups.new(name, "ShaderNodeTree")
    g["jm_capture_angles"] = A
    iface = g.interface
    s = iface.new_socket(name="Blend Mode", in_out="INPUT", socket_type="NodeSocketFloat")
    s.default_value, s.min_value, s.max_value = 2.0, 0.0, 2.0
    s = iface.new_socket(name="Steepness", in_out="INPUT", socket_type="NodeSocketFloat")
    s.default_value, s.min_value, s.max_value = 4.0, 0.0, 100.0
    s = iface.new_socket(name="Use Override", in_out="INPUT", socket_type="NodeSocketFloat")
    s.default_value, s.min_value, s.max_value = 0.0, 0.0, 1.0
    iface.new_socket(name="Angle Override", in_out="INPUT", socket_type="NodeSocketFloat")
    iface.new_socket(name="Color", in_out="OUTPUT", socket_type="NodeSocketColor")
    iface.new_socket(name="Weight", in_out="OUTPUT", socket_type="NodeSocketFloat")
    iface.new_socket(name="Angle", in_out="OUTPUT", socket_type="NodeSocketFloat")
    iface.new_socket(name="Alpha", in_out="OUTPUT", socket_type="NodeSocketFloat")
    nodes, links = g.nodes, g.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    vt = nodes.new("ShaderNodeVectorTransform")
    vt.vector_type, vt.convert_from, vt.convert_to = "POINT", "CAMERA", "OBJECT"
    vt.inputs[0].default_value = (0.0, 0.0, 0.0)
    sep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(vt.outputs[0], sep.inputs[0])
    nx = _math(nodes, links, "MULTIPLY", sep.outputs[0], -1.0)
    ny = _math(nodes, links, "MULTIPLY", sep.outputs[1], -1.0)
    auto = _math(nodes, links, "MULTIPLY", _math(nodes, links, "ARCTAN2", nx, ny), 180.0 / math.pi)
    diff = _math(nodes, links, "SUBTRACT", gin.outputs["Angle Override"], auto)
    theta = _math(nodes, links, "MULTIPLY_ADD", gin.outputs["Use Override"], diff, auto)
    c = _math(nodes, links, "MINIMUM", _math(nodes, links, "MAXIMUM", theta, A[0]), A[-1])
    f, af, ac = 0.0, A[0], A[1] if N > 1 else A[0]
    eps = 1e-4
    for i in range(1, N - 1):
        gi = _math(nodes, links, "GREATER_THAN", c, A[i] - eps)
        f = _math(nodes, links, "ADD", gi, f)
        af = _math(nodes, links, "MULTIPLY_ADD", gi, A[i] - A[i - 1], af)
        ac = _math(nodes, links, "MULTIPLY_ADD", gi, A[i + 1] - A[i], ac)
    if N > 1:
        span = _math(nodes, links, "MAXIMUM", _math(nodes, links, "SUBTRACT", ac, af), 1e-6)
        t = _math(nodes, links, "DIVIDE", _math(nodes, links, "SUBTRACT", c, af), span, clamp=True)
        kc = _math(nodes, links, "ADD", f, 1.0)
    else:
        t, kc = 0.0, 0.0
    uvn = nodes.new("ShaderNodeUVMap")
    usep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(uvn.outputs[0], usep.inputs[0])
    cols, rows = float(layout["cols"]), float(layout["rows"])
    samples, alphas = [], []
    for k in (f, kc):
        col = _math(nodes, links, "FLOOR", _math(nodes, links, "MODULO", k, cols))
        row = _math(nodes, links, "FLOOR", _math(nodes, links, "DIVIDE", k, cols))
        U = _math(nodes, links, "DIVIDE", _math(nodes, links, "ADD", col, usep.outputs[0]), cols)
        V = _math(
            nodes,
            links,
            "SUBTRACT",
            1.0,
            _math(
                nodes,
                links,
                "DIVIDE",
                _math(nodes, links, "SUBTRACT", _math(nodes, links, "ADD", row, 1.0), usep.outputs[1]),
                rows,
            ),
        )
        comb = nodes.new("ShaderNodeCombineXYZ")
        links.new(U, comb.inputs[0])
        links.new(V, comb.inputs[1])
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = image
        tex.interpolation = "Linear"
        tex.extension = "EXTEND"
        links.new(comb.outputs[0], tex.inputs[0])
        samples.append(tex.outputs["Color"])
        alphas.append(tex.outputs["Alpha"])
    dv = nodes.new("ShaderNodeVectorMath")
    dv.operation = "SUBTRACT"
    links.new(samples[0], dv.inputs[0])
    links.new(samples[1], dv.inputs[1])
    dot = nodes.new("ShaderNodeVectorMath")
    dot.operation = "DOT_PRODUCT"
    links.new(dv.outputs[0], dot.inputs[0])
    dot.inputs[1].default_value = (0.2126, 0.7152, 0.0722)
    sgrey = _math(
        nodes,
        links,
        "MULTIPLY",
        _math(nodes, links, "ABSOLUTE", dot.outputs["Value"]),
        gin.outputs["Steepness"],
        clamp=True,
    )
    kk = _math(nodes, links, "DIVIDE", _math(nodes, links, "SUBTRACT", 1.0, sgrey), 3.0)
    u = _math(nodes, links, "SUBTRACT", 1.0, t)
    t2 = _math(nodes, links, "MULTIPLY", t, t)
    u2 = _math(nodes, links, "MULTIPLY", u, u)
    term1 = _math(
        nodes, links, "MULTIPLY", _math(nodes, links, "MULTIPLY", kk, 3.0), _math(nodes, links, "MULTIPLY", t, u2)
    )
    one_minus_k = _math(nodes, links, "SUBTRACT", 1.0, kk)
    term2 = _math(
        nodes,
        links,
        "MULTIPLY",
        _math(nodes, links, "MULTIPLY", one_minus_k, 3.0),
        _math(nodes, links, "MULTIPLY", t2, u),
    )
    w_bez = _math(nodes, links, "ADD", _math(nodes, links, "ADD", term1, term2), _math(nodes, links, "MULTIPLY", t2, t))
    w_near = _math(nodes, links, "GREATER_THAN", t, 0.5 - 1e-7)
    mode = gin.outputs["Blend Mode"]
    is_lin = _math(nodes, links, "GREATER_THAN", mode, 0.5)
    is_bez = _math(nodes, links, "GREATER_THAN", mode, 1.5)
    w1 = _math(nodes, links, "MULTIPLY_ADD", is_lin, _math(nodes, links, "SUBTRACT", t, w_near), w_near)
    w = _math(nodes, links, "MULTIPLY_ADD", is_bez, _math(nodes, links, "SUBTRACT", w_bez, w1), w1, clamp=True)
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    links.new(w, mix.inputs["Factor"])
    links.new(samples[0], mix.inputs[6])
    links.new(samples[1], mix.inputs[7])
    links.new(mix.outputs[2], gout.inputs["Color"])
    links.new(w, gout.inputs["Weight"])
    links.new(c, gout.inputs["Angle"])
    # the two views' silhouettes (the strip's alpha; 1 without one), blended with the same weight
    alpha = _math(
        nodes, links, "MULTIPLY_ADD", w, _math(nodes, links, "SUBTRACT", alphas[1], alphas[0]), alphas[0], clamp=True
    )
    links.new(alpha, gout.inputs["Alpha"])
    return g


def image_based_material(name, angles, layout, image, blend="bezier", steepness=4.0):
    """A material: the group's colour as emission (the captures already hold the lighting),
    transparent by the group's alpha (the views' silhouettes, where the strip has them);
    ``Blend Mode`` and ``Steepness`` are the group node's inputs on the material."""
    group = build_group(angles, layout, image)
    mat = bpy.data.materials.new(name)
    compat.use_nodes(mat)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    gn = nodes.new("ShaderNodeGroup")
    gn.node_tree = group
    gn.name = gn.label = GROUP
    gn.inputs["Blend Mode"].default_value = float(MODES[blend])
    gn.inputs["Steepness"].default_value = float(steepness)
    em = nodes.new("ShaderNodeEmission")
    clear = nodes.new("ShaderNodeBsdfTransparent")
    cut = nodes.new("ShaderNodeMixShader")  # transparent where neither view saw the jewel
    out = nodes.new("ShaderNodeOutputMaterial")
    links.new(gn.outputs["Color"], em.inputs["Color"])
    links.new(gn.outputs["Alpha"], cut.inputs["Fac"])
    links.new(clear.outputs[0], cut.inputs[1])
    links.new(em.outputs[0], cut.inputs[2])
    links.new(cut.outputs[0], out.inputs["Surface"])
    if hasattr(mat, "surface_render_method"):  # EEVEE (4.2+): blended, not cut at 0.5
        mat.surface_render_method = "BLENDED"
    mat["jm_capture_angles"] = [float(a) for a in angles]
    return mat


def group_node(mat):
    return mat.node_tree.nodes.get(GROUP)
