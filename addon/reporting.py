# SPDX-License-Identifier: GPL-3.0-or-later
"""Product reports of Blender jewels, with a rendered picture.

The numbers come from the domain (:mod:`~jewel_mirror.domain.weights`,
:mod:`~jewel_mirror.domain.report`); this module adds the picture, rendered with Cycles in a
temporary studio scene that links the jewel's collection, so the user's scenes, cameras and
render settings are never touched.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import bpy
import numpy as np

from ..domain import report as jreport
from ..domain import weights as jweights
from . import compat, scene
from .output import quiet_stdout


class _Progress:
    """The window manager's progress bar, or nothing when there is none."""

    def __init__(self, wm, steps: int):
        self.wm = wm
        if wm is not None:
            wm.progress_begin(0, steps)

    def step(self, i: int):
        if self.wm is not None:
            self.wm.progress_update(i)

    def end(self):
        if self.wm is not None:
            self.wm.progress_end()


def compute_report(root) -> dict:
    built = scene.built_jewel(root)
    return jreport.product_report(built, jweights.jewel_weights(built, root.jewel.min_gap))


def update_report(root, wm=None) -> dict:
    progress = _Progress(wm, 2)
    try:
        report = compute_report(root)
        progress.step(1)
        root.jewel.report_json = json.dumps(report)
    finally:
        progress.end()
    return report


def jewel_bounds(root) -> np.ndarray:
    """(2, 3) world bounding box of the jewel's meshes, metres."""
    points = []
    for obj in root.users_collection[0].all_objects:
        if obj.type == "MESH" and obj.data.vertices:
            m = np.array(obj.matrix_world)
            v = np.empty(len(obj.data.vertices) * 3, dtype=np.float64)
            obj.data.vertices.foreach_get("co", v)
            v = v.reshape(-1, 3)
            points.append(v @ m[:3, :3].T + m[:3, 3])
    if not points:
        return np.zeros((2, 3))
    allp = np.concatenate(points)
    return np.stack([allp.min(axis=0), allp.max(axis=0)])


def cycles_still(scene, size: int, samples: int, bounces: int = 16) -> None:
    """Set ``scene`` up for a square PNG still with Cycles on the CPU: ``bounces`` for
    transmission (stones need many), half as many glossy, no denoising, Standard view."""
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = bounces
    scene.cycles.transmission_bounces = bounces
    scene.cycles.glossy_bounces = max(1, bounces // 2)
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.view_settings.view_transform = "Standard"


STUDIO_LENS_MM = 85.0


def studio_rig(
    scene,
    prefix: str,
    centre,
    radius: float,
    direction,
    lights,
    energy: float,
    light_size: float,
    light_distance: float,
    lens: float = STUDIO_LENS_MM,
    sensor: float | None = None,
    fill: float = 1 / 1.05,
) -> list:
    """An 85 mm camera looking at ``centre`` along ``-direction``, framing a sphere of ``radius``
    (m) to ``fill`` of the half field of view, and area lights ``((offset, weight), ...)`` at
    ``centre + offset * radius * light_distance`` aimed at ``centre``, of power
    ``weight * energy * (radius / 1 cm)^2`` W and size ``light_size * radius``; linked to
    ``scene``, the camera made active. Returns the (collection, datablock) pairs it made,
    objects before their data (remove them in that order)."""
    from mathutils import Vector

    made = []
    centre, direction = Vector(centre), Vector(direction).normalized()
    cam_data = bpy.data.cameras.new(f"{prefix} Camera")
    cam_data.lens = lens
    if sensor is not None:
        cam_data.sensor_width, cam_data.sensor_fit = sensor, "HORIZONTAL"
    fov = 2 * math.atan(cam_data.sensor_width / (2 * cam_data.lens))
    distance = radius / math.sin(fov / 2) / fill if sensor is None else radius / math.tan(fov / 2) / fill
    cam_data.clip_start = distance * 0.01
    cam_data.clip_end = distance * 10
    cam = bpy.data.objects.new(f"{prefix} Camera", cam_data)
    made += [(bpy.data.objects, cam), (bpy.data.cameras, cam_data)]
    scene.collection.objects.link(cam)
    cam.location = centre + direction * distance
    cam.rotation_euler = (-direction).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    for i, (offset, weight) in enumerate(lights):
        light_data = bpy.data.lights.new(f"{prefix} Light {i}", "AREA")
        light_data.energy = weight * energy * (radius / 0.01) ** 2
        light_data.size = radius * light_size
        light = bpy.data.objects.new(f"{prefix} Light {i}", light_data)
        made += [(bpy.data.objects, light), (bpy.data.lights, light_data)]
        scene.collection.objects.link(light)
        light.location = centre + Vector(offset) * radius * light_distance
        light.rotation_euler = (centre - light.location).to_track_quat("-Z", "Y").to_euler()
    return made


def render_picture(root, size: int = 384, samples: int = 32) -> bytes:
    """A PNG of the jewel rendered with Cycles (CPU) in a temporary studio scene."""
    from mathutils import Vector

    bounds = jewel_bounds(root)
    centre = Vector(((bounds[0] + bounds[1]) / 2).tolist())
    radius = max(float(np.linalg.norm(bounds[1] - bounds[0])) / 2, 1e-4)
    studio = bpy.data.scenes.new(f"JM Report {root.name}")
    made = []
    try:
        studio.collection.children.link(root.users_collection[0])
        cycles_still(studio, size, samples, bounces=16)
        world = bpy.data.worlds.new("JM Report World")
        made.append((bpy.data.worlds, world))
        compat.use_nodes(world)
        world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.8, 0.8, 0.82, 1.0)
        world.node_tree.nodes["Background"].inputs["Strength"].default_value = 1.0
        studio.world = world
        direction = Vector((0.35, -1.0, 0.75)).normalized()
        made += studio_rig(
            studio,
            "JM Report",
            centre,
            radius,
            direction,
            (((1.0, -1.0, 1.5), 1.0), ((-1.5, -0.5, 1.0), 0.5), ((0.0, 1.5, 2.0), 0.7)),
            energy=60.0,
            light_size=2.0,
            light_distance=3.0,
        )
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "picture.png"
            studio.render.filepath = str(path)
            with quiet_stdout():
                bpy.ops.render.render(write_still=True, scene=studio.name)
            return path.read_bytes()
    finally:
        bpy.data.scenes.remove(studio)
        for data, block in made:  # objects were added before their data: remove them first
            data.remove(block)


def write_report(
    root, directory: str | Path, size: int = 384, samples: int = 32, wm=None, picture: bool = True
) -> list[Path]:
    """NAME.report.json, .csv, .html (with the picture) and NAME.png in ``directory``."""
    progress = _Progress(wm, 3)
    try:
        report = compute_report(root)
        root.jewel.report_json = json.dumps(report)
        progress.step(1)
        png = render_picture(root, size, samples) if picture else None
        progress.step(2)
        return jreport.write_all(report, directory, png)
    finally:
        progress.end()
