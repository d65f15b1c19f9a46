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

**Textures.** Two kinds of group, the same interface. :func:`build_projective_group` (a
reconstruction with its captures strip, ``captures.png``) is the runtime's image-based pass
(``runtime/src/imagebased.js``, the paper's GPU method) in shader nodes: the shaded point's
object coordinates (the hull in mm) are turned by ``alpha_f`` and ``alpha_c`` about Z, taken
through the rig and the intrinsics to capture pixels, and the two captures are read there in
tiles ``f`` and ``f + 1`` (as stored: Non-Color; bilinear between the four nearest texels read
with Closest, as the runtime's sampler reads them - EEVEE's own Linear read picks a mip level
from the coordinates' derivatives and reads these lookups blurred; the blend is taken on the
captures' sRGB values as the runtime and the Python reference take it, and made linear at the
end); the hull's depth
per capture (``capture_depth.png``, Closest) says which capture sees the point (one that does
not takes the other's sample); per pixel the raw pair, the two captures where the rig's camera
at the view angle itself sees the point, is weighted against the projected pair by their
agreement over five taps (nearest texels), ``exp(-(e - min e) / 20)``. The view angle subtracts the rig's own
azimuth (a rig with offset). :func:`build_group` (an older folder without the captures) samples
the view strip (:mod:`jewel_mirror.turntable.textures` layout) at the atlas UV moved into tiles
``f`` and ``f + 1``.

**Blend** (group inputs, so they show on the material as its properties): ``Blend Mode`` 0
nearest, 1 linear, 2 Bezier; ``Steepness``: ``s = clamp(Steepness * |g_f - g_c|)`` on the grey
levels (Rec. 709 weights, on the linear colours Blender samples), weight
``w = 3k t(1-t)^2 + 3(1-k) t^2(1-t) + t^3``, ``k = (1 - s) / 3`` - the same formula as
:func:`jewel_mirror.turntable.blending.bezier_weight`. Outputs: ``Color``, ``Weight``, ``Angle``,
``Alpha`` (the two views' silhouettes from the strip's alpha, blended with the same weight: the
material is transparent where the conservative hull reaches beyond what the captures saw).

The residual optical-flow alignment and the per-pixel choice among hypotheses of
:func:`jewel_mirror.turntable.blending.render_view` are in neither group nor in the runtime
(the offline renderer and the benchmark use them).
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


def _clamp(nodes, links, x, lo, hi):
    """``x`` clamped to [``lo``, ``hi``]."""
    return _math(nodes, links, "MINIMUM", _math(nodes, links, "MAXIMUM", x, lo), hi)


def _cell(nodes, links, k, cols: float):
    """Column and row of tile ``k`` in an atlas ``cols`` tiles wide (row by row)."""
    col = _math(nodes, links, "FLOOR", _math(nodes, links, "MODULO", k, cols))
    return col, _math(nodes, links, "FLOOR", _math(nodes, links, "DIVIDE", k, cols))


def _atlas_uv(nodes, links, cell, sx, sy, cols: float, rows: float):
    """Blender's image coordinates of the fractions ``sx``, ``sy`` (from the tile's top left)
    in tile ``cell`` (column, row) of an atlas of ``cols`` x ``rows`` tiles."""
    col, row = cell
    U = _math(nodes, links, "DIVIDE", _math(nodes, links, "ADD", col, sx), cols)
    V = _math(nodes, links, "SUBTRACT", 1.0, _math(nodes, links, "DIVIDE", _math(nodes, links, "ADD", row, sy), rows))
    return _vector(nodes, links, U, V)


def _interface(g) -> None:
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


def _pick(nodes, links, gin, A, azimuth0: float = 0.0):
    """The view angle (the camera's azimuth in the object's frame less the rig's own,
    ``azimuth0``, or the override) clamped to the captures' range, ``c``; the captures below and
    above it, ``f`` and ``kc``, at ``af`` and ``ac`` degrees; ``t`` between them."""
    N = len(A)
    vt = nodes.new("ShaderNodeVectorTransform")
    vt.vector_type, vt.convert_from, vt.convert_to = "POINT", "CAMERA", "OBJECT"
    vt.inputs[0].default_value = (0.0, 0.0, 0.0)
    sep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(vt.outputs[0], sep.inputs[0])
    nx = _math(nodes, links, "MULTIPLY", sep.outputs[0], -1.0)
    ny = _math(nodes, links, "MULTIPLY", sep.outputs[1], -1.0)
    auto = _math(nodes, links, "MULTIPLY", _math(nodes, links, "ARCTAN2", nx, ny), 180.0 / math.pi)
    if azimuth0:  # wrapped to (-180, 180] like the runtime's
        auto = _math(
            nodes, links, "SUBTRACT", _math(nodes, links, "WRAP", auto, 180.0 + azimuth0, -180.0 + azimuth0), azimuth0
        )
    diff = _math(nodes, links, "SUBTRACT", gin.outputs["Angle Override"], auto)
    theta = _math(nodes, links, "MULTIPLY_ADD", gin.outputs["Use Override"], diff, auto)
    c = _clamp(nodes, links, theta, A[0], A[-1])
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
    return c, f, kc, af, ac, t


def _vector_math(nodes, links, op, a, b=None):
    """A Vector Math node's output (``Value`` for a dot product); ``b`` a socket or a constant."""
    n = nodes.new("ShaderNodeVectorMath")
    n.operation = op
    links.new(a, n.inputs[0])
    if isinstance(b, tuple):
        n.inputs[1].default_value = b
    elif b is not None:
        links.new(b, n.inputs[1])
    return n.outputs["Value" if op == "DOT_PRODUCT" else "Vector"]


def _grey_difference(nodes, links, a, b):
    """``|lum709(a - b)|`` of two colour sockets."""
    d = _vector_math(nodes, links, "SUBTRACT", a, b)
    return _math(nodes, links, "ABSOLUTE", _vector_math(nodes, links, "DOT_PRODUCT", d, (0.2126, 0.7152, 0.0722)))


def _weight(nodes, links, gin, t, a, b):
    """The blend weight of the later view for the group's ``Blend Mode``: nearest, linear or
    the Bezier weight of :func:`jewel_mirror.turntable.blending.bezier_weight` on the two
    samples' grey difference (``a``, ``b``: colour sockets, 0..1)."""
    sgrey = _math(nodes, links, "MULTIPLY", _grey_difference(nodes, links, a, b), gin.outputs["Steepness"], clamp=True)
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
    return _math(nodes, links, "MULTIPLY_ADD", is_bez, _math(nodes, links, "SUBTRACT", w_bez, w1), w1, clamp=True)


def _mix(nodes, links, w, a, b):
    """``a + w (b - a)`` of two colour sockets."""
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    links.new(w, mix.inputs["Factor"])
    links.new(a, mix.inputs[6])
    links.new(b, mix.inputs[7])
    return mix.outputs[2]


def _lerp(nodes, links, w, a, b):
    """``a + w (b - a)`` of two float sockets (or numbers)."""
    return _math(nodes, links, "MULTIPLY_ADD", w, _math(nodes, links, "SUBTRACT", b, a), a)


def _texture(nodes, links, image, vector=None, interpolation="Linear"):
    """An Image Texture node of ``image`` read at ``vector`` (unlinked: the node's own UVs)."""
    tex = nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = interpolation
    tex.extension = "EXTEND"
    if vector is not None:
        links.new(vector, tex.inputs[0])
    return tex


def _vector(nodes, links, x, y):
    comb = nodes.new("ShaderNodeCombineXYZ")
    links.new(x, comb.inputs[0])
    links.new(y, comb.inputs[1])
    return comb.outputs[0]


def build_group(angles, layout: dict, image, name: str = GROUP) -> bpy.types.ShaderNodeTree:
    """A new node group for these capture angles and this strip image (each tile its capture
    projected onto the hull, read at the atlas UV)."""
    A = [float(a) for a in angles]
    g = bpy.data.node_groups.new(name, "ShaderNodeTree")
    g["jm_capture_angles"] = A
    _interface(g)
    nodes, links = g.nodes, g.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    c, f, kc, _, _, t = _pick(nodes, links, gin, A)
    uvn = nodes.new("ShaderNodeUVMap")
    usep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(uvn.outputs[0], usep.inputs[0])
    cols, rows = float(layout["cols"]), float(layout["rows"])
    samples, alphas = [], []
    down = _math(nodes, links, "SUBTRACT", 1.0, usep.outputs[1])  # the UV's v, from the tile's top
    for k in (f, kc):
        tex = _texture(
            nodes,
            links,
            image,
            _atlas_uv(nodes, links, _cell(nodes, links, k, cols), usep.outputs[0], down, cols, rows),
        )
        if not samples:
            tex.name = tex.label = STRIP_NODE
        samples.append(tex.outputs["Color"])
        alphas.append(tex.outputs["Alpha"])
    w = _weight(nodes, links, gin, t, samples[0], samples[1])
    links.new(_mix(nodes, links, w, samples[0], samples[1]), gout.inputs["Color"])
    links.new(w, gout.inputs["Weight"])
    links.new(c, gout.inputs["Angle"])
    # the two views' silhouettes (the strip's alpha; 1 without one), blended with the same weight
    alpha = _math(
        nodes, links, "MULTIPLY_ADD", w, _math(nodes, links, "SUBTRACT", alphas[1], alphas[0]), alphas[0], clamp=True
    )
    links.new(alpha, gout.inputs["Alpha"])
    return g


STRIP_NODE = "JM Strip"
"""The Image Texture node of a group that holds the view strip (the atlas the hull's UVs
read): what the glTF export writes as the material's emissive texture."""
TAPS = ((0.0, 0.0), (1.5, 1.5), (-1.5, 1.5), (1.5, -1.5), (-1.5, -1.5))
"""The photo-consistency taps (capture pixels) of the per-pixel fallback, the runtime's."""
SELECT_SIGMA = 20.0
"""Grey levels: the fallback's photo-consistency scale (turntable/blending.py's)."""


def _srgb_to_linear(nodes, links, colour):
    """The sRGB transfer function undone, channel by channel, on a colour socket (0..1)."""
    sep = nodes.new("ShaderNodeSeparateXYZ")
    links.new(colour, sep.inputs[0])
    out = []
    for ch in range(3):
        x = sep.outputs[ch]
        low = _math(nodes, links, "DIVIDE", x, 12.92)
        high = _math(
            nodes, links, "POWER", _math(nodes, links, "DIVIDE", _math(nodes, links, "ADD", x, 0.055), 1.055), 2.4
        )
        out.append(_lerp(nodes, links, _math(nodes, links, "GREATER_THAN", x, 0.04045), low, high))
    comb = nodes.new("ShaderNodeCombineXYZ")
    for ch, v in enumerate(out):
        links.new(v, comb.inputs[ch])
    return comb.outputs[0]


def build_projective_group(node: dict, captures, depth=None, strip=None, name: str = GROUP, fallback: bool = True):
    """A new node group drawing as the runtime's image-based pass does (the paper's GPU method,
    ``runtime/src/imagebased.js``): each shaded point of the hull projected through the two
    capture cameras nearest the view angle into the captures themselves (``captures``, the
    strip of :class:`~jewel_mirror.turntable.textures.CaptureStrip`, read as stored bytes:
    Non-Color), the hull's depth per capture (``depth``) deciding which capture sees the point,
    the two samples blended nearest / linear / Bezier, and per pixel the fallback to the two
    captures at the pixel where the rig's camera at the view angle sees the point, weighted by
    photo-consistency (five taps). ``node``: the image-based pass node of ``model.json``
    (capture angles, ``camera``, ``capture_layout``; ``occlusion`` and ``fallback`` false turn
    those off, as in the runtime, and so does ``fallback=False`` here); ``strip``: the view
    strip, kept in the group (:data:`STRIP_NODE`) for the glTF export. The blend is taken on
    the captures' sRGB values, as the runtime and the Python reference take it; the colour is
    linear."""
    A = [float(a) for a in node["capture_angles"]]
    cam, lay = node["camera"], node["capture_layout"]
    K = [[float(x) for x in row] for row in cam["intrinsics"]]
    rig = [[float(x) for x in row] for row in cam["rig"]]
    g = bpy.data.node_groups.new(name, "ShaderNodeTree")
    g["jm_capture_angles"] = A
    g["jm_projective"] = True
    _interface(g)
    nodes, links = g.nodes, g.links
    gin = nodes.new("NodeGroupInput")
    gout = nodes.new("NodeGroupOutput")
    R, tr = [row[:3] for row in rig[:3]], [row[3] for row in rig[:3]]
    C = [-sum(R[i][j] * tr[i] for i in range(3)) for j in range(3)]  # the rig camera's centre
    azimuth0 = math.degrees(math.atan2(-C[0], -C[1]))
    c, f, kc, af, ac, t = _pick(nodes, links, gin, A, azimuth0)
    tc = nodes.new("ShaderNodeTexCoord")
    pos = nodes.new("ShaderNodeSeparateXYZ")
    links.new(tc.outputs["Object"], pos.inputs[0])
    xb = [_math(nodes, links, "MULTIPLY", pos.outputs[i], 1000.0) for i in range(3)]  # mm

    def pixels(deg):
        """Capture pixel (u, v) and depth (mm) of the point in the rig's camera at ``deg``."""
        a = _math(nodes, links, "RADIANS", deg)
        co, si = _math(nodes, links, "COSINE", a), _math(nodes, links, "SINE", a)
        x = _math(
            nodes,
            links,
            "SUBTRACT",
            _math(nodes, links, "MULTIPLY", co, xb[0]),
            _math(nodes, links, "MULTIPLY", si, xb[1]),
        )
        y = _math(nodes, links, "MULTIPLY_ADD", si, xb[0], _math(nodes, links, "MULTIPLY", co, xb[1]))
        X = []
        for i in range(3):
            v = _math(nodes, links, "MULTIPLY_ADD", x, R[i][0], tr[i])
            v = _math(nodes, links, "MULTIPLY_ADD", y, R[i][1], v)
            X.append(_math(nodes, links, "MULTIPLY_ADD", xb[2], R[i][2], v))
        z = _math(nodes, links, "MAXIMUM", X[2], 1e-6)
        u = _math(nodes, links, "MULTIPLY_ADD", X[0], K[0][0], _math(nodes, links, "MULTIPLY", X[1], K[0][1]))
        u = _math(nodes, links, "ADD", _math(nodes, links, "DIVIDE", u, z), K[0][2])
        v = _math(
            nodes,
            links,
            "ADD",
            _math(nodes, links, "DIVIDE", _math(nodes, links, "MULTIPLY", X[1], K[1][1]), z),
            K[1][2],
        )
        return u, v, X[2]

    x0, y0, x1, y1 = (float(q) for q in lay["crop"])
    tw, th = (float(q) for q in lay["tile"])
    cols, rows = float(lay["cols"]), float(lay["rows"])

    def fractions(u, v, du=0.0, dv=0.0):
        """Where capture pixel (u + du, v + dv) lies in its tile, per axis, as a fraction of
        the tile (from its top left), clamped to the tile's outer texel centres (the runtime's
        ``tileCoord``)."""
        out = []
        for p, d, lo, hi, size in ((u, du, x0, x1, tw), (v, dv, y0, y1, th)):
            q = _math(nodes, links, "ADD", p, d) if d else p
            s = _math(nodes, links, "DIVIDE", _math(nodes, links, "ADD", q, 0.5 - lo), hi - lo)
            out.append(_clamp(nodes, links, s, 0.5 / size, 1.0 - 0.5 / size))
        return out

    def texel(image, kcell, sx, sy):
        """The texel of ``image`` whose centre is nearest (Closest: no mip level, which a GPU
        chooses from the coordinates' derivatives and EEVEE chooses wrong for these)."""
        return _texture(nodes, links, image, _atlas_uv(nodes, links, kcell, sx, sy, cols, rows), "Closest")

    def lookup(kcell, u, v, du=0.0, dv=0.0, bilinear=True):
        """Capture ``kcell``'s colour and alpha at capture pixel (u + du, v + dv): bilinear
        between the four nearest texels, as the runtime samples, from four Closest reads (or
        the nearest texel alone)."""
        sx, sy = fractions(u, v, du, dv)
        if not bilinear:
            tex = texel(captures, kcell, sx, sy)
            return tex.outputs["Color"], tex.outputs["Alpha"]
        axes = []
        for s, size in ((sx, tw), (sy, th)):
            q = _math(nodes, links, "MULTIPLY_ADD", s, size, -0.5)  # texel units, centres at integers
            i0 = _math(nodes, links, "FLOOR", q)
            frac = _math(nodes, links, "SUBTRACT", q, i0)
            ends = [
                _clamp(
                    nodes,
                    links,
                    _math(nodes, links, "MULTIPLY_ADD", i0, 1.0 / size, k / size),
                    0.5 / size,
                    1.0 - 0.5 / size,
                )
                for k in (0.5, 1.5)
            ]
            axes.append((frac, ends))
        (fx, (x_lo, x_hi)), (fy, (y_lo, y_hi)) = axes
        rows_ = []
        for y_ in (y_lo, y_hi):
            t0, t1 = texel(captures, kcell, x_lo, y_), texel(captures, kcell, x_hi, y_)
            rows_.append(
                (
                    _mix(nodes, links, fx, t0.outputs["Color"], t1.outputs["Color"]),
                    _lerp(nodes, links, fx, t0.outputs["Alpha"], t1.outputs["Alpha"]),
                )
            )
        return _mix(nodes, links, fy, rows_[0][0], rows_[1][0]), _lerp(nodes, links, fy, rows_[0][1], rows_[1][1])

    cf, cc = _cell(nodes, links, f, cols), _cell(nodes, links, kc, cols)
    u0, v0, z0 = pixels(af)
    u1, v1, z1 = pixels(ac)
    a, a_al = lookup(cf, u0, v0)
    b, b_al = lookup(cc, u1, v1)
    ha, hb = a, b  # the hull pair as sampled, for its photo-consistency
    if depth is not None and lay.get("depth_range") and node.get("occlusion", True) is not False:
        d0, d1 = (float(q) for q in lay["depth_range"])
        tol = float(lay.get("depth_tolerance", 0.0))

        def seen(kcell, u, v, z):
            """1 where capture ``k`` sees the point (no hull in front of it there), else 0."""
            tex = texel(depth, kcell, *fractions(u, v))
            q = _math(nodes, links, "FLOOR", _math(nodes, links, "MULTIPLY_ADD", tex.outputs["Color"], 255.0, 0.5))
            front = _math(nodes, links, "MULTIPLY_ADD", q, (d1 - d0) / 254.0, d0 + tol)
            return _math(
                nodes,
                links,
                "MAXIMUM",
                _math(nodes, links, "GREATER_THAN", q, 254.5),
                _math(nodes, links, "LESS_THAN", z, _math(nodes, links, "ADD", front, 1e-6)),
            )

        s0, s1 = seen(cf, u0, v0, z0), seen(cc, u1, v1, z1)
        take_a = _math(nodes, links, "MULTIPLY", s0, _math(nodes, links, "SUBTRACT", 1.0, s1))  # b = a
        take_b = _math(nodes, links, "MULTIPLY", s1, _math(nodes, links, "SUBTRACT", 1.0, s0))  # a = b
        a, b = _mix(nodes, links, take_b, ha, hb), _mix(nodes, links, take_a, hb, ha)
        a_al, b_al = _lerp(nodes, links, take_b, a_al, b_al), _lerp(nodes, links, take_a, b_al, a_al)
    w = _weight(nodes, links, gin, t, a, b)
    colour = _mix(nodes, links, w, a, b)
    alpha = _lerp(nodes, links, w, a_al, b_al)
    if fallback and node.get("fallback", True) is not False:  # the per-pixel fallback to the raw pair
        colour, alpha = _fallback(
            nodes, links, gin, (c, f, kc, t), (cf, cc), (ha, hb, u0, v0, u1, v1), colour, alpha, pixels, lookup
        )
    if strip is not None:  # not drawn here: what the glTF export writes as the emissive texture
        keep = _texture(nodes, links, strip)
        keep.name = keep.label = STRIP_NODE
    links.new(_srgb_to_linear(nodes, links, colour), gout.inputs["Color"])
    links.new(w, gout.inputs["Weight"])
    links.new(c, gout.inputs["Angle"])
    links.new(_clamp(nodes, links, alpha, 0.0, 1.0), gout.inputs["Alpha"])
    return g


def image_based_material(name, angles, layout, image, blend="bezier", steepness=4.0, group=None):
    """A material: the group's colour as emission (the captures already hold the lighting),
    transparent by the group's alpha (the views' silhouettes, where the strip has them);
    ``Blend Mode`` and ``Steepness`` are the group node's inputs on the material. ``group``: a
    group already built (:func:`build_projective_group`), else the strip's (:func:`build_group`)."""
    group = group if group is not None else build_group(angles, layout, image)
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


def _fallback(nodes, links, gin, pick, cells, hull, colour, alpha, pixels, lookup):
    """The projected pair's ``colour`` and ``alpha`` weighted per pixel against the raw pair
    (the two captures at the pixel where the rig's camera at the view angle sees the point) by
    their photo-consistency over :data:`TAPS`, where the view lies between two captures."""
    c, f, kc, t = pick
    cf, cc = cells
    ha, hb, u0, v0, u1, v1 = hull
    uv_, vv_, _ = pixels(c)
    ra, ra_al = lookup(cf, uv_, vv_)
    rb, rb_al = lookup(cc, uv_, vv_)

    def disagreement(pa, pb):
        """Mean ``|dR| + |dG| + |dB|`` (grey levels) of two lookups over the taps."""
        total = None
        for k, (dx, dy) in enumerate(TAPS):
            sa = pa[0] if k == 0 else lookup(cf, pa[1], pa[2], dx, dy, bilinear=False)[0]
            sb = pb[0] if k == 0 else lookup(cc, pb[1], pb[2], dx, dy, bilinear=False)[0]
            d = _vector_math(nodes, links, "ABSOLUTE", _vector_math(nodes, links, "SUBTRACT", sa, sb))
            e = _vector_math(nodes, links, "DOT_PRODUCT", d, (1.0, 1.0, 1.0))
            total = e if total is None else _math(nodes, links, "ADD", total, e)
        return _math(nodes, links, "MULTIPLY", total, 255.0 / len(TAPS))

    eh = disagreement((ha, u0, v0), (hb, u1, v1))
    en = disagreement((ra, uv_, vv_), (rb, uv_, vv_))
    m = _math(nodes, links, "MINIMUM", eh, en)
    wh, wn = (
        _math(
            nodes, links, "EXPONENT", _math(nodes, links, "DIVIDE", _math(nodes, links, "SUBTRACT", m, e), SELECT_SIGMA)
        )
        for e in (eh, en)
    )
    between = _math(
        nodes,
        links,
        "MULTIPLY",
        _math(nodes, links, "GREATER_THAN", t, 0.0),
        _math(nodes, links, "LESS_THAN", t, 1.0),
    )
    between = _math(
        nodes, links, "MULTIPLY", between, _math(nodes, links, "GREATER_THAN", kc, _math(nodes, links, "ADD", f, 0.5))
    )
    wn = _math(nodes, links, "MULTIPLY", wn, between)
    share = _math(nodes, links, "DIVIDE", wn, _math(nodes, links, "ADD", wh, wn))  # of the raw pair
    wr = _weight(nodes, links, gin, t, ra, rb)
    colour = _mix(nodes, links, share, colour, _mix(nodes, links, wr, ra, rb))
    alpha = _lerp(nodes, links, share, alpha, _lerp(nodes, links, wr, ra_al, rb_al))
    return colour, alpha
