# SPDX-License-Identifier: GPL-3.0-or-later
"""Ground-truth turntable captures of the project's parametric jewels, rendered with Cycles (CPU).

``render(config, folder, step=2, half_range=90, size=128, samples=16, heldout=...)`` builds the
jewel (:func:`jewel_mirror.addon.scene.create_jewel`), stands it upright facing the camera
(``upright``: its +Z turned to -Y; ``"auto"``: when it lies flat, thinnest along Z), centres
it on the turntable axis (world Z), and renders with
a fixed camera raised by ``elevation`` (20 degrees by default, as product turntable rigs look
slightly down at the jewel) and fixed lights (the report's studio rig,
:func:`jewel_mirror.addon.reporting.studio_rig`): views at ``-half_range .. +half_range`` every ``step`` degrees
(the paper: 2 degrees over +-90, 91 views), held-out views at other angles, the empty background
(the jewel hidden), calibration board photos (a chessboard through the same intrinsics, drawn
with OpenCV at 4x the size), and ``truth.npz`` (the true mesh in mm in the turntable frame at
angle 0). ``backdrop``: the backdrop's linear RGB colour; ``see_through``: the backdrop is seen
through the stones too (a real backdrop behind the jewel; by default only camera rays see it and
refractions see the studio); ``second_backdrop``: a colour, every view rendered again in front
of it (the capture's ``second_backdrop`` set, for triangulation matting). Writes a capture
folder (:mod:`jewel_mirror.turntable.capture`) with the intrinsics and the rig given.

Command line: ``python -m jewel_mirror.turntable.blender.render_capture CONFIG FOLDER [--step 8]
[--half-range 88] [--size 96] [--samples 8] [--backdrop R,G,B] [--second-backdrop R,G,B]
[--see-through]``.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from ...addon.output import quiet_stdout
from ..synthetic import board_images

SENSOR_MM = 36.0
BACKDROP = (0.05, 0.35, 0.08)
"""The backdrop's colour (linear RGB): green, as a chroma-key cloth."""
LENS_MM = 85.0  # = addon.reporting.STUDIO_LENS_MM


def render(
    config,
    folder,
    step=2.0,
    half_range=90.0,
    size=128,
    samples=16,
    heldout=None,
    upright="auto",
    elevation=20.0,
    progress=print,
    denoise=True,
    seed=0,
    tilted=(),
    backdrop=BACKDROP,
    second_backdrop=None,
    see_through=False,
):
    import bpy
    from mathutils import Euler, Vector

    from ...addon import compat, reporting, scene
    from ...domain import config as jconfig
    from ...session import blender_session
    from .. import capture as jcap

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    blender_session()
    cfg = jconfig.load(config) if not hasattr(config, "parts") else config
    root = scene.create_jewel(cfg)
    bpy.context.view_layer.update()
    turn = bpy.data.objects.new("JM Turntable", None)
    bpy.context.scene.collection.objects.link(turn)
    if upright == "auto":  # a jewel lying flat (thinnest along Z, e.g. a brooch) is stood up
        b0 = reporting.jewel_bounds(root)
        upright = bool(np.argmin(b0[1] - b0[0]) == 2)
    rot = Euler((math.pi / 2 if upright else 0.0, 0, 0)).to_matrix().to_4x4()
    root.matrix_world = rot
    bpy.context.view_layer.update()
    b = reporting.jewel_bounds(root)
    centre = Vector(((b[0] + b[1]) / 2).tolist())
    root.matrix_world = rot
    root.location = -centre
    root.parent = turn
    bpy.context.view_layer.update()
    b = reporting.jewel_bounds(root)
    radius_m = float(np.linalg.norm(b[1] - b[0])) / 2
    sc = bpy.context.scene
    reporting.cycles_still(sc, size, samples, bounces=8)
    # the "true images": path-tracing noise (sparkles through the crystal) is not the jewel's,
    # and differs from view to view; OpenImageDenoise removes it
    sc.cycles.use_denoising = bool(denoise)
    # every shot its own noise, as every photograph has its own: shot k renders with seed
    # ``seed + k`` (one seed for all made neighbouring views' noise alike, and a blend of two
    # captures matched a held-out view's noise it could not know; another ``seed``: the same
    # views with other noise, the reference's own floor)
    shots = iter(range(int(seed), int(seed) + 1_000_000))
    if denoise:
        sc.cycles.denoiser = "OPENIMAGEDENOISE"
    world = bpy.data.worlds.new("JM Capture World")
    compat.use_nodes(world)
    # camera rays see a green backdrop (the known background); reflections and refractions
    # see a neutral studio, so the metal does not mirror the backdrop colour
    wn, wl = world.node_tree.nodes, world.node_tree.links
    studio = wn["Background"]
    studio.inputs["Color"].default_value = (0.6, 0.6, 0.62, 1.0)
    backdrop_node = wn.new("ShaderNodeBackground")
    backdrop_node.inputs["Color"].default_value = (*backdrop, 1.0)
    lp = wn.new("ShaderNodeLightPath")
    mix = wn.new("ShaderNodeMixShader")
    if see_through:  # a real backdrop behind the jewel: seen through its stones too
        seen = wn.new("ShaderNodeMath")
        seen.operation = "MAXIMUM"
        wl.new(lp.outputs["Is Camera Ray"], seen.inputs[0])
        wl.new(lp.outputs["Is Transmission Ray"], seen.inputs[1])
        wl.new(seen.outputs[0], mix.inputs[0])
    else:
        wl.new(lp.outputs["Is Camera Ray"], mix.inputs[0])
    wl.new(studio.outputs[0], mix.inputs[1])
    wl.new(backdrop_node.outputs[0], mix.inputs[2])
    wl.new(mix.outputs[0], wn["World Output"].inputs["Surface"])
    sc.world = world
    # the report's studio rig (85 mm lens, three area lights), framing the jewel to 80 %
    e = math.radians(elevation)
    reporting.studio_rig(
        sc,
        "JM Capture",
        (0.0, 0.0, 0.0),
        radius_m,
        (0.0, -math.cos(e), math.sin(e)),
        (((1.0, -1.5, 1.5), 1.0), ((-1.5, -1.0, 0.5), 0.5), ((0.3, 1.0, 2.0), 0.6)),
        energy=40.0,
        light_size=1.0,
        light_distance=4.0,
        lens=LENS_MM,
        sensor=SENSOR_MM,
        fill=0.8,
    )
    d_m = sc.camera.location.length
    f_px = LENS_MM / SENSOR_MM * size
    K = np.array([[f_px, 0, size / 2 - 0.5], [0, f_px, size / 2 - 0.5], [0, 0, 1.0]])
    camera = {"distance": d_m * 1000, "elevation": elevation, "offset": [0.0, 0.0], "roll": 0.0}

    def shot(name, angle=None, tilt=0.0):
        if angle is not None:  # Euler XYZ: Rz(angle) Rx(tilt), calibration.view_pose's pose
            turn.rotation_euler = (math.radians(tilt), 0, math.radians(angle))
        sc.cycles.seed = next(shots)
        with tempfile.TemporaryDirectory() as tmp:
            p = Path(tmp) / "f.png"
            sc.render.filepath = str(p)
            with quiet_stdout():
                bpy.ops.render.render(write_still=True)
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(p.read_bytes())

    n = int(round(2 * half_range / step)) + 1
    angles = [-half_range + i * step for i in range(n)]
    views = []
    for i, a in enumerate(angles):
        name = f"views/view_{a:+07.2f}.png"
        shot(name, a)
        views.append({"file": name, "angle": a})
        progress(f"view {i + 1}/{n} at {a:g} deg")
    if heldout is None:
        heldout = [a + step / 2 for a in angles[: -1 : max(1, len(angles) // 4)]]
    held = []
    for a in heldout:
        name = f"heldout/held_{a:+07.2f}.png"
        shot(name, a)
        held.append({"file": name, "angle": float(a)})
    progress(f"{len(held)} held-out views")
    tilt_views = []
    for a, tilt in tilted:  # the second axis: (angle, tilt) views for the visual hull
        name = f"tilted/tilt_{tilt:+06.1f}_{a:+07.2f}.png"
        shot(name, a, tilt)
        tilt_views.append({"file": name, "angle": float(a), "tilt": float(tilt)})
    if tilt_views:
        progress(f"{len(tilt_views)} tilted views")
    # the true mesh at angle 0 (turntable frame, mm) before hiding the jewel
    turn.rotation_euler = (0, 0, 0)
    bpy.context.view_layer.update()
    deps = bpy.context.evaluated_depsgraph_get()
    verts, faces, off = [], [], 0
    names = [o.name for o in root.users_collection[0].all_objects]
    for name in names:
        obj = bpy.data.objects[name]
        if obj.type != "MESH":
            continue
        ev = obj.evaluated_get(deps)
        me = ev.to_mesh()
        me.calc_loop_triangles()
        m = np.array(obj.matrix_world)
        v = np.array([vv.co[:] for vv in me.vertices]) if len(me.vertices) else np.zeros((0, 3))
        tri = np.array([t.vertices[:] for t in me.loop_triangles], int).reshape(-1, 3)
        ev.to_mesh_clear()
        if len(v) == 0:
            continue
        verts.append((v @ m[:3, :3].T + m[:3, 3]) * 1000)
        faces.append(tri + off)
        off += len(v)
    np.savez(folder / "truth.npz", vertices=np.concatenate(verts), faces=np.concatenate(faces))
    for name in names:
        bpy.data.objects[name].hide_render = True
    shot("background.png")
    second = None
    if second_backdrop is not None:  # every view again in front of the second backdrop
        backdrop_node.inputs["Color"].default_value = (*second_backdrop, 1.0)
        shot("second_backdrop/background.png")
        for name in names:
            bpy.data.objects[name].hide_render = False
        second = {"background": "second_backdrop/background.png", "views": []}
        for v in views:
            name = v["file"].replace("views/", "second_backdrop/", 1)
            shot(name, v["angle"])
            second["views"].append({"file": name, "angle": v["angle"]})
        progress(f"{len(views)} views in front of the second backdrop")
    calib = board_images(K, size, folder)
    jcap.write_manifest(
        folder,
        {
            "axis": [0, 0, 1],
            "views": views,
            "background": "background.png",
            "intrinsics": {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]},
            "calibration": calib,
            "camera": camera,
            "heldout": held,
            "truth": "truth.npz",
            **({"tilted": tilt_views} if tilt_views else {}),
            **({"second_backdrop": second} if second else {}),
            "source": {"jewel": cfg.name, "samples": samples, "renderer": "Cycles CPU"},
        },
    )
    progress(f"wrote {folder}")
    return folder


if __name__ == "__main__":
    import argparse
    import os
    import sys

    p = argparse.ArgumentParser(description="render a turntable capture of a jewel file")
    p.add_argument("config")
    p.add_argument("folder")
    p.add_argument("--step", type=float, default=2.0)
    p.add_argument("--half-range", type=float, default=90.0)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument(
        "--tilts",
        default="",
        help="second axis: tilts in degrees, e.g. -60,60, each " "a full turn of tilted views (for the visual hull)",
    )
    p.add_argument("--tilt-step", type=float, default=8.0)
    p.add_argument("--backdrop", default=",".join(map(str, BACKDROP)), help="linear R,G,B of the backdrop")
    p.add_argument("--second-backdrop", default="", help="R,G,B: every view again in front of it (matting)")
    p.add_argument("--see-through", action="store_true", help="the backdrop seen through the stones too")
    a = p.parse_args()

    def rgb(text):
        return tuple(float(x) for x in text.split(","))

    tilts = [float(x) for x in a.tilts.split(",") if x.strip()]
    n = max(1, int(round(360.0 / a.tilt_step)))
    render(
        a.config,
        a.folder,
        a.step,
        a.half_range,
        a.size,
        a.samples,
        progress=lambda m: print(m, file=sys.stderr, flush=True),
        tilted=[(-180.0 + k * 360.0 / n, t) for t in tilts for k in range(n)],
        backdrop=rgb(a.backdrop),
        second_backdrop=rgb(a.second_backdrop) if a.second_backdrop else None,
        see_through=a.see_through,
    )
    sys.stdout.flush()
    os._exit(0)
