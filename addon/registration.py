# SPDX-License-Identifier: GPL-3.0-or-later
"""Register and unregister every class of the extension, in order, leaving nothing behind."""

from __future__ import annotations

import bpy

_REGISTERED: list[type] = []
"""Classes registered by the last :func:`register`, for :func:`unregister` (runtime state,
empty at import)."""


def _ui_classes() -> list[type]:
    from ..operators import export as export_ops
    from ..operators import jewel as jewel_ops
    from ..operators import preview as preview_ops
    from ..operators import tracking as tracking_ops
    from ..operators import turntable as turntable_ops
    from . import panels, preferences

    return [
        *preferences.CLASSES,
        *jewel_ops.CLASSES,
        *panels.CLASSES,
        *tracking_ops.CLASSES,
        *preview_ops.CLASSES,
        *turntable_ops.CLASSES,
        *export_ops.CLASSES,
    ]


def _export_menus() -> tuple:
    from ..operators import export as export_ops

    return export_ops.MENU_EXPORT


def menu_import(self, context):
    self.layout.operator("jewel.import_config", text="Jewel Mirror Configuration (.json/.toml)")


def menu_export(self, context):
    self.layout.operator("jewel.export_config", text="Jewel Mirror Configuration (.json)")


@bpy.app.handlers.persistent
def _forget_builds(*_args):
    """Undo, redo and loading a file change the properties behind the build caches' back."""
    from . import scene

    scene.clear_caches()


_HANDLERS = ("undo_post", "redo_post", "load_post")


def register() -> None:
    if _REGISTERED:
        unregister()
    from . import properties

    property_classes = properties.build_classes()
    classes = [*property_classes, *_ui_classes()]
    try:
        for cls in classes:
            bpy.utils.register_class(cls)
            _REGISTERED.append(cls)
        properties.attach(property_classes)
        bpy.types.TOPBAR_MT_file_import.append(menu_import)
        bpy.types.TOPBAR_MT_file_export.append(menu_export)
        for menu in _export_menus():
            bpy.types.TOPBAR_MT_file_export.append(menu)
        for name in _HANDLERS:
            getattr(bpy.app.handlers, name).append(_forget_builds)
    except Exception:
        unregister()
        raise


def unregister() -> None:
    from . import properties, scene

    for name in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        while _forget_builds in handlers:
            handlers.remove(_forget_builds)
    bpy.types.TOPBAR_MT_file_import.remove(menu_import)
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    for menu in _export_menus():
        bpy.types.TOPBAR_MT_file_export.remove(menu)
    properties.detach()
    for cls in reversed(_REGISTERED):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
    _REGISTERED.clear()
    scene.clear_caches()


def registered_classes() -> tuple[type, ...]:
    return tuple(_REGISTERED)
