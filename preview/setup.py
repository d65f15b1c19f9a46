# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Mirror Preview" scene: the pass graph executed by Blender over the mirror video.

:func:`build_preview` makes a new scene holding

* the mirror camera (intrinsics from ANCHORS.json, :func:`jewel_mirror.addon.camera.setup_camera`; the
  video as its background, flipped as a mirror),
* per jewel an anchor Empty under the camera, keyframed per *video* frame with
  :func:`jewel_mirror.addon.camera.anchor_to_camera` (the one place the mirror flip happens) from the
  jewel's anchor track, and the jewel (built by :func:`addon.scene.create_jewel`) parented to
  it. Several jewels may sit on several anchors of one video (one ANCHORS.json per anchor,
  named, see :func:`.media.load_anchor_set`; a jewel names its anchor, default the first).
  A jewel may also be image-based (:class:`~jewel_mirror.turntable.export.ImageBasedJewel`,
  a turntable reconstruction): its hull with the "JM Image-Based" material, whose blend of
  the two nearest captures follows the anchor's turn, drawn by its ``image_based`` pass.
  Lost frames hold the last pose and hide the Empty and the jewel's objects (Blender does not
  pass hiding on to children, so every mesh is keyed, see :mod:`.media`),
* the world: the environment cube map of Fig. 3 as an equirectangular image
  (:mod:`.environment`), rebuilt per frame by :func:`update_frame` when the graph needs a live
  face,
* one collection per unit of the pass graph, the view layers and the compositor tree the plan
  (:mod:`.passes`) says (:mod:`jewel_mirror.nodes.preview_compositor`), after a first, not
  rendered view layer ``JM viewport`` with every part (:data:`VIEWPORT_LAYER`).

``mode="direct"`` builds the same scene with one view layer holding every part composited over
the video (what a plain EEVEE/Cycles render gives; the benchmark's non-decomposed modes and the
reference).

Interactive scrubbing: the anchors are keyframes, and :func:`frame_change` (registered by
:func:`register_handler`, a persistent ``frame_change_pre`` handler) refreshes the video image,
the world and the cloth passes of any preview scene at the new frame.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Any

import bpy
import numpy as np

from ..addon import compat
from ..domain.errors import JewelError
from ..nodes import preview_compositor as comp
from ..turntable.export import ImageBasedJewel
from ..turntable.export import passgraph_of as image_based_passgraph
from . import environment as envmod
from . import media
from . import passes as passmod
from .media import Inputs, read_frame_rgb

SCENE_NAME = "Mirror Preview"
VIEWPORT_LAYER = "JM viewport"
"""The scene's first view layer: all parts, not rendered (``use`` off). It is the layer a window
shows and the one whose depsgraph ``frame_set`` evaluates, so scrubbing animates and hides every
part of every jewel in the viewport (a pass layer excludes the other units' collections, and
Blender does not animate objects outside the evaluated view layer)."""
ENV_IMAGE = "JM Environment"
MASK_MATERIAL = "JM Mask"
FILL = 0.5
"""Default jewel size: its larger side spans this fraction of the tracked region's width."""
_STATES: dict[str, PreviewState] = {}


class PreviewState:
    """Runtime state of one preview scene (not saved; rebuilt from the scene's properties)."""

    def __init__(self, scene, inputs: Inputs, plan, jewels, env_builder, frame_start: int, extras_cfg):
        self.scene_name = scene.name
        self.inputs = inputs
        self.plan = plan
        self.jewels = jewels
        self.env = env_builder
        self.frame_start = frame_start
        self.extras = extras_cfg
        self.cache: dict = {}
        self.last_frame = None
        self.overlay_texture = None

    def video_index(self, frame: int) -> int:
        return min(max(frame - self.frame_start, 0), self.inputs.video_frames - 1)


# --------------------------------------------------------------------------------------------
# Graph of a jewel
# --------------------------------------------------------------------------------------------
def passgraph_for(cfg, screen, options=None):
    """The pass graph of ``cfg`` as the export writes it (its ``material_of`` and wear matrix),
    for a screen of the video's size."""
    from dataclasses import replace

    from ..domain import build as jbuild
    from ..domain.decomposition import SceneOptions, scene_from_built
    from ..domain.passgraph import build_passgraph
    from ..export.mapping import WEAR, material_of

    opts = replace(options or SceneOptions(), screen_size=(int(screen[0]), int(screen[1])))
    return build_passgraph(scene_from_built(jbuild.build(cfg), material_of, opts, to_mirror=WEAR))


CAPTURE_PART = "capture"
"""An image-based jewel's one part: its object is ``NAME:capture``, its pass-graph node
``NAME/capture`` (a modelled jewel's parts are named the same way)."""


def _image_based_root(jewel: ImageBasedJewel, collection):
    """An Empty named after the jewel with the reconstruction (:func:`~jewel_mirror.turntable.
    blender.model.import_model`: hull mesh, atlas uv, "JM Image-Based" material) under it, turned
    as the capture saw it: the turntable camera looked from -Y with +Z up, the mirror's from the
    anchor's +Z with +Y up (``Rx(-90 deg)``, as a modelled jewel is worn), so that the anchor's
    rest pose shows the capture at 0 degrees and a turn of the anchor about its up axis shows
    the capture of that angle."""
    import mathutils

    from ..nodes import ibr
    from ..turntable.blender.model import import_model

    root = bpy.data.objects.new(jewel.name, None)
    root.empty_display_type = "PLAIN_AXES"
    root.empty_display_size = 0.005
    collection.objects.link(root)
    root["jewel_mirror_image_based"] = str(jewel.folder)
    obj = import_model(
        jewel.folder,
        name=f"{root.name}:{CAPTURE_PART}",
        blend=jewel.node.get("blend"),
        steepness=jewel.node.get("steepness"),
    )
    for c in list(obj.users_collection):
        c.objects.unlink(obj)
    collection.objects.link(obj)
    obj.parent = root
    obj.matrix_basis = mathutils.Matrix.Rotation(math.radians(-90.0), 4, "X")
    # its material, node groups (the shader's, the grown hull's) and images are the preview's
    # own: removed with it
    mat = obj.active_material
    group = ibr.group_node(mat).node_tree
    images = {n.image for n in group.nodes if n.type == "TEX_IMAGE" and n.image is not None}
    modifiers = [m.node_group for m in obj.modifiers if m.type == "NODES" and m.node_group is not None]
    for made in (mat, group, *images, *modifiers):
        made[PREVIEW_OF] = str(jewel.folder)
    return root


# --------------------------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------------------------
def _objects_of_node(root, node_id: str) -> list:
    """Blender objects of a pass-graph node id (``jewel/part`` or ``jewel/part#k``)."""
    part = node_id.split("/", 1)[1]
    k = None
    if "#" in part:
        part, k = part.split("#", 1)
        k = int(k)
    objs = [o for o in root.children_recursive if o.name == f"{root.name}:{part}"]
    if k is not None:
        inst = sorted(
            (o for o in root.children_recursive if o.name.startswith(f"{root.name}:{part}[")), key=lambda o: o.name
        )
        objs = inst[k : k + 1] if k < len(inst) else inst
    return [o for o in objs if o.type == "MESH"]


def _world_matrix(o):
    """``o``'s world matrix from its parent chain (no depsgraph update needed)."""
    m = o.matrix_parent_inverse @ o.matrix_basis if o.parent else o.matrix_basis.copy()
    return (_world_matrix(o.parent) @ m) if o.parent else m


def _bound_corners(o):
    """The 8 corners of a mesh object's local bounds, from its vertices."""
    n = len(o.data.vertices)
    if not n:
        return []
    co = np.empty(n * 3, np.float64)
    o.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    lo, hi = co.min(0), co.max(0)
    return [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]


def _distance(cfg_root, doc, fill: float) -> float:
    """Depth (m) at which the jewel's larger side spans ``fill`` of the tracked region."""
    pts = []
    for o in cfg_root.children_recursive:
        if o.type == "MESH":
            pts += [_world_matrix(o) @ __import__("mathutils").Vector(c) for c in _bound_corners(o)]
    if not pts:
        return 0.5
    p = np.array([tuple(v) for v in pts])
    size = float(max(np.ptp(p[:, 0]), np.ptp(p[:, 1]), 1e-4))
    fx = float(doc["intrinsics"][0][0])
    region_w = float(doc["region"][2] - doc["region"][0]) if doc.get("region") else doc["frame_size"][0] / 3
    return fx * size / max(fill * region_w, 1.0)


def _keyframe_anchor(empty, objects, inputs: Inputs, frame_start, distance, mirror):
    """Keyframe ``empty`` per video frame; hide ``objects`` with it on lost frames.
    Returns per video frame (location, rotation 3x3) or None (lost)."""
    import mathutils

    from ..addon.camera import anchor_to_camera

    poses = []
    for rec in inputs.records:
        poses.append(None if rec is None else anchor_to_camera(rec, inputs.doc, distance, mirror))
    first = next((p for p in poses if p is not None), None)
    last = first
    for i, pose in enumerate(poses):
        frame = frame_start + i
        hidden = pose is None
        if pose is not None:
            last = pose
        if last is None:  # never tracked: keep it hidden at the camera's axis
            last = (np.array([0.0, 0.0, -distance]), np.eye(3))
        loc, R = last
        empty.location = mathutils.Vector(loc)
        empty.rotation_quaternion = mathutils.Matrix(np.asarray(R).tolist()).to_quaternion()
        for path in ("location", "rotation_quaternion"):
            empty.keyframe_insert(path, frame=frame)
        for o in [empty, *objects]:
            o.hide_viewport = o.hide_render = hidden
            o.keyframe_insert("hide_viewport", frame=frame)
            o.keyframe_insert("hide_render", frame=frame)
    for o in [empty, *objects]:  # hiding must step, not fade
        ad = o.animation_data
        if ad and ad.action:
            for fc in compat.action_fcurves(ad.action):
                for kp in fc.keyframe_points:
                    kp.interpolation = "CONSTANT" if fc.data_path.startswith("hide") else "LINEAR"
    return poses


def _mirrored_K(doc, mirror=True):
    W = doc["frame_size"][0]
    K = np.array(doc["intrinsics"], float)
    if mirror:
        K[0, 2] = (W - 1) - K[0, 2]
        K[0, 1] = -K[0, 1]
    return K


def _visible_units(plan, unit_corners, poses, frames, K, W, H):
    """Units seen in at least one of ``frames`` (anchor not lost, bounds inside the picture)."""
    seen = set()
    for i in frames:
        pose = poses[i] if i < len(poses) else None
        if pose is None:
            continue
        loc, R = pose
        for u, corners in unit_corners.items():
            if u in seen or corners is None:
                continue
            p = corners @ np.asarray(R).T + np.asarray(loc)
            z = -p[:, 2]
            if np.all(z <= 1e-6):
                continue
            z = np.maximum(z, 1e-6)
            px = K[0, 0] * p[:, 0] / z + K[0, 2]
            py = -K[1, 1] * p[:, 1] / z + K[1, 2]
            if px.max() >= 0 and px.min() <= W and py.max() >= 0 and py.min() <= H:
                seen.add(u)
    return seen


def _set_engine(scene, engine: str, samples: int, raytrace: bool = True):
    if engine == "cycles":
        scene.render.engine = "CYCLES"
        c = scene.cycles
        c.device = "CPU"
        c.samples = max(1, int(samples))
        c.use_denoising = False
        c.use_adaptive_sampling = False
        c.max_bounces, c.transmission_bounces, c.glossy_bounces = 12, 12, 6
        c.diffuse_bounces = 2
        c.sample_clamp_indirect = 10.0
        c.seed = 0
    elif engine == "eevee":
        scene.render.engine = compat.eevee_engine()
        e = scene.eevee
        e.taa_render_samples = max(1, int(samples))
        e.use_raytracing = bool(raytrace)
        e.ray_tracing_method = "SCREEN"
        e.use_shadows = True
    else:
        raise JewelError("--engine", engine, "eevee or cycles")


THICKNESS_NODE = "JM EEVEE Thickness"


PREVIEW_OF = "jewel_mirror_preview_of"
"""Custom property on what the preview made for itself (removed with it): its copies of stone
materials (the original's name); an image-based jewel's material, node group and view strip
(its reconstruction folder)."""


def _stone_thickness(mat, depth: float) -> None:
    """EEVEE's thickness of a stone: the Material Output's ``Thickness`` = the stone's depth (m,
    the thinnest side of its bounds), through a Value node: EEVEE ignores the socket's own value
    when nothing is linked to it (it then guesses a thickness from the object's bounds), so the
    value is *linked* (node ``JM EEVEE Thickness``). With ``thickness_mode`` SLAB, EEVEE refracts
    twice through a slab that thick (the table and the culet side of the stone).
    Cycles ignores the socket."""
    nt = mat.node_tree
    out = nt.get_output_node("EEVEE")  # the output EEVEE renders (ours have one of their own)
    if out is None or "Thickness" not in out.inputs:
        return
    value = nt.nodes.get(THICKNESS_NODE)
    if value is None:
        value = nt.nodes.new("ShaderNodeValue")
        value.name = value.label = THICKNESS_NODE
        value.location = (out.location[0] - 200, out.location[1] - 300)
    value.outputs[0].default_value = depth
    if not out.inputs["Thickness"].links:
        nt.links.new(value.outputs[0], out.inputs["Thickness"])
    mat.use_raytrace_refraction = True
    mat.thickness_mode = "SLAB"


def _preview_stone_materials(roots) -> dict:
    """``{material: [objects]}``: the preview's own copy of every stone material, one per stone
    depth, with EEVEE's thickness linked (:func:`_stone_thickness`). The designer's shared
    catalogue materials are never changed: the copies sit on object-linked slots of the
    preview's objects (their meshes untouched) and go with :func:`remove_preview`."""
    uses: dict = {}
    for root in roots:
        for o in root.children_recursive:
            if o.type != "MESH":
                continue
            dims = [float(d) for d in o.dimensions]
            if not dims or min(dims) <= 0:
                continue
            for i, slot in enumerate(o.material_slots):
                m = slot.material
                if m is None or not compat.uses_nodes(m) or m.jewel_material.kind != "gem" or PREVIEW_OF in m:
                    continue
                uses.setdefault((m.name, round(min(dims), 6)), (m, []))[1].append((o, i))
    out = {}
    for (name, depth), (m, slots) in sorted(uses.items(), key=lambda kv: kv[0]):
        copy = m.copy()
        copy.name = f"{name} (preview)"
        copy[PREVIEW_OF] = name
        _stone_thickness(copy, depth)
        for o, i in slots:
            slot = o.material_slots[i]
            slot.link = "OBJECT"
            slot.material = copy
        out[copy] = [o for o, _ in slots]
    return out


def _mask_material():
    mat = bpy.data.materials.get(MASK_MATERIAL)
    if mat is None:
        mat = bpy.data.materials.new(MASK_MATERIAL)
        compat.use_nodes(mat)
        nt = mat.node_tree
        nt.nodes.clear()
        em = nt.nodes.new("ShaderNodeEmission")
        em.inputs["Color"].default_value = (1, 1, 1, 1)
        o = nt.nodes.new("ShaderNodeOutputMaterial")
        nt.links.new(em.outputs[0], o.inputs["Surface"])
    return mat


def _world(scene, plan, inputs, env_shots, env_size, mirror):
    world = bpy.data.worlds.new(f"{SCENE_NAME} World")
    scene.world = world
    compat.use_nodes(world)
    nt = world.node_tree
    bg = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeBackground")
    if plan.environment == "none":
        bg.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1.0)
        return None
    w, h = env_size
    img = comp.image(ENV_IMAGE, w, h, alpha=False)
    tex = nt.nodes.new("ShaderNodeTexEnvironment")
    tex.image = img
    tex.interpolation = "Linear"
    nt.links.new(tex.outputs["Color"], bg.inputs["Color"])
    shots = envmod.load_shots(env_shots)
    live = plan.live_faces if plan.environment == "live" else {}
    builder = envmod.EquirectBuilder(w, h, _mirrored_K(inputs.doc, mirror), (inputs.width, inputs.height), shots, live)
    if plan.environment == "static":
        _set_pixels(img, builder.compose(None))
    return builder


def _set_pixels(img, rgb_bottom_up: np.ndarray, alpha: np.ndarray | None = None):
    h, w = rgb_bottom_up.shape[:2]
    a = np.ones((h, w, 1), np.float32) if alpha is None else alpha.reshape(h, w, 1).astype(np.float32)
    buf = np.concatenate([rgb_bottom_up.astype(np.float32), a], -1)
    img.pixels.foreach_set(np.ascontiguousarray(buf).ravel())
    img.update()


@dataclass(frozen=True)
class PreviewOptions:
    """How :func:`build_preview` builds the preview scene.

    ``engine``/``samples``/``raytrace``: the render engine (``eevee`` or ``cycles``), its
    samples and EEVEE's ray tracing. ``graph``: a pass graph (``PassGraph``) to execute instead
    of the one decomposed from the jewels (how a changed graph changes the preview).
    ``scene_options``: the decomposition's :class:`~jewel_mirror.domain.decomposition.SceneOptions`.
    ``frames``: the video frames to be rendered (pruning looks at these; default all).
    ``extras``: optional preview passes (``cloth_recolour``, ``texture_overlay``, see
    :mod:`.passes`), each on the tracked region of its ``anchor`` (default: the first; an unknown
    name is a :class:`JewelError`). ``env_shots``/``env_size``: the environment cube map's
    source pictures and size. ``mode``: ``passgraph`` (the pass graph executed) or ``direct``
    (the jewel rendered as it is). ``mirror``: the video flipped as a mirror shows it. ``fill``:
    the share of the tracked region the jewel fills. ``separate_masks``: one mask pass per part.
    ``frame_start``/``name``: the scene's first frame and name; ``scene``: build into this
    (empty) scene instead of a new one (headless: the context scene, so that ``frame_set``
    evaluates it). ``dispersion``: a B-G threshold: stones more dispersive are rendered per
    channel at their R/G/B IORs and combined (:func:`.render.render_channels`, 3 renders a
    frame; each colour pass is per channel, so channel ``c`` of the composite is exact for
    wavelength ``c``); the others, and every stone when None, render once at their IOR (logged).
    """

    engine: str = "eevee"
    samples: int = 16
    raytrace: bool = True
    graph: Any = None
    scene_options: Any = None
    frames: Any = None
    extras: Sequence[dict] = ()
    env_shots: Any = None
    env_size: tuple[int, int] = (256, 128)
    mode: str = "passgraph"
    mirror: bool = True
    fill: float = FILL
    separate_masks: Any = None
    frame_start: int = 1
    name: str = SCENE_NAME
    scene: Any = None
    dispersion: float | None = None


def build_preview(jewels, inputs: Inputs, settings: PreviewOptions | None = None, **changes):
    """Build the preview scene; return ``(scene, state)``.

    ``inputs``: the :class:`~.media.Inputs` of one anchor track, or ``{anchor name: Inputs}``
    (several anchors of one video, the first is the default). ``jewels``: a jewel config (or an
    :class:`~jewel_mirror.turntable.export.ImageBasedJewel`), or a list of them or of
    ``(jewel, anchor name)`` pairs; a jewel without an anchor name goes on the default anchor;
    an unknown name is a :class:`JewelError`. ``settings``: a :class:`PreviewOptions`;
    keyword ``changes`` replace its fields (``build_preview(cfg, inputs, engine="cycles")``)."""
    o = replace(settings or PreviewOptions(), **changes)
    engine, samples, raytrace, graph, options = o.engine, o.samples, o.raytrace, o.graph, o.scene_options
    frames, extras, env_shots, env_size, mode = o.frames, o.extras, o.env_shots, o.env_size, o.mode
    mirror, fill, separate_masks, frame_start = o.mirror, o.fill, o.separate_masks, o.frame_start
    name, scene, dispersion = o.name, o.scene, o.dispersion
    from ..addon.camera import setup_camera
    from ..addon.scene import create_jewel

    if mode not in ("passgraph", "direct"):
        raise JewelError("mode", mode, "passgraph or direct")
    anchors, pairs = _anchor_pairs(jewels, inputs)
    inputs = next(iter(anchors.values()))
    for e in extras:
        if e.get("anchor") is not None:
            media.check_anchor(f"{e.get('kind')}.anchor", e["anchor"], anchors)
        if e.get("kind") == "texture_overlay" and e.get("texture") and not os.path.isfile(e["texture"]):
            raise JewelError("texture_overlay.texture", e["texture"], "an existing image file")
    jewels = [cfg for cfg, _a in pairs]
    frames = range(inputs.video_frames) if frames is None else frames
    if scene is None:
        scene = bpy.data.scenes.new(name)
        window = getattr(bpy.context, "window", None)
        if window is not None:
            window.scene = scene
    else:
        scene.name = name
    scene["jewel_mirror_preview"] = True
    ctx = SimpleNamespace(scene=scene)
    clip = None
    try:
        clip = bpy.data.movieclips.load(inputs.video, check_existing=True)
        clip.frame_start = frame_start
    except RuntimeError:
        clip = None
    cam = setup_camera(ctx, inputs.doc, clip, mirror)
    scene.frame_start = frame_start
    scene.frame_end = frame_start + inputs.video_frames - 1
    scene.render.fps = max(1, int(round(inputs.fps)))
    if clip is not None:
        scene.active_clip = clip
    W, H = inputs.width, inputs.height
    K = _mirrored_K(inputs.doc, mirror)

    units_coll = bpy.data.collections.new("JM Units")
    scene.collection.children.link(units_coll)
    roots, graphs, all_poses, distances = [], [], [], []
    for cfg, anchor in pairs:
        track = anchors[anchor]
        image_based = isinstance(cfg, ImageBasedJewel)
        root = (
            _image_based_root(cfg, scene.collection) if image_based else create_jewel(cfg, collection=scene.collection)
        )
        distance = _distance(root, track.doc, fill)
        distances.append(distance)
        empty = bpy.data.objects.new(f"Anchor {cfg.name}", None)
        empty.empty_display_type = "ARROWS"
        empty.empty_display_size = 0.02
        empty.rotation_mode = "QUATERNION"
        empty.parent = cam
        scene.collection.objects.link(empty)
        empty["jewel_mirror_anchors"] = track.anchors_path
        empty["jewel_mirror_anchor"] = anchor
        root.parent = empty
        root.matrix_parent_inverse.identity()
        root.matrix_basis.identity()
        objs = [o for o in root.children_recursive if o.type == "MESH"]
        poses = _keyframe_anchor(empty, objs, track, frame_start, distance, mirror)
        roots.append(root)
        all_poses.append(poses)
        if graph is not None:
            graphs.append(None)
        elif image_based:
            graphs.append(image_based_passgraph(cfg.node, f"{cfg.name}/{CAPTURE_PART}", (W, H)))
        else:
            graphs.append(passgraph_for(cfg, (W, H), options))
    g = graph if graph is not None else _merge(graphs)
    # Blender's default near plane (0.1 m) cuts a small jewel placed nearer than that (a stud
    # on a small video): the clip range follows the jewels' depths
    cam.data.clip_start = min(0.1, 0.05 * min(distances, default=2.0))
    cam.data.clip_end = max(100.0, 100.0 * max(distances, default=1.0))

    # one collection per unit; the corners of its bounds in its anchor's frame, for pruning
    root_of = {r.jewel and r.name: r for r in roots}
    unit_colls, corners, poses_of = {}, {}, {}
    jewel_roots = {cfg.name: r for cfg, r in zip(jewels, roots)}
    import mathutils

    for p in g.passes:
        if p.kind not in passmod.COLOUR_KINDS:
            continue
        u = passmod.unit_of(p.id)
        coll = bpy.data.collections.new(f"JM {u}")
        units_coll.children.link(coll)
        unit_colls[u] = coll
        pts = []
        for node_id in p.draws:
            jname = node_id.split("/", 1)[0]
            root = jewel_roots.get(jname) or (roots[0] if len(roots) == 1 else None)
            if root is None:
                continue
            poses_of[u] = all_poses[roots.index(root)]
            for o in _objects_of_node(root, node_id):
                for c in list(o.users_collection):
                    c.objects.unlink(o)
                coll.objects.link(o)
                # bounds relative to the anchor empty (root at identity under it)
                rel = _world_matrix(root).inverted() @ _world_matrix(o)
                pts += [tuple(rel @ mathutils.Vector(c)) for c in _bound_corners(o)]
        corners[u] = np.array(pts) if pts else None
    del root_of
    hidden = []
    for u in unit_colls:
        if corners[u] is None or not _visible_units(None, {u: corners[u]}, poses_of.get(u, []), frames, K, W, H):
            hidden.append(u)
    plan = passmod.plan(g, engine=engine, hidden_units=hidden, extras=extras, separate_masks=separate_masks)
    if mode == "direct":
        plan = _direct_plan(plan, unit_colls, hidden)
    elif len(pairs) > 1:
        passmod.zscope_all(plan)

    _set_engine(scene, engine, samples, raytrace)
    picture_settings(scene, W, H, transparent=True)
    scene.render.use_compositing = True
    _preview_stone_materials(roots)

    # view layers, as the plan says
    # view layers: the first (the one a window shows, and the one whose depsgraph frame_set
    # evaluates) is "JM viewport", every part in it, not rendered; then the plan's layers
    viewport = scene.view_layers[0]
    viewport.name = VIEWPORT_LAYER
    viewport.use = False
    mask_mat = _mask_material()
    for lp in plan.layers:
        vl = scene.view_layers.new(lp.id)
        vl.name = lp.id
        vl.use = True
        vl["jm_pass"] = lp.id.removeprefix("JM ")
        for lc in vl.layer_collection.children:
            if lc.collection is units_coll:
                for ulc in lc.children:
                    u = ulc.collection.name.removeprefix("JM ")
                    ulc.exclude = not (u == lp.unit or u in lp.sees or (lp.kind == "beauty" and u not in hidden))
                    if u in lp.sees and engine == "cycles":
                        ulc.indirect_only = True
        vl.use_pass_z = any(c["colour"] == lp.id and c.get("zscope") for c in plan.composite)
        if lp.kind == "mask":
            vl.material_override = mask_mat
            vl.samples = min(4, max(1, samples))
    if not plan.layers:  # nothing to draw: the video (and cloth passes) only
        vl = scene.view_layers.new("JM video")
        vl.use = True
        for lc in vl.layer_collection.children:
            lc.exclude = lc.collection is units_coll

    builder = _world(scene, plan, inputs, env_shots, env_size, mirror)
    nodes = comp.build(scene, plan, W, H, engine)
    scene["jm_nodes"] = sorted(nodes)
    state = PreviewState(scene, inputs, plan, roots, builder, frame_start, list(extras))
    state.poses = all_poses[0] if all_poses else []
    state.anchors = anchors
    state.anchor_of = {cfg.name: a for cfg, a in pairs}
    state.poses_of = {cfg.name: p for (cfg, _a), p in zip(pairs, all_poses)}
    state.mode = mode
    _STATES[scene.name] = state
    from .dispersion import dispersive_stones

    state.dispersive, disp_log = ({}, []) if dispersion is None else dispersive_stones(scene, float(dispersion))
    if dispersion is None:
        disp_log = [
            "left out: dispersion (one render per frame at each stone's IOR; "
            "--dispersion renders dispersive stones per channel)"
        ]
    scene["jm_log"] = passmod.describe(plan) + disp_log + list(inputs.notes)
    update_frame(scene, frame_start + (frames[0] if len(frames) else 0))
    return scene, state


def _anchor_pairs(jewels, inputs):
    """``({anchor name: Inputs}, [(config, anchor name)])``; jewels of one name on several
    anchors are renamed ``NAME_ANCHOR`` (pass-graph ids are per jewel name)."""
    import re
    from dataclasses import replace

    anchors = dict(inputs) if isinstance(inputs, dict) else {"anchor": inputs}
    if not anchors:
        raise JewelError("anchors", None, "at least one ANCHORS.json")
    default = next(iter(anchors))
    items = list(jewels) if isinstance(jewels, (list, tuple)) else [jewels]
    pairs = []
    for item in items:
        cfg, name = item if isinstance(item, tuple) else (item, None)
        name = default if name in (None, "") else name
        media.check_anchor(f"anchor of jewel {cfg.name}", name, anchors)
        pairs.append((cfg, name))
    counts: dict = {}
    for cfg, _a in pairs:
        counts[cfg.name] = counts.get(cfg.name, 0) + 1
    out, seen = [], set()
    for cfg, a in pairs:
        if counts[cfg.name] > 1:
            new = f"{cfg.name}_{re.sub(r'[^A-Za-z0-9_-]+', '_', a)}"
            if new in seen:
                raise JewelError(f"jewel {cfg.name}", a, "one anchor per copy of a jewel")
            cfg = replace(cfg, name=new)
        seen.add(cfg.name)
        out.append((cfg, a))
    for other in list(anchors.values())[1:]:
        first = anchors[default]
        if (other.width, other.height, other.video_frames) != (first.width, first.height, first.video_frames):
            raise JewelError("anchors", other.anchors_path, "anchors of the same video")
    return anchors, out


def _merge(graphs):
    """Several jewels: their graphs are independent branches; the preview runs them one after
    the other, and composes all their layers per pixel by depth (:func:`.passes.zscope_all`)."""
    if len(graphs) == 1:
        return graphs[0]
    from copy import deepcopy

    # the environment is shared: the first graph that has one (an image-based jewel's has
    # none, its captures hold its lighting) is the base, the others' passes join it
    graphs = sorted(graphs, key=lambda g: not any(p.kind == "environment_cubemap" for p in g.passes))
    g = deepcopy(graphs[0])
    comp_pass = g.pass_by_id("composite")
    for other in graphs[1:]:
        for p in other.passes:
            if p.kind == "composite":
                comp_pass.params["layers"] += p.params["layers"]
                comp_pass.params["shadows"] += p.params["shadows"]
            elif p.kind != "environment_cubemap":
                g.passes.insert(len(g.passes) - 1, p)
        g.resources += [r for r in other.resources if r.id not in {x.id for x in g.resources}]
        g.log += [e for e in other.log if e not in g.log]  # the shared scene's entries once
    return g


def _direct_plan(plan, unit_colls, hidden):
    """One view layer with every visible part, composited over the video by its own alpha."""
    lp = passmod.LayerPlan("JM beauty", "", "beauty", tuple(u for u in unit_colls if u not in hidden))
    plan.layers = [lp]
    plan.masks, plan.blurs, plan.shadows = {}, {}, []
    plan.composite = [{"unit": "beauty", "colour": "JM beauty", "mask": None}] if lp.draws else []
    plan.log.append("direct mode: one view layer, no decomposition (no masks, blur, shadows)")
    return plan


# --------------------------------------------------------------------------------------------
# Per frame
# --------------------------------------------------------------------------------------------
def state_of(scene) -> PreviewState | None:
    return _STATES.get(scene.name)


def picture_settings(scene, W: int, H: int, transparent: bool) -> None:
    """The render's picture: W x H, 8-bit RGB PNG, sRGB-encoded linear light (no view
    transform, no look, no dither); a transparent film (composited) or the world behind."""
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = W, H, 100
    r.film_transparent = transparent
    r.image_settings.file_format = "PNG"
    r.image_settings.color_mode = "RGB"
    r.image_settings.color_depth = "8"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    r.dither_intensity = 0.0


def update_frame(scene, frame: int | None = None) -> None:
    """Refresh the mirrored video image, the live world and the cloth passes for ``frame``."""
    st = state_of(scene)
    if st is None:
        return
    frame = scene.frame_current if frame is None else frame
    if st.last_frame == frame:
        return
    i = st.video_index(frame)
    rgb = read_frame_rgb(st.inputs.video, i, st.cache)
    if rgb.shape[:2] != (st.inputs.height, st.inputs.width):
        import cv2

        rgb = cv2.resize(rgb, (st.inputs.width, st.inputs.height))
    mirrored = np.ascontiguousarray(rgb[:, ::-1])
    W, H = st.inputs.width, st.inputs.height
    img = bpy.data.images.get(comp.VIDEO_IMAGE)
    if img is not None:
        _set_pixels(img, mirrored[::-1].astype(np.float32) / 255.0)
    if st.env is not None and st.env.has_live and st.plan.environment == "live":
        env_img = bpy.data.images.get(ENV_IMAGE)
        if env_img is not None:
            _set_pixels(env_img, st.env.compose(mirrored))
    at = {}
    for unit in {s["unit"] for s in st.plan.shadows}:
        track = (
            st.anchors.get(st.anchor_of.get(unit.split("/", 1)[0]), st.inputs)
            if getattr(st, "anchors", None)
            else st.inputs
        )
        recs = track.records
        good = next((r for r in reversed(recs[: i + 1]) if r), None)
        if good is not None:
            at[unit] = ((W - 1) - good["anchor"][0], good["anchor"][1])
    if at:
        comp.set_shadow_anchor(scene, at, W, H)
    for e in st.extras:
        track = getattr(st, "anchors", {}).get(e.get("anchor")) or st.inputs
        rec = track.records[i] if i < len(track.records) else None
        _update_cloth(st, e, track.doc, rec, W, H)
    st.last_frame = frame


def _region_homography(doc, rec, W):
    """First-frame region -> this frame, in mirrored pixels."""
    Hm = np.array(rec["homography"], float) if rec and rec.get("homography") else None
    if Hm is None:
        return None
    M = np.array([[-1.0, 0, W - 1], [0, 1, 0], [0, 0, 1]])
    return M @ Hm


def _update_cloth(st, e, doc, rec, W, H):
    """One optional cloth pass at a frame: the tracked region of ``doc`` (its anchors file)
    moved by that frame's record ``rec``."""
    import cv2

    Hm = _region_homography(doc, rec, W)
    x0, y0, x1, y1 = doc["region"]
    if e["kind"] == "cloth_recolour":
        mask = np.zeros((H, W), np.float32)
        if Hm is not None:
            quad = np.array([[x0, y0, 1], [x1, y0, 1], [x1, y1, 1], [x0, y1, 1]], float) @ Hm.T
            quad = (quad[:, :2] / quad[:, 2:3]).astype(np.float32)
            cv2.fillConvexPoly(mask, np.round(quad * 16).astype(np.int32), 1.0, cv2.LINE_AA, 4)
            mask = cv2.GaussianBlur(mask, (0, 0), 1.0)
        img = bpy.data.images.get(comp.CLOTH_MASK_IMAGE)
        if img is not None:
            _set_pixels(img, np.repeat(mask[::-1, :, None], 3, -1))
    elif e["kind"] == "texture_overlay":
        if st.overlay_texture is None:
            st.overlay_texture = _overlay_texture(e.get("texture"))
        tex = st.overlay_texture
        out = np.zeros((H, W, 4), np.float32)
        if Hm is not None:
            th, tw = tex.shape[:2]
            S = np.array([[(x1 - x0) / tw, 0, x0], [0, (y1 - y0) / th, y0], [0, 0, 1]])
            out = cv2.warpPerspective(tex, Hm @ S, (W, H))
        img = bpy.data.images.get(comp.OVERLAY_IMAGE)
        if img is not None:
            _set_pixels(img, out[::-1, :, :3], out[::-1, :, 3])


def _overlay_texture(path: str | None) -> np.ndarray:
    """The overlay's RGBA texture in [0, 1] (float32) from an image file OpenCV reads (grey,
    grey + alpha, BGR or BGRA; 8 or 16 bits), or a small lattice when no file is given."""
    import cv2

    if not path:
        s = 64
        yy, xx = np.mgrid[0:s, 0:s]
        tex = np.zeros((s, s, 4), np.float32)
        tex[(xx // 8 + yy // 8) % 2 == 0] = (200 / 255, 40 / 255, 40 / 255, 1.0)
        return tex
    raw = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if raw is None or raw.size == 0:
        raise JewelError("texture_overlay.texture", path, "an image file OpenCV reads")
    scale = float(np.iinfo(raw.dtype).max) if raw.dtype.kind in "ui" else 1.0
    img = raw.astype(np.float32) / scale
    if img.ndim == 2:
        img = img[..., None]
    channels = img.shape[2]
    if channels in (1, 2):  # grey (+ alpha)
        rgb = np.repeat(img[..., :1], 3, axis=2)
    else:
        rgb = img[..., 2::-1]  # BGR -> RGB
    alpha = img[..., -1:] if channels in (2, 4) else np.ones_like(img[..., :1])
    return np.ascontiguousarray(np.concatenate([rgb, alpha], axis=2), dtype=np.float32)


@bpy.app.handlers.persistent
def frame_change(scene, depsgraph=None):
    """``frame_change_pre``: refresh every preview scene's per-frame images (scrubbing)."""
    if scene is not None and scene.get("jewel_mirror_preview"):
        try:
            update_frame(scene, scene.frame_current)
        except Exception as e:  # noqa: BLE001 - a handler must never break playback
            print(f"jewel mirror preview: frame {scene.frame_current}: {e}")


def register_handler() -> None:
    handlers = bpy.app.handlers.frame_change_pre
    if frame_change not in handlers:
        handlers.append(frame_change)


def unregister_handler() -> None:
    handlers = bpy.app.handlers.frame_change_pre
    while frame_change in handlers:
        handlers.remove(frame_change)


def remove_preview(scene) -> None:
    """Delete a preview scene and its state."""
    _STATES.pop(scene.name, None)
    collections = list(scene.collection.children_recursive)  # parents before children
    objects = list(scene.objects)
    data = list({o.data.as_pointer(): o.data for o in objects if o.data is not None}.values())
    tree = compat.compositor_tree(scene) if compat.has("compositor_node_group") else None
    bpy.data.scenes.remove(scene)
    if tree is not None and tree.users == 0:  # 5.0 on: the compositor is a node group of its own
        bpy.data.node_groups.remove(tree)
    # what it made and nothing else uses any more: its collections, objects (the jewels' copies,
    # anchors, camera), their data, and the stone materials made for it
    for c in collections:
        if c.users == 0:
            bpy.data.collections.remove(c)
    for o in objects:
        if o.users == 0:
            bpy.data.objects.remove(o)
    bpy.data.batch_remove([d for d in data if d.users == 0])
    for m in [m for m in bpy.data.materials if PREVIEW_OF in m and m.users == 0]:
        bpy.data.materials.remove(m)
    # an image-based jewel's node group and view strip (made with its material)
    for coll in (bpy.data.node_groups, bpy.data.images):
        for d in [d for d in coll if PREVIEW_OF in d and d.users == 0]:
            coll.remove(d)
