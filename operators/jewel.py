# SPDX-License-Identifier: GPL-3.0-or-later
"""Thin operators for jewels: new, import/export configuration, add/remove parts, regenerate,
report. Each validates through the domain and reports a :class:`JewelError` instead of failing."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import EnumProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..addon import compat
from ..domain.errors import JewelError

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "examples"


def example_items(self, context):
    items = []
    for path in sorted(EXAMPLES_DIR.glob("*.json")):
        items.append((path.stem, path.stem.replace("_", " ").title(), f"Start from {path.name}"))
    return items or [("NONE", "No examples", "")]


def _select(context, obj) -> None:
    for o in context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj


def _root(context):
    from ..addon.scene import find_root

    return find_root(context.active_object) if context.active_object else None


def create_from_file(context, path: Path):
    """Load, validate and build a jewel file in the scene; return its root."""
    from ..addon import scene
    from ..domain import config

    cfg = config.load(path)
    root = scene.create_jewel(cfg, context.scene.collection, source_file=str(path))
    _select(context, root)
    return root


class JEWEL_OT_new_jewel(bpy.types.Operator):
    """Build a new jewel from one of the bundled examples"""

    bl_idname = "jewel.new_jewel"
    bl_label = "New Jewel"
    bl_options = {"REGISTER", "UNDO"}

    example: EnumProperty(name="Example", items=example_items)

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    def execute(self, context):
        path = EXAMPLES_DIR / f"{self.example}.json"
        try:
            root = create_from_file(context, path)
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Built jewel {root.name}")
        compat.report_limitations(self)
        return {"FINISHED"}


class JEWEL_OT_import_config(bpy.types.Operator, ImportHelper):
    """Build a jewel from a configuration file (JSON or TOML)"""

    bl_idname = "jewel.import_config"
    bl_label = "Import Jewel Configuration"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.json;*.toml", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    def execute(self, context):
        try:
            root = create_from_file(context, Path(self.filepath))
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Built jewel {root.name} from {Path(self.filepath).name}")
        compat.report_limitations(self)
        return {"FINISHED"}


class JEWEL_OT_export_config(bpy.types.Operator, ExportHelper):
    """Write the active jewel's configuration as a JSON file"""

    bl_idname = "jewel.export_config"
    bl_label = "Export Jewel Configuration"
    bl_options = {"REGISTER"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    @classmethod
    def poll(cls, context):
        return _root(context) is not None

    def execute(self, context):
        from ..addon import scene
        from ..domain import config

        try:
            cfg = scene.config_from_blender(_root(context))
            config.save(cfg, self.filepath)
        except (JewelError, OSError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Wrote {self.filepath}")
        return {"FINISHED"}


def _kind_items(self, context):
    from ..domain import config

    return [(k, k.replace("_", " ").title(), "") for k in config.kinds()]


class JEWEL_OT_add_part(bpy.types.Operator):
    """Add a part with default parameters to the active jewel (attached to the active part)"""

    bl_idname = "jewel.add_part"
    bl_label = "Add Part"
    bl_options = {"REGISTER", "UNDO"}

    kind: EnumProperty(name="Kind", items=_kind_items)

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT" and _root(context) is not None

    def execute(self, context):
        from ..addon import scene
        from ..domain import config

        root = _root(context)
        cfg = scene.config_from_blender(root)
        taken = {p.id for p in cfg.parts}
        n = 1
        while f"{self.kind}_{n}" in taken:
            n += 1
        raw = {"id": f"{self.kind}_{n}", "kind": self.kind}
        active = context.active_object
        if active is not None and active.jewel_part.is_part:
            active_id = active.jewel_part.part_id
            if self.kind in config.HOLDS_STONE:
                if active.jewel_part.kind != "stone":
                    self.report({"ERROR"}, "Select the stone this setting should hold")
                    return {"CANCELLED"}
                raw["holds"] = active_id
                # The setting takes the stone's place in the tree; the stone sits in it.
                if active.jewel_part.parent_id:
                    raw["parent"] = active.jewel_part.parent_id
            else:
                raw["parent"] = active_id
        elif self.kind in config.HOLDS_STONE:
            self.report({"ERROR"}, "Select the stone this setting should hold")
            return {"CANCELLED"}
        data = config.to_dict(cfg)
        data["parts"].append(raw)
        if "holds" in raw:
            for p in data["parts"]:
                if p["id"] == raw["holds"]:
                    p.pop("parent", None)
        try:
            new_cfg = config.parse(data, file=f"jewel {root.name!r}")
            part = new_cfg.part(raw["id"])
            obj = _new_part_object(root, part, len(cfg.parts))
            if "holds" in raw:
                active.jewel_part.parent_id = ""
            scene.regenerate(root)
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        _select(context, obj)
        return {"FINISHED"}


def _new_part_object(root, part, order):
    from ..addon import scene

    me = bpy.data.meshes.new(f"{root.name}:{part.id}")
    obj = bpy.data.objects.new(f"{root.name}:{part.id}", me)
    obj["jewel_order"] = order
    root.users_collection[0].objects.link(obj)
    obj.parent = root
    scene.write_part_properties(obj, part)
    return obj


class JEWEL_OT_remove_part(bpy.types.Operator):
    """Remove the active part (its children move to its parent)"""

    bl_idname = "jewel.remove_part"
    bl_label = "Remove Part"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return context.mode == "OBJECT" and obj is not None and obj.jewel_part.is_part

    def execute(self, context):
        from ..addon import scene

        obj = context.active_object
        root = scene.find_root(obj)
        part_id = obj.jewel_part.part_id
        objects = scene.part_objects(root)
        holders = [o.jewel_part.part_id for o in objects if o.jewel_part.holds == part_id]
        if holders:
            self.report({"ERROR"}, f"Stone {part_id} is held by {holders[0]}: remove that first")
            return {"CANCELLED"}
        if len(objects) == 1:
            self.report({"ERROR"}, "A jewel needs at least one part")
            return {"CANCELLED"}
        new_parent = obj.jewel_part.parent_id
        for o in objects:
            if o.jewel_part.parent_id == part_id:
                o.jewel_part.parent_id = new_parent
        for child in list(obj.children):
            if child.jewel_part.instance_of == part_id:
                bpy.data.objects.remove(child)
        bpy.data.objects.remove(obj)
        try:
            scene.regenerate(root)
        except JewelError as err:
            self.report({"WARNING"}, str(err))
        _select(context, root)
        return {"FINISHED"}


class JEWEL_OT_regenerate(bpy.types.Operator):
    """Rebuild every part of the active jewel from its properties"""

    bl_idname = "jewel.regenerate"
    bl_label = "Regenerate"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _root(context) is not None

    def execute(self, context):
        from ..addon import scene

        try:
            ids = scene.regenerate(_root(context), everything=True)
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Regenerated {len(ids)} parts")
        return {"FINISHED"}


class JEWEL_OT_update_report(bpy.types.Operator):
    """Compute stone carats, metal weights and spacing warnings of the active jewel"""

    bl_idname = "jewel.update_report"
    bl_label = "Update Report"
    bl_options = {"REGISTER"}

    @classmethod
    def poll(cls, context):
        return _root(context) is not None

    def execute(self, context):
        from ..addon import reporting

        root = _root(context)
        try:
            report = reporting.update_report(root, context.window_manager)
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        t = report["totals"]
        level = {"WARNING"} if report["warnings"] else {"INFO"}
        self.report(
            level,
            f"{t['stones']} stones, {t['carat']:.3f} ct, {t['metal_grams']:.2f} g metal"
            f", {len(report['warnings'])} warnings",
        )
        return {"FINISHED"}


class JEWEL_OT_write_report(bpy.types.Operator):
    """Write the product report as JSON, CSV and an HTML page with a rendered picture"""

    bl_idname = "jewel.write_report"
    bl_label = "Write Report"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH")

    @classmethod
    def poll(cls, context):
        return _root(context) is not None

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from ..addon import preferences, reporting

        prefs = preferences.get(context)
        size = prefs.report_size if prefs else 384
        samples = prefs.report_samples if prefs else 32
        try:
            paths = reporting.write_report(
                _root(context), bpy.path.abspath(self.directory), size=size, samples=samples, wm=context.window_manager
            )
        except (JewelError, OSError) as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        self.report({"INFO"}, "Wrote " + ", ".join(p.name for p in paths))
        return {"FINISHED"}


CLASSES = (
    JEWEL_OT_new_jewel,
    JEWEL_OT_import_config,
    JEWEL_OT_export_config,
    JEWEL_OT_add_part,
    JEWEL_OT_remove_part,
    JEWEL_OT_regenerate,
    JEWEL_OT_update_report,
    JEWEL_OT_write_report,
)
