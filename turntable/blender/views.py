# SPDX-License-Identifier: GPL-3.0-or-later
"""Views of an imported image-based jewel as Blender draws them (bpy): the reconstruction
folder imported with its "JM Image-Based" material (:func:`.model.import_model`), seen from the
capture camera at any turntable angle, rendered by Cycles on a transparent film. What the
benchmark compares with held-out photographs, beside the runtime mirror's views
(:mod:`jewel_mirror.turntable.mirror_views`): the colour comes back premultiplied, linear, with
its coverage, for :func:`jewel_mirror.turntable.mirror_views.over` to put on any backdrop.

``python -c "from jewel_mirror.turntable.blender import views; views.main(FOLDER, OUT, ANGLES,
MODES)"`` renders in a child process (Blender's own) and writes ``OUT`` (``.npz``: per blend
mode ``colour_MODE``, ``alpha_MODE``, ``ms_MODE``; and ``angles``).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

FILTER, FILTER_PX = "GAUSSIAN", 0.01
"""Cycles' pixel filter for these views: one point at each pixel's centre, as the runtime
draws a pixel (the captures already carry their own filter; Blender's default 1.5 px would
blur them again, and a box over the pixel misses the captures at their own angles by 8 dB
more on the brooch). One sample a pixel is then all there is to take."""


def camera_for(K, size, pose):
    """A Blender camera object for OpenCV intrinsics ``K`` (pixel centres at integers), image
    ``size`` (W, H) and ``pose`` (4x4, the jewel's frame in mm to the OpenCV camera)."""
    import bpy

    from ...addon.camera import camera_data

    data = camera_data("JM View Camera", K[0][0], K[0][2], K[1][2], size)
    data.clip_start, data.clip_end = 0.001, 100.0
    cam = bpy.data.objects.new("JM View Camera", data)
    bpy.context.scene.collection.objects.link(cam)
    set_pose(cam, pose)
    return cam


def set_pose(cam, pose) -> None:
    """Place ``cam`` at ``pose`` (the jewel's frame in mm to the OpenCV camera)."""
    from mathutils import Matrix

    T = np.asarray(pose, float)
    R, t = T[:3, :3], T[:3, 3]
    M = np.eye(4)
    M[:3, :3] = R.T @ np.diag([1.0, -1.0, -1.0])  # Blender's camera looks down -Z, Y up
    M[:3, 3] = -R.T @ t / 1000.0
    cam.matrix_world = Matrix(M.tolist())


def render_views(folder, angles, blend: str = "linear", samples: int = 1, engine: str = "cycles"):
    """The reconstruction in ``folder`` drawn by its material from the capture camera at each
    of ``angles`` (degrees) by ``engine`` (``cycles``, or ``eevee`` with ``samples`` samples):
    (colour (N, H, W, 3) linear premultiplied, alpha (N, H, W), the median ms a view)."""
    return render_blends(folder, angles, [blend], samples, engine)[blend]


def render_blends(folder, angles, blends, samples: int = 1, engine: str = "cycles") -> dict:
    """:func:`render_views` for each blend mode of ``blends`` in one Blender session (the
    material's ``Blend Mode`` set between them): ``{mode: (colour, alpha, ms)}``."""
    import bpy

    from ...addon import compat
    from ...nodes import ibr
    from ...session import blender_session
    from ..camera import view_pose
    from . import model

    folder = Path(folder)
    m = json.loads((folder / "model.json").read_text(encoding="utf-8"))
    blender_session()
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    obj = model.import_model(folder, blend=blends[0])
    group = ibr.group_node(obj.active_material)
    W, H = (int(v) for v in m["image_size"])
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = int(samples)
    sc.cycles.use_adaptive_sampling = False
    sc.cycles.use_denoising = False
    sc.cycles.max_bounces = 0  # an emission seen by the camera: nothing bounces
    sc.cycles.pixel_filter_type = FILTER
    sc.cycles.filter_width = FILTER_PX
    sc.render.resolution_x, sc.render.resolution_y = W, H
    sc.render.resolution_percentage = 100
    sc.render.film_transparent = True
    sc.render.dither_intensity = 0.0
    sc.view_settings.view_transform = "Standard"
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.image_settings.color_depth = "32"
    sc.render.image_settings.exr_codec = "ZIP"
    k = m["intrinsics"]
    K = [[k["fx"], k.get("skew", 0.0), k["cx"]], [0.0, k["fy"], k["cy"]], [0.0, 0.0, 1.0]]
    if engine == "eevee":
        sc.render.engine = compat.eevee_engine()
        sc.eevee.taa_render_samples = max(1, int(samples))
        sc.render.filter_size = FILTER_PX
    cam = camera_for(K, (W, H), view_pose(m["camera"], 0.0))
    sc.camera = cam
    obj.matrix_world.identity()
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for blend in blends:
            group.inputs["Blend Mode"].default_value = float(ibr.MODES[blend])
            colour, alpha, ms = [], [], []
            for i, a in enumerate(angles):
                set_pose(cam, view_pose(m["camera"], float(a)))
                sc.render.filepath = str(Path(tmp) / f"v{i}.exr")
                t0 = time.perf_counter()
                bpy.ops.render.render(write_still=True)
                ms.append(1000 * (time.perf_counter() - t0))
                img = bpy.data.images.load(sc.render.filepath)
                px = np.array(img.pixels[:], np.float32).reshape(H, W, 4)[::-1]
                bpy.data.images.remove(img)
                colour.append(px[..., :3])
                alpha.append(px[..., 3])
            out[blend] = (np.stack(colour), np.stack(alpha), float(np.median(ms)))
    return out


def main(folder, out, angles, blends=("linear",), samples: int = 1, engine: str = "cycles") -> None:
    """:func:`render_blends` written to ``out`` (.npz), for a parent process."""
    arrays = {"angles": np.asarray(angles, float)}
    for blend, (colour, alpha, ms) in render_blends(folder, angles, list(blends), samples, engine).items():
        arrays.update({f"colour_{blend}": colour, f"alpha_{blend}": alpha, f"ms_{blend}": ms})
    np.savez_compressed(out, **arrays)
