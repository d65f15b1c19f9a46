# SPDX-License-Identifier: GPL-3.0-or-later
"""Export operators: File > Export > Jewel Mirror (.glb + pass graph + report) and the sidebar
buttons, plus the pass graph's node tree for the active jewel."""

from __future__ import annotations

import re
from pathlib import Path

import bpy
from bpy_extras.io_utils import ExportHelper

from ..domain.errors import JewelError


def _root(context):
    from ..addon.scene import find_root

    return find_root(context.active_object) if context.active_object else None


def _selection(context) -> list:
    """Selected ordinary objects (used when no jewel of the extension is active)."""
    return [o for o in context.selected_objects if o.type in {"MESH", "EMPTY"}]


def _file_name(path: str) -> str:
    """A jewel name from the chosen file's stem: letters, digits, '_' and '-'."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", Path(path).stem).strip("_") or "jewel"


class JEWEL_OT_export_gltf(bpy.types.Operator, ExportHelper):
    """Export the active jewel for the mirror: NAME.glb (or .gltf), NAME.passgraph.json
    (and .xml if asked) and NAME.report.json in the chosen folder. Without an active jewel: the selected objects
    (a model of your own), classified from their materials, named after the file"""

    bl_idname = "jewel.export_gltf"
    bl_label = "Export Jewel for the Mirror"
    bl_options = {"REGISTER"}

    filename_ext = ".glb"
    filter_glob: bpy.props.StringProperty(default="*.glb;*.gltf", options={"HIDDEN"})
    export_format: bpy.props.EnumProperty(
        name="Format",
        items=(
            ("glb", "glTF Binary (.glb)", "One binary file"),
            ("gltf", "glTF Separate (.gltf + .bin)", "JSON and a binary buffer"),
        ),
        default="glb",
    )
    write_xml: bpy.props.BoolProperty(
        name="Pass Graph XML",
        default=False,
        description="Also write NAME.passgraph.xml, the pass graph in the paper's XML style",
    )

    @classmethod
    def poll(cls, context):
        if _root(context) is None and not any(o.type == "MESH" for o in _selection(context)):
            cls.poll_message_set("Select a part of a jewel, or objects with materials")
            return False
        return True

    def invoke(self, context, event):
        root = _root(context)
        if not self.filepath:
            base = Path(bpy.path.abspath("//") or Path.home())
            name = (
                root.name if root is not None else (Path(bpy.data.filepath).stem if bpy.data.filepath else "selection")
            )
            self.filepath = str(base / f"{name}.glb")
        return ExportHelper.invoke(self, context, event)

    def check(self, context):
        self.filename_ext = ".glb" if self.export_format == "glb" else ".gltf"
        return ExportHelper.check(self, context)

    def execute(self, context):
        from ..export import gltf, selection

        root = _root(context)
        chosen = _selection(context)
        if root is None and not chosen:
            self.report({"ERROR"}, "No jewel and no objects selected")
            return {"CANCELLED"}
        out_dir = Path(bpy.path.abspath(self.filepath)).parent
        try:
            if root is not None:
                result = gltf.export_jewel(root, out_dir, self.export_format, xml=self.write_xml)
            else:
                result = selection.export_selection(
                    chosen, out_dir, _file_name(self.filepath), self.export_format, xml=self.write_xml
                )
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        except Exception as err:  # noqa: BLE001 - shown to the user, nothing half-written
            self.report({"ERROR"}, f"Export failed, earlier files kept: {err}")
            return {"CANCELLED"}
        for line in result.log:
            self.report({"INFO"}, line)
        self.report({"INFO"}, f"Exported {result.name}: " + ", ".join(p.name for p in result.paths) + f" in {out_dir}")
        return {"FINISHED"}


class JEWEL_OT_passgraph_tree(bpy.types.Operator):
    """Show the active jewel's pass graph as a node tree (Jewel Pass Graph editor); its
    parameters (blur radius, shadow strength, offset, scale) change the export"""

    bl_idname = "jewel.passgraph_tree"
    bl_label = "Pass Graph Node Tree"
    bl_options = {"REGISTER", "UNDO"}

    rebuild: bpy.props.BoolProperty(
        name="Rebuild", default=False, description="Discard edits and rebuild from the geometry"
    )

    @classmethod
    def poll(cls, context):
        return _root(context) is not None

    def execute(self, context):
        from ..addon import scene
        from ..export import gltf
        from ..nodes import passgraph_tree

        root = _root(context)
        try:
            graph = gltf.passgraph_of(scene.built_jewel(root))
        except JewelError as err:
            self.report({"ERROR"}, str(err))
            return {"CANCELLED"}
        tree = passgraph_tree.tree_for(root.name)
        if tree is None or self.rebuild:
            tree = passgraph_tree.build_tree(graph, root.name, tree)
        else:
            gltf._edited(graph, root.name)
        for area in context.screen.areas if context.screen else ():
            if area.type == "NODE_EDITOR":
                area.spaces.active.tree_type = passgraph_tree.TREE_TYPE
                area.spaces.active.node_tree = tree
        self.report({"INFO"}, f"{tree.name}: {len(tree.nodes)} passes")
        return {"FINISHED"}


def menu_export(self, context):
    self.layout.operator(JEWEL_OT_export_gltf.bl_idname, text="Jewel Mirror (.glb + pass graph)")


def _node_tree_classes():
    from ..nodes import passgraph_tree

    return list(passgraph_tree.CLASSES)


CLASSES = (*_node_tree_classes(), JEWEL_OT_export_gltf, JEWEL_OT_passgraph_tree)
MENU_EXPORT = (menu_export,)
