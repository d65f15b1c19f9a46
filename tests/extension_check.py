# SPDX-License-Identifier: GPL-3.0-or-later
"""Install the built extension zip the way Blender does, and exercise it.

Run in its own process with ``BLENDER_USER_RESOURCES`` pointing at a scratch folder:

    python tests/extension_check.py ZIP

Installs the zip into the ``user_default`` repository with Blender's extension operator
(enabling it), checks that every class registered and that the panels draw, builds a jewel
through the installed operators, then disables and re-enables it twice and checks that disabling
leaves nothing behind. Prints one line per check and ``extension check: ok`` at the end.
"""

import os
import sys
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ui_check  # noqa: E402

MODULE = "bl_ext.user_default.jewel_mirror"
TYPES = (
    "JEWEL_PT_jewel",
    "JEWEL_PT_part",
    "JEWEL_PT_report",
    "JEWEL_OT_new_jewel",
    "JEWEL_OT_add_part",
    "JEWEL_OT_remove_part",
    "JEWEL_OT_regenerate",
    "JEWEL_OT_update_report",
    "JEWEL_OT_write_report",
    "JEWEL_OT_import_config",
    "JEWEL_OT_export_config",
    "JEWEL_MT_add_part",
    "JEWEL_OT_open_in_mirror",
)
HEAVY = {"scipy", "cv2", "trimesh", "manifold3d", "pymeshlab", "xatlas", "skimage", "matplotlib"}
"""Imported on first use, never by enabling the extension (Blender's start)."""
POINTERS = ((bpy.types.Object, "jewel_part"), (bpy.types.Object, "jewel"), (bpy.types.Material, "jewel_material"))


def check(condition, message):
    if not condition:
        print(f"extension check failed: {message}", file=sys.stderr, flush=True)
        os._exit(1)
    print(f"ok: {message}", flush=True)


def registered() -> dict:
    return {
        "types": [t for t in TYPES if hasattr(bpy.types, t)],
        "pointers": [n for owner, n in POINTERS if hasattr(owner, n)],
        "classes": sorted(n for n in dir(bpy.types) if n.startswith("JEWEL_")),
        "handlers": [
            f.__name__
            for name in ("undo_post", "redo_post", "load_post")
            for f in getattr(bpy.app.handlers, name)
            if getattr(f, "__module__", "").startswith(MODULE)
        ],
    }


def main(zip_path: str) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    before = registered()
    check(not before["classes"], "no Jewel Mirror classes before install")
    result = bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    check(result == {"FINISHED"}, f"package_install_files finished ({result})")
    check(MODULE in bpy.context.preferences.addons, f"{MODULE} is enabled")
    state = registered()
    check(
        len(state["types"]) == len(TYPES),
        f"all {len(TYPES)} key classes registered (missing: {sorted(set(TYPES) - set(state['types']))})",
    )
    check(len(state["pointers"]) == len(POINTERS), "Object and Material properties attached")
    check(len(state["handlers"]) == 3, "undo/redo/load handlers installed")
    heavy = sorted({m.split(".")[0] for m in sys.modules} & HEAVY)
    check(not heavy, f"enabling imports none of the heavy dependencies (imported: {heavy})")
    site = Path(bpy.utils.user_resource("EXTENSIONS")) / ".local" / "lib"
    wheels = {p.name.split("-")[0].lower() for p in site.glob("python*/site-packages/*.dist-info")}
    check({"scipy", "manifold3d", "trimesh"} <= wheels, f"wheels installed: {sorted(wheels)}")

    # The installed operators build a jewel, and every panel draws against real RNA.
    result = bpy.ops.jewel.new_jewel(example="solitaire_ring")
    check(result == {"FINISHED"}, "JEWEL_OT_new_jewel built the solitaire example")
    root = bpy.context.view_layer.objects.active
    check(root is not None and root.jewel.is_jewel, "the new jewel is the active object")
    bpy.ops.jewel.update_report()
    check(bool(root.jewel.report_json), "JEWEL_OT_update_report filled the report")
    for name in (
        "JEWEL_PT_jewel",
        "JEWEL_PT_report",
        "JEWEL_PT_export",
        "JEWEL_PT_mirror",
        "JEWEL_MT_add_part",
        "JEWEL_MT_new_jewel",
    ):
        drawn = ui_check.draw(getattr(bpy.types, name), bpy.context)
        check(len(drawn) > 0, f"{name} draws ({len(drawn)} items)")
    # Open in Mirror's page comes from the installed extension itself, three.js included: no
    # network, no npm
    import importlib
    import urllib.request

    server = importlib.import_module(f"{MODULE}.mirror.server").MirrorServer().start()
    try:
        for path in (
            "runtime/index.html",
            "runtime/src/page.js",
            "runtime/vendor/three/three.module.js",
            "runtime/vendor/three/addons/loaders/GLTFLoader.js",
            "data/preview_env/xp.png",
        ):
            with urllib.request.urlopen(f"{server.origin}/{path}", timeout=10) as r:
                check(r.status == 200 and len(r.read()) > 0, f"the installed extension serves {path}")
    finally:
        server.close()

    part = next(o for o in root.children if o.jewel_part.is_part)
    bpy.context.view_layer.objects.active = part
    drawn = ui_check.draw(bpy.types.JEWEL_PT_part, bpy.context)
    check(any(k == "prop" for k, _ in drawn), f"JEWEL_PT_part draws the part ({len(drawn)} items)")

    for attempt in (1, 2):
        bpy.ops.preferences.addon_disable(module=MODULE)
        state = registered()
        check(
            not state["classes"] and not state["pointers"] and not state["handlers"],
            f"disable #{attempt} leaves no classes or properties ({state})",
        )
        bpy.ops.preferences.addon_enable(module=MODULE)
        check(len(registered()["types"]) == len(TYPES), f"enable #{attempt} registers again")
    bpy.ops.preferences.addon_disable(module=MODULE)
    check(not registered()["classes"], "final disable is clean")
    print("extension check: ok")


if __name__ == "__main__":
    main(sys.argv[1])
    sys.stdout.flush()
    os._exit(0)  # skip bpy 4.5's exit handlers, which can deadlock (see session.exit_process)
