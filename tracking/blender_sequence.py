# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender-rendered ground-truth sequences of a textured cloth, rendered with Cycles on the
CPU through the ``bpy`` module:

* :func:`render_sequence` — a subdivided plane that waves (a scripted sine) and tilts;
* :func:`render_cloth_simulation` — a cloth *simulated* by Blender (pinned along its top edge,
  gravity in the image plane, the top edge swaying, a sphere pushing into it from behind and
  a turbulent wind): wrinkles and folds the tracker has no model of, lit by a sun so that the
  folds shade.

Ground truth comes from the mesh itself: the anchor vertex's world position is projected by the
scene camera (``world_to_camera_view``; pixel centre convention, (0, 0) = centre of the top-left
pixel) and the plane's rotation relative to the first frame is expressed in OpenCV camera axes.
The camera matches the trackers' default intrinsics (focal 1.2 * max(width, height) px,
principal point at the centre), and the cloth is fronto-parallel on the first frame.

Only the two render functions need ``bpy``; importing this module does not.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np


@dataclass
class BlenderSequence:
    frames: list
    anchors: np.ndarray
    rotations: np.ndarray
    K: np.ndarray
    region: tuple
    anchor: tuple
    fps: float = 30.0
    visible: np.ndarray | None = None
    """(N,) False where the anchor is hidden by a fold of the cloth (simulation only)."""


def _scene(width: int, height: int, samples: int):
    """Factory-empty scene, Cycles on the CPU, a camera at (0, 0, 2) looking down -z with the
    trackers' default intrinsics; returns (scene, camera, K)."""
    import bpy

    from .homography import default_intrinsics

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.pixel_filter_width = 0.8
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "PNG"
    scene.world = bpy.data.worlds.new("black")
    K = default_intrinsics(width, height)
    cam_data = bpy.data.cameras.new("cam")
    cam_data.sensor_fit = "HORIZONTAL" if width >= height else "VERTICAL"
    cam_data.sensor_width = 36.0
    cam_data.lens = K[0, 0] * 36.0 / max(width, height)
    cam = bpy.data.objects.new("cam", cam_data)
    cam.location = (0.0, 0.0, 2.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    return scene, cam, K


def _cloth(scene, tex_path: str, half_w: float, half_h: float, n: int, lit: bool):
    """A textured n x n grid in the plane z = 0 (``half_w`` x ``half_h`` metres half sides);
    emission-only, or (``lit``) diffuse under a sun plus a third of the texture as emission."""
    import bpy

    xs = np.linspace(-half_w, half_w, n)
    ys = np.linspace(-half_h, half_h, n)
    gx, gy = np.meshgrid(xs, ys)
    verts = np.c_[gx.ravel(), gy.ravel(), np.zeros(gx.size)]
    faces = [
        (j * n + i, j * n + i + 1, (j + 1) * n + i + 1, (j + 1) * n + i) for j in range(n - 1) for i in range(n - 1)
    ]
    mesh = bpy.data.meshes.new("cloth")
    mesh.from_pydata(verts.tolist(), [], faces)
    uv = mesh.uv_layers.new(name="UVMap")
    for poly in mesh.polygons:
        for li in poly.loop_indices:
            v = mesh.loops[li].vertex_index
            uv.data[li].uv = ((verts[v, 0] + half_w) / (2 * half_w), (verts[v, 1] + half_h) / (2 * half_h))
    cloth = bpy.data.objects.new("cloth", mesh)
    scene.collection.objects.link(cloth)
    mat = bpy.data.materials.new("cloth")
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    em = nt.nodes.new("ShaderNodeEmission")
    tx = nt.nodes.new("ShaderNodeTexImage")
    tx.image = bpy.data.images.load(tex_path)
    tx.interpolation = "Linear"
    nt.links.new(tx.outputs["Color"], em.inputs["Color"])
    if lit:
        em.inputs["Strength"].default_value = 0.35
        df = nt.nodes.new("ShaderNodeBsdfDiffuse")
        add = nt.nodes.new("ShaderNodeAddShader")
        nt.links.new(tx.outputs["Color"], df.inputs["Color"])
        nt.links.new(em.outputs["Emission"], add.inputs[0])
        nt.links.new(df.outputs["BSDF"], add.inputs[1])
        nt.links.new(add.outputs["Shader"], out.inputs["Surface"])
        sun_data = bpy.data.lights.new("sun", "SUN")
        sun_data.energy = 2.2
        sun_data.angle = 0.0
        sun = bpy.data.objects.new("sun", sun_data)
        sun.rotation_euler = (np.radians(-30.0), np.radians(25.0), 0.0)
        scene.collection.objects.link(sun)
    else:
        nt.links.new(em.outputs["Emission"], out.inputs["Surface"])
    mesh.materials.append(mat)
    return cloth, mesh, verts


def _pixel(scene, cam, world_point, width: int, height: int):
    from bpy_extras.object_utils import world_to_camera_view

    co = world_to_camera_view(scene, cam, world_point)
    return co.x * width - 0.5, (1.0 - co.y) * height - 0.5


def _region(corners, shrink: float = 0.1) -> tuple:
    px, py = [c[0] for c in corners], [c[1] for c in corners]
    x0, x1, y0, y1 = min(px), max(px), min(py), max(py)
    dx, dy = shrink * (x1 - x0), shrink * (y1 - y0)
    return (float(np.ceil(x0 + dx)), float(np.ceil(y0 + dy)), float(np.floor(x1 - dx)), float(np.floor(y1 - dy)))


def _render(scene, path: str):
    import bpy
    import cv2

    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    return cv2.imread(path, cv2.IMREAD_COLOR)


def render_sequence(
    out_dir: str,
    width: int = 160,
    height: int = 120,
    n_frames: int = 8,
    samples: int = 1,
    image: str = "astronaut",
    wave: float = 0.04,
    tilt_deg: float = 12.0,
    seed: int = 0,
) -> BlenderSequence:
    """Render ``n_frames`` of a waving, tilting textured cloth; return frames and ground truth.
    Resets the current Blender session to an empty factory scene."""
    import bpy
    import cv2
    from mathutils import Euler

    from .synthetic import texture

    os.makedirs(out_dir, exist_ok=True)
    tex_path = os.path.join(out_dir, "cloth_texture.png")
    cv2.imwrite(tex_path, texture(image, 512, 512, 0.0))
    scene, cam, K = _scene(width, height, samples)
    # cloth: a grid filling ~60 % of the view at depth 2 m
    half_w = 0.6 * (width / 2) * 2.0 / K[0, 0]
    n = 48
    cloth, mesh, verts = _cloth(scene, tex_path, half_w, half_w * 0.75, n, lit=False)
    ai = (n // 2) * n + (n // 2 + n // 6)  # anchor vertex, right of centre
    C = np.diag([1.0, -1.0, -1.0])
    frames, anchors, rots = [], [], []
    for f in range(n_frames):
        t = f / max(n_frames - 1, 1)
        z = wave * np.sin(2 * np.pi * (verts[:, 0] / (2 * half_w) + 0.5 * t)) * t
        mesh.vertices.foreach_set("co", np.c_[verts[:, :2], z].ravel())
        mesh.update()
        cloth.rotation_euler = Euler(
            (np.radians(tilt_deg) * t, np.radians(0.5 * tilt_deg) * t, np.radians(tilt_deg) * t), "XYZ"
        )
        cloth.location = (0.02 * t, -0.01 * t, 0.0)
        bpy.context.view_layer.update()
        frames.append(_render(scene, os.path.join(out_dir, f"frame_{f:04d}.png")))
        if f == 0:  # region: the cloth's projection on the first frame, shrunk by 10 %
            region = _region(
                [
                    _pixel(scene, cam, cloth.matrix_world @ mesh.vertices[i].co, width, height)
                    for i in (0, n - 1, n * (n - 1), n * n - 1)
                ]
            )
        anchors.append(_pixel(scene, cam, cloth.matrix_world @ mesh.vertices[ai].co, width, height))
        R = np.array(cloth.matrix_world.to_3x3().normalized())
        rots.append(C @ R @ C)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    a0 = tuple(float(v) for v in anchors[0])
    return BlenderSequence(frames, np.array(anchors), np.array(rots), K, region, a0)


def render_cloth_simulation(
    out_dir: str,
    width: int = 320,
    height: int = 240,
    n_frames: int = 60,
    samples: int = 4,
    image: str = "astronaut",
    seed: int = 0,
    push: float = 0.5,
    sway: float = 0.1,
    wind: float = 60.0,
    resolution: int = 40,
    progress=None,
) -> BlenderSequence:
    """A cloth simulated by Blender (its cloth modifier): a square sheet hanging from its
    pinned top edge in front of the camera (gravity along the image's down), the top edge
    swaying by ``sway`` metres, a sphere pushing ``push`` metres into it from behind and a
    turbulent wind of strength ``wind`` (``seed`` varies the sphere's path and the wind's
    noise); ``push`` and ``sway`` are fractions of the sheet's half side. Ground truth: the
    anchor vertex's image position from the simulated mesh
    (evaluated per frame), and whether the camera sees it (a ray cast: a fold in front of it
    hides it). The first frame is the sheet at rest, fronto-parallel. Rotations are the
    identity (the sheet's own motion has no single rotation)."""
    import bpy
    import cv2

    from .synthetic import texture

    rng = np.random.default_rng(seed)
    os.makedirs(out_dir, exist_ok=True)
    tex_path = os.path.join(out_dir, "cloth_texture.png")
    cv2.imwrite(tex_path, texture(image, 512, 512, 0.0))
    scene, cam, K = _scene(width, height, samples)
    scene.gravity = (0.0, -9.81, 0.0)
    scene.frame_start, scene.frame_end = 1, n_frames
    half = 0.8 * (height / 2) * 2.0 / K[1, 1]
    push, sway = push * half, sway * half
    n = resolution
    cloth, mesh, verts = _cloth(scene, tex_path, half, half, n, lit=True)
    pin = cloth.vertex_groups.new(name="pin")
    pin.add([int(i) for i in np.flatnonzero(verts[:, 1] > half - 1e-9)], 1.0, "REPLACE")
    mod = cloth.modifiers.new("cloth", "CLOTH")
    st = mod.settings
    st.vertex_group_mass = "pin"
    st.quality = 6
    st.mass = 0.15
    st.tension_stiffness = st.compression_stiffness = 15.0
    st.bending_stiffness = 0.01
    st.air_damping = 1.0
    mod.collision_settings.use_self_collision = False
    mod.point_cache.frame_start, mod.point_cache.frame_end = 1, n_frames
    # the sheet's top edge sways (pinned vertices follow the object)
    for f in range(1, n_frames + 1):
        ph = 2 * np.pi * (f - 1) / 60.0
        cloth.location = (sway * np.sin(ph), 0.3 * sway * np.sin(1.7 * ph), 0.0)
        cloth.keyframe_insert("location", frame=f)
    # a sphere coming from behind, pushing a bulge through the sheet and moving across it
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.35 * half, location=(0, 0, -0.6 * half))
    ball = bpy.context.active_object
    ball.modifiers.new("collision", "COLLISION")
    ball.hide_render = True
    p0 = rng.uniform(-0.3, 0.3, 2) * half
    p1 = rng.uniform(-0.3, 0.3, 2) * half
    for f, z in (
        (1, -0.6 * half),
        (n_frames // 4, -0.6 * half),
        (n_frames // 2, -0.35 * half + push),
        (3 * n_frames // 4, -0.35 * half + push),
        (n_frames, -0.6 * half),
    ):
        s = f / n_frames
        ball.location = (p0[0] + s * (p1[0] - p0[0]), p0[1] + s * (p1[1] - p0[1]), z)
        ball.keyframe_insert("location", frame=f)
    if wind > 0:
        bpy.ops.object.effector_add(type="WIND", location=(0, 0, -1.0))
        w = bpy.context.active_object
        w.rotation_euler = (0.0, 0.0, 0.0)  # blowing along +z, towards the camera
        w.field.strength = wind
        w.field.noise = 2.0
        w.field.seed = int(seed) + 1
    ai = (n // 2) * n + (n // 2 + n // 6)  # anchor vertex, right of centre
    frames, anchors, vis = [], [], []
    origin = cam.matrix_world.translation
    for f in range(1, n_frames + 1):
        scene.frame_set(f)
        dg = bpy.context.evaluated_depsgraph_get()
        ev = cloth.evaluated_get(dg)
        mw = ev.matrix_world
        me = ev.to_mesh()  # the simulated mesh (``ev.data`` would be the one at rest)
        co = [mw @ v.co for v in me.vertices]
        ev.to_mesh_clear()
        frames.append(_render(scene, os.path.join(out_dir, f"frame_{f:04d}.png")))
        if f == 1:
            region = _region([_pixel(scene, cam, co[i], width, height) for i in (0, n - 1, n * (n - 1), n * n - 1)])
        p = co[ai]
        anchors.append(_pixel(scene, cam, p, width, height))
        d = p - origin
        hit, loc, *_ = scene.ray_cast(dg, origin, d.normalized(), distance=d.length + 1.0)
        vis.append(bool(hit and (loc - p).length < 0.01 * half))
        if progress:
            progress(f, n_frames)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    a0 = tuple(float(v) for v in anchors[0])
    rots = np.repeat(np.eye(3)[None], n_frames, axis=0)
    return BlenderSequence(frames, np.array(anchors), rots, K, region, a0, visible=np.array(vis))
