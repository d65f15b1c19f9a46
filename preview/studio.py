# SPDX-License-Identifier: GPL-3.0-or-later
"""Studio renders in Blender: a jewel alone in a constant or equirectangular environment, seen
by the camera of the runtime mirror's studio renders (``runtime/src/studio.js``: the same
orbit, field of view and framing), rendered by Cycles (with dispersion: three renders at
per-channel IORs, :mod:`.reference`) or EEVEE. The gem benchmark's reference and peer.

:func:`studio_camera` is Blender-free (numpy): the camera of a view of bounds.
"""

from __future__ import annotations

import math

import numpy as np


def orbit_rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Camera-to-world rotation (columns: right, up, back): from the front (-Y) at yaw 0,
    counter-clockwise seen from above; pitch above the horizon (90: from above)."""
    y, p = math.radians(yaw_deg), math.radians(-pitch_deg)
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    m0 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])
    return rz @ rx @ m0


def studio_camera(view: dict, size, lo, hi) -> dict:
    """``{K, cam_to_world, position, distance}`` (metres) for ``view`` ``{yaw, pitch,
    distanceMm?, fov}`` of the bounds ``lo``, ``hi`` on a ``size`` = (W, H) picture."""
    W, H = size
    fov = float(view.get("fov", 30.0))
    fx = W / (2 * math.tan(math.radians(fov) / 2))
    K = np.array([[fx, 0, (W - 1) / 2], [0, fx, (H - 1) / 2], [0, 0, 1]])
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-5)
    half = math.atan(min(W, H) / (2 * fx))
    d = view.get("distanceMm")
    distance = d / 1000.0 if d is not None else 1.1 * radius / math.sin(half)
    M = orbit_rotation(float(view.get("yaw", 0.0)), float(view.get("pitch", 0.0)))
    return {"K": K, "cam_to_world": M, "position": centre + distance * M[:, 2], "distance": distance}


def jewel_bounds(root) -> tuple[np.ndarray, np.ndarray]:
    """The box of the jewel's meshes (world, metres): each mesh's box corners, transformed."""
    import mathutils

    pts = []
    for o in root.children_recursive:
        if o.type == "MESH":
            pts += [o.matrix_world @ mathutils.Vector(c) for c in o.bound_box]
    p = np.array([tuple(v) for v in pts])
    return p.min(axis=0), p.max(axis=0)


def build_studio(cfg, environment, view: dict, size, *, engine: str = "cycles", samples: int = 256, scene=None):
    """A scene with the jewel at the origin, the studio camera and ``environment`` (``[r, g,
    b]`` linear radiance or an image path) as the world; returns the scene."""
    import bpy
    import mathutils

    from ..addon import compat
    from ..addon.scene import create_jewel
    from .setup import _set_engine, picture_settings

    scene = scene or bpy.context.scene
    root = create_jewel(cfg, collection=scene.collection)
    bpy.context.view_layer.update()
    W, H = size
    cam = studio_camera(view, size, *jewel_bounds(root))
    data = bpy.data.cameras.new("JM Studio Camera")
    data.sensor_fit = "HORIZONTAL" if W >= H else "VERTICAL"
    data.sensor_width = data.sensor_height = 36.0
    data.lens = cam["K"][0, 0] * 36.0 / max(W, H)
    data.clip_start = max(cam["distance"] / 1000, 1e-5)
    data.clip_end = cam["distance"] * 100
    obj = bpy.data.objects.new("JM Studio Camera", data)
    scene.collection.objects.link(obj)
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = cam["cam_to_world"], cam["position"]
    obj.matrix_world = mathutils.Matrix(m.tolist())
    scene.camera = obj
    world = bpy.data.worlds.new("JM Studio World")
    scene.world = world
    compat.use_nodes(world)
    nt = world.node_tree
    bg = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeBackground")
    bg.inputs["Strength"].default_value = 1.0
    if isinstance(environment, (list, tuple)):
        bg.inputs["Color"].default_value = (*map(float, environment), 1.0)
    else:
        tex = nt.nodes.new("ShaderNodeTexEnvironment")
        tex.image = bpy.data.images.load(str(environment), check_existing=True)
        tex.interpolation = "Linear"
        nt.links.new(tex.outputs["Color"], bg.inputs["Color"])
    _set_engine(scene, engine, samples)
    if engine == "cycles":  # a reference: every caustic and bounce the stone has
        c = scene.cycles
        c.max_bounces = c.transmission_bounces = c.glossy_bounces = 64
        c.transparent_max_bounces = 16
        c.caustics_reflective = c.caustics_refractive = True
        c.blur_glossy = 0.0
        c.sample_clamp_indirect = 0.0
    picture_settings(scene, W, H, transparent=False)
    scene.render.use_compositing = False  # the render as it is: no compositor
    return scene


def render_studio(scene, png: str, dispersion: bool = True) -> np.ndarray:
    """The studio picture (RGB uint8, sRGB-encoded): with ``dispersion``, three renders at the
    stones' per-channel IORs combined (:func:`.render.render_channels`)."""
    from .dispersion import dispersive_stones
    from .render import render_channels

    stones = dispersive_stones(scene, 0.0)[0] if dispersion else {}
    return render_channels(scene, scene.frame_current, png, stones)


def stone_mask(scene, size) -> np.ndarray:
    """The pixels (H, W bool) at least half covered by a stone: each stone mesh's vertices
    projected by the scene's camera, their convex hull (a convex stone's silhouette)."""
    import cv2
    from bpy_extras.object_utils import world_to_camera_view

    W, H = size
    n = 4
    cover = np.zeros((H * n, W * n), np.uint8)
    for o in scene.objects:
        if o.type != "MESH" or not any(m is not None and m.jewel_material.kind == "gem" for m in o.data.materials):
            continue
        pts = []
        for v in o.data.vertices:
            p = world_to_camera_view(scene, scene.camera, o.matrix_world @ v.co)
            pts.append(((p.x * W - 0.5) * n + (n - 1) / 2, ((1 - p.y) * H - 0.5) * n + (n - 1) / 2))
        hull = cv2.convexHull(np.round(np.array(pts) * 16).astype(np.int32))
        cv2.fillConvexPoly(cover, hull, 1, lineType=cv2.LINE_8, shift=4)
    return cover.reshape(H, n, W, n).mean(axis=(1, 3)) >= 0.5
