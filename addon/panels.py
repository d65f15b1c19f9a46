# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Jewel Mirror" tab of the 3D view's sidebar."""

from __future__ import annotations

import json

import bpy

from .compat import draw_limitations, wrap_lines
from .scene import find_root

CATEGORY = "Jewel Mirror"


class _Sidebar:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = CATEGORY


def active_root(context):
    return find_root(context.active_object) if context.active_object else None


def active_part(context):
    obj = context.active_object
    if obj is None:
        return None
    if obj.jewel_part.instance_of and obj.parent is not None:
        obj = obj.parent
    return obj if obj.jewel_part.is_part else None


class JEWEL_MT_add_part(bpy.types.Menu):
    bl_label = "Add Part"
    bl_idname = "JEWEL_MT_add_part"

    def draw(self, context):
        from ..domain import config

        for kind in config.kinds():
            op = self.layout.operator("jewel.add_part", text=kind.replace("_", " ").title())
            op.kind = kind


class JEWEL_MT_new_jewel(bpy.types.Menu):
    bl_label = "New Jewel"
    bl_idname = "JEWEL_MT_new_jewel"

    def draw(self, context):
        from ..operators.jewel import example_items

        for key, label, _desc in example_items(None, context):
            self.layout.operator("jewel.new_jewel", text=label).example = key


class JEWEL_PT_jewel(_Sidebar, bpy.types.Panel):
    bl_label = "Jewel"
    bl_idname = "JEWEL_PT_jewel"

    def draw(self, context):
        layout = self.layout
        row = layout.row(align=True)
        row.menu("JEWEL_MT_new_jewel", icon="ADD")
        row.operator("jewel.import_config", text="", icon="IMPORT")
        draw_limitations(layout)
        root = active_root(context)
        if root is None:
            layout.label(text="Select a jewel, or make a new one")
            return
        layout.prop(root, "name", text="Name")
        layout.prop(root.jewel, "metal")
        layout.prop(root.jewel, "min_gap")
        layout.prop(root.jewel, "description", text="")
        row = layout.row(align=True)
        row.menu("JEWEL_MT_add_part", icon="ADD")
        row.operator("jewel.remove_part", text="", icon="REMOVE")
        row = layout.row(align=True)
        row.operator("jewel.regenerate", icon="FILE_REFRESH")
        row.operator("jewel.export_config", text="", icon="EXPORT")


class JEWEL_PT_part(_Sidebar, bpy.types.Panel):
    bl_label = "Part"
    bl_idname = "JEWEL_PT_part"
    bl_parent_id = "JEWEL_PT_jewel"

    @classmethod
    def poll(cls, context):
        return active_part(context) is not None

    def draw(self, context):
        from ..domain import config, cuts

        layout = self.layout
        obj = active_part(context)
        props = obj.jewel_part
        if props.error:
            box = layout.box()
            box.alert = True
            for i, line in enumerate(wrap_lines(props.error, 48)):
                box.label(text=line, icon="ERROR" if i == 0 else "BLANK1")
        col = layout.column()
        col.label(text=f"{props.part_id}: {props.kind.replace('_', ' ')}", icon="MESH_DATA")
        col.prop(props, "parent_id")
        if props.kind in config.HOLDS_STONE:
            col.prop(props, "holds")
        col.prop(props, "at")
        col.prop(props, "location")
        col.prop(props, "rotation")
        if props.kind != "stone":
            col.prop(props, "metal")
        if props.kind in config.STONE_KINDS or props.kind in config.ROW_KINDS:
            box = layout.box()
            box.label(text="Stone")
            for name in config.stone_params():
                if name == "width" and props.stone.size_by == "carat":
                    continue
                if name == "carat" and props.stone.size_by == "width":
                    continue
                box.prop(props.stone, name)
            box.label(text="Proportions")
            for name in cuts.cut_params(props.stone.cut):
                box.prop(props.proportions, name)
        if props.kind != "stone":
            box = layout.box()
            box.label(text=props.kind.replace("_", " ").title())
            group = getattr(props, f"params_{props.kind}")
            if props.kind == "shank":
                row = box.row(align=True)
                row.prop(props, "ring_system", text="")
                if props.ring_system != "NONE":
                    row.prop(props, "ring_size", text="")
            for name in config.kind_params(props.kind):
                if props.kind == "shank" and name == "inner_diameter" and props.ring_system != "NONE":
                    continue
                box.prop(group, name)


class JEWEL_PT_report(_Sidebar, bpy.types.Panel):
    bl_label = "Report"
    bl_idname = "JEWEL_PT_report"
    bl_parent_id = "JEWEL_PT_jewel"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return active_root(context) is not None

    def draw(self, context):
        from ..domain.report import size_text

        layout = self.layout
        root = active_root(context)
        row = layout.row(align=True)
        row.operator("jewel.update_report", icon="FILE_REFRESH")
        row.operator("jewel.write_report", text="", icon="FILE_TICK")
        if not root.jewel.report_json:
            layout.label(text="No report yet")
            return
        report = json.loads(root.jewel.report_json)
        col = layout.column(align=True)
        for s in report["stones"]:
            size = size_text(s)
            col.label(
                text=f"{s['quantity']} x {s['cut']} {s['gem']} {size} mm: " f"{s['carat_total']:.3f} ct",
                icon="SHADING_RENDERED",
            )
        for m in report["metals"]:
            col.label(text=f"{m['name']}: {m['grams']:.2f} g", icon="MATERIAL")
        for r in report.get("rings", []):
            sizes = ", ".join(f"{k.upper()} {v}" for k, v in r["sizes"].items() if v is not None)
            col.label(text=f"{r['part']}: {r['inner_diameter_mm']:.2f} mm ({sizes})", icon="MESH_TORUS")
        t = report["totals"]
        col.label(text=f"Total {t['stones']} stones, {t['carat']:.3f} ct, {t['metal_grams']:.2f} g")
        for w in report["warnings"]:
            box = layout.box()
            box.alert = True
            for line in wrap_lines(w["message"], 48):
                box.label(text=line)


class JEWEL_PT_export(_Sidebar, bpy.types.Panel):
    bl_label = "Export"
    bl_idname = "JEWEL_PT_export"
    bl_parent_id = "JEWEL_PT_jewel"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return active_root(context) is not None and hasattr(bpy.types, "JEWEL_OT_export_gltf")

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator("jewel.export_gltf", text="Export for the Mirror", icon="EXPORT")
        col.operator("jewel.passgraph_tree", text="Pass Graph Nodes", icon="NODETREE")


class JEWEL_PT_mirror(_Sidebar, bpy.types.Panel):
    """The mirror side: tracking anchors in video, previewing the jewel on them, exporting."""

    bl_label = "Mirror"
    bl_idname = "JEWEL_PT_mirror"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        for idname, text, icon in (
            ("jewel.track_clip", "Track Movie Clip", "TRACKER"),
            ("jewel.import_anchors", "Import Anchors", "EMPTY_AXIS"),
            ("jewel.mirror_preview", "Mirror Preview", "CAMERA_DATA"),
            ("jewel.open_in_mirror", "Open in Mirror", "URL"),
            ("jewel.import_capture", "Import Turntable Capture", "IMAGE_DATA"),
        ):
            if hasattr(bpy.types, "JEWEL_OT_" + idname.split(".")[1]):
                col.operator(idname, text=text, icon=icon)


CLASSES = (
    JEWEL_MT_add_part,
    JEWEL_MT_new_jewel,
    JEWEL_PT_jewel,
    JEWEL_PT_part,
    JEWEL_PT_report,
    JEWEL_PT_export,
    JEWEL_PT_mirror,
)
