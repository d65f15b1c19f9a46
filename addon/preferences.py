# SPDX-License-Identifier: GPL-3.0-or-later
"""Extension preferences (Edit > Preferences > Add-ons > Jewel Mirror)."""

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

ADDON_PACKAGE = __package__.rpartition(".")[0]  # "bl_ext.<repo>.jewel_mirror" inside Blender


def _metals(self, context):
    from ..domain import catalogue

    return [(k, m.name, "") for k, m in sorted(catalogue.metals().items())]


class JEWEL_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_PACKAGE

    default_metal: EnumProperty(name="Default Metal", items=_metals, description="Metal of new jewels")
    report_size: IntProperty(
        name="Report Picture Size",
        default=384,
        min=64,
        max=4096,
        description="Width and height of the report's rendered picture [px]",
    )
    report_samples: IntProperty(
        name="Report Picture Samples", default=32, min=1, max=4096, description="Cycles samples of the report's picture"
    )
    output_dir: StringProperty(
        name="Output Folder",
        subtype="DIR_PATH",
        default="//jewel_mirror",
        description="Default folder for reports and exports",
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "default_metal")
        layout.prop(self, "output_dir")
        row = layout.row()
        row.prop(self, "report_size")
        row.prop(self, "report_samples")
        from . import compat

        layout.label(text="Tested on Blender " + ", ".join(f"{a}.{b}" for a, b in compat.SUPPORTED))
        compat.draw_limitations(layout)


def get(context=None):
    """The preferences, or None when the extension is loaded without Blender's add-on system
    (the headless command line imports the modules directly)."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_PACKAGE)
    return addon.preferences if addon else None


CLASSES = (JEWEL_AP_preferences,)
