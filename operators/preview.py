# SPDX-License-Identifier: GPL-3.0-or-later
"""``jewel.mirror_preview``: build the "Mirror Preview" scene for the active jewel.

Given the active jewel (any of its objects), a mirror video and its ANCHORS.json, it builds a new
scene (:func:`jewel_mirror.preview.setup.build_preview`): the mirror camera, the video as
background, a copy of the jewel on the tracked anchor, the environment world and the pass
graph's view layers and compositor tree. Scrubbing the timeline moves the jewel (keyframed
anchors) and refreshes the video image and the environment (a ``frame_change_pre`` handler,
registered while the extension is, see :func:`register`/:func:`unregister`).

Several anchors: ``anchors`` may list several ANCHORS.json of the video, separated by ``;``
(each ``NAME=PATH`` or a path named after its file, see
:func:`jewel_mirror.preview.media.anchor_name`); the active jewel goes on ``anchor`` (default:
the first), and ``others`` puts more jewels of the file on anchors: ``JEWEL@ANCHOR; ...``
(jewel root names). Unknown jewels or anchors are reported and cancel. The optional cloth
passes (recolour, texture overlay) follow the tracked region of ``cloth_anchor`` (default: the
first anchor). An image-based jewel
imported from a turntable capture (Import Turntable Capture) previews the same
way: the preview imports its reconstruction folder again.
"""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ..domain.errors import JewelError


def _jewel_object(obj):
    """The jewel root of ``obj`` (a modelled jewel), ``obj`` itself if it is an imported
    image-based jewel (:func:`~jewel_mirror.turntable.blender.model.import_model`), else None."""
    from ..addon.scene import find_root
    from ..turntable.blender.model import CAPTURE_FOLDER

    if obj is None:
        return None
    root = find_root(obj)
    if root is not None:
        return root
    return obj if CAPTURE_FOLDER in obj else None


def _jewel_of(obj):
    """What the preview builds for :func:`_jewel_object`'s result: the jewel's configuration,
    or the image-based jewel it was imported from."""
    from ..addon.scene import config_from_blender, find_root
    from ..turntable.blender.model import image_based_jewel

    return config_from_blender(obj) if find_root(obj) is not None else image_based_jewel(obj)


class MirrorInputs:
    """What both mirrors are given (Mirror Preview in Blender, Open in Mirror in the browser):
    the video, its anchors, the active jewel's anchor, more jewels on anchors, and the optional
    cloth passes."""

    video: StringProperty(name="Video", subtype="FILE_PATH", description="The mirror video")
    anchors: StringProperty(
        name="ANCHORS.json",
        subtype="FILE_PATH",
        description="Anchors tracked in that video (several: separated " "by ';', each NAME=PATH or PATH)",
    )
    anchor: StringProperty(name="Anchor", description="Anchor of the active jewel (default: the " "first anchors file)")
    others: StringProperty(name="Other jewels", description="More jewels on anchors: JEWEL@ANCHOR; ... (root names)")
    recolour: BoolProperty(
        name="Recolour Cloth", default=False, description="Optional pass: shift the hue of the tracked cloth"
    )
    hue_shift: FloatProperty(
        name="Hue Shift",
        default=0.25,
        min=0.0,
        max=1.0,
        description="Hue shift of the recoloured cloth (a full turn is 1)",
    )
    overlay: BoolProperty(
        name="Texture Overlay", default=False, description="Optional pass: a texture laid on the tracked cloth"
    )
    overlay_texture: StringProperty(
        name="Overlay Image", subtype="FILE_PATH", description="The overlay's image (empty: a lattice)"
    )
    cloth_anchor: StringProperty(
        name="Cloth Anchor",
        description="The anchor whose tracked region the cloth passes " "follow (default: the first)",
    )

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT" and _jewel_object(context.active_object) is not None

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self, width=400)

    def jewel_objects(self, context) -> list:
        """``[(jewel object, anchor name or None)]``: the active jewel, then the others."""
        obj = _jewel_object(context.active_object)
        if obj is None:
            raise JewelError("active object", None, "a jewel (or one of its parts) or an " "imported image-based jewel")
        out = [(obj, self.anchor.strip() or None)]
        for item in filter(None, (t.strip() for t in self.others.split(";"))):
            name, _, anchor = item.rpartition("@") if "@" in item else (item, "", "")
            other = bpy.data.objects.get(name)
            if other is None or _jewel_object(other) is not other:
                raise JewelError("others", item, "JEWEL@ANCHOR with the name of a jewel")
            out.append((other, anchor or None))
        return out

    def anchor_paths(self) -> list[str]:
        """The anchors files, ``NAME=absolute path`` each."""
        from ..preview import media

        paths = []
        for item in filter(None, (t.strip() for t in self.anchors.split(";"))):
            name, path = media.split_named(item)
            paths.append(f"{name}={bpy.path.abspath(path)}")
        return paths

    def extras(self) -> list[dict]:
        cloth = self.cloth_anchor.strip() or None
        extras = []
        if self.recolour:
            extras.append({"kind": "cloth_recolour", "hue_shift": self.hue_shift, "anchor": cloth})
        if self.overlay:
            extras.append(
                {
                    "kind": "texture_overlay",
                    "anchor": cloth,
                    "texture": bpy.path.abspath(self.overlay_texture) if self.overlay_texture else None,
                }
            )
        return extras


class JEWEL_OT_mirror_preview(MirrorInputs, bpy.types.Operator):
    """Build a Mirror Preview scene: the active jewel on tracked anchors over the mirror video"""

    bl_idname = "jewel.mirror_preview"
    bl_label = "Mirror Preview"
    bl_options = {"REGISTER", "UNDO"}

    engine: EnumProperty(name="Engine", items=[("eevee", "EEVEE", ""), ("cycles", "Cycles", "")], default="eevee")
    samples: IntProperty(name="Samples", default=16, min=1, max=4096)

    def execute(self, context):
        from ..preview import media, setup

        try:
            jewels = [(_jewel_of(obj), anchor) for obj, anchor in self.jewel_objects(context)]
            anchor_set, frames = media.load_anchor_set(bpy.path.abspath(self.video), self.anchor_paths())
            settings = setup.PreviewOptions(
                engine=self.engine, samples=self.samples, frames=frames, extras=tuple(self.extras())
            )
            scene, _state = setup.build_preview(jewels, anchor_set, settings)
            inputs = next(iter(anchor_set.values()))
        except JewelError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        setup.register_handler()
        for note in inputs.notes:
            self.report({"WARNING"}, note)
        left_out = [line for line in scene["jm_log"] if line.startswith("left out")]
        rendered = [v for v in scene.view_layers if v.use]
        self.report(
            {"INFO"},
            f"Mirror Preview: {len(rendered)} view layers, " f"{len(inputs.records)} frames; " + "; ".join(left_out),
        )
        return {"FINISHED"}

    # bpy.utils.register_class / unregister_class call these: the handler lives exactly as long
    # as the operator is registered.
    @classmethod
    def register(cls):
        from ..preview import setup

        setup.register_handler()

    @classmethod
    def unregister(cls):
        from ..preview import setup

        setup.unregister_handler()


class JEWEL_OT_open_in_mirror(MirrorInputs, bpy.types.Operator):
    """Export the active jewel and open it in the runtime mirror (the web page) in the system's
    browser, over the video and its anchors, served from this computer (127.0.0.1)"""

    bl_idname = "jewel.open_in_mirror"
    bl_label = "Open in Mirror"
    bl_options = {"REGISTER"}

    open_browser: BoolProperty(
        name="Open Browser",
        default=True,
        options={"SKIP_SAVE"},
        description="Open the page in the system's browser (off: only " "report its address)",
    )
    see_setting: BoolProperty(
        name="Stones See Their Setting",
        default=False,
        description="A centre stone sees its setting from where it sits (a probe drawn every frame, "
        "its rays marched to where they meet it): closer to Cycles for a stone seated on a metal "
        "plate, slower, and no better for small studs",
    )

    def execute(self, context):
        import os
        import webbrowser

        from ..mirror import host
        from ..mirror.page import SETTING_STEPS
        from ..preview import media

        try:
            video = bpy.path.abspath(self.video)
            if not os.path.isfile(video):
                raise JewelError("video", self.video, "an existing video file")
            anchors = self.anchor_paths()
            # checked here, as Mirror Preview checks them: a mistake is reported in Blender
            media.load_anchor_set(video, anchors)
            jewels = [(host.export_for_mirror(obj), anchor) for obj, anchor in self.jewel_objects(context)]
            steps = SETTING_STEPS if self.see_setting else None
            url = host.serve(jewels, video, anchors, self.extras(), setting_steps=steps)
        except JewelError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        context.window_manager["jewel_mirror_url"] = url
        if self.open_browser and not webbrowser.open(url):
            self.report({"WARNING"}, f"no browser could be started; open {url}")
        self.report({"INFO"}, f"Mirror: {url}")
        return {"FINISHED"}

    @classmethod
    def unregister(cls):
        from ..mirror import host

        host.stop()


CLASSES = (JEWEL_OT_mirror_preview, JEWEL_OT_open_in_mirror)
