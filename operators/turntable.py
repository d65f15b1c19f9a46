# SPDX-License-Identifier: GPL-3.0-or-later
"""``jewel.import_capture``: import a turntable capture folder as an image-based jewel.

Pick the capture folder (the one holding ``manifest.json``). The reconstruction
(:mod:`jewel_mirror.turntable.pipeline`) runs and its outputs go to ``CAPTURE/reconstruction``
(atomically), then the hull is imported with the "JM Image-Based" material; a folder that
already holds a ``model.json`` (a reconstruction) is imported directly. The blend mode and the
Bezier steepness end up as the material's properties (the group node's inputs).
"""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..domain.errors import JewelError


class JEWEL_OT_import_capture(bpy.types.Operator, ImportHelper):
    """Import a turntable capture folder (manifest.json) as an image-based jewel"""

    bl_idname = "jewel.import_capture"
    bl_label = "Import Turntable Capture"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(subtype="DIR_PATH")
    filename_ext = ""
    use_filter_folder = True
    filter_glob: StringProperty(default="manifest.json;model.json", options={"HIDDEN"})
    blend: EnumProperty(
        name="Blend",
        items=[
            ("nearest", "Nearest", ""),
            ("linear", "Linear", ""),
            ("bezier", "Bezier", "steeper for large grey-level differences"),
        ],
        default="bezier",
    )
    steepness: FloatProperty(name="Bezier Steepness", default=4.0, min=0.0, max=100.0)
    resolution: IntProperty(name="Voxel Resolution", default=64, min=8, max=256)

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    def execute(self, context):
        from ..turntable.blender import model

        folder = Path(self.directory or Path(self.filepath).parent)
        try:
            if not (folder / "model.json").is_file():
                import subprocess
                import sys

                out = folder / "reconstruction"
                # a child process: pymeshlab's native libraries clash with Blender's
                code = "import sys; from jewel_mirror.cli import main; sys.exit(main(sys.argv[1:]))"
                r = subprocess.run(
                    [
                        sys.executable,
                        "-c",
                        code,
                        "turntable",
                        str(folder),
                        "--out",
                        str(out),
                        "--resolution",
                        str(self.resolution),
                        "--blend",
                        self.blend,
                        "--steepness",
                        str(self.steepness),
                        "--no-blender",
                    ],
                    capture_output=True,
                    text=True,
                )
                if r.returncode != 0:
                    msg = (r.stderr.strip().splitlines() or ["reconstruction failed"])[-1]
                    self.report({"ERROR"}, msg)
                    return {"CANCELLED"}
                folder = out
            obj = model.import_model(folder, blend=self.blend, steepness=self.steepness)
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        for o in context.view_layer.objects:
            o.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        self.report({"INFO"}, f"imported {obj.name}: {len(obj.data.polygons)} triangles")
        return {"FINISHED"}


CLASSES = (JEWEL_OT_import_capture,)
