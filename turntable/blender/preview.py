# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror.turntable.blender.preview FOLDER``: jewel.glb and jewel.blend of the
reconstruction in FOLDER, in a Blender session of its own (the turntable command runs it)."""

from __future__ import annotations

import json
from pathlib import Path

from ...session import exit_process
from .model import export_glb, import_model


def write_preview(folder, glb_path, blend_path):
    """jewel.glb and jewel.blend of the reconstruction in ``folder`` (a fresh Blender session)."""
    import bpy

    from ...session import blender_session

    blender_session()
    obj = import_model(folder, name="jewel")
    node = json.loads(obj["jm_image_based"])
    graph = Path(folder) / "jewel.passgraph.json"
    if graph.is_file():  # the glTF node says which pass of the pass graph draws it
        from ...domain.passgraph import from_json

        g = from_json(graph.read_text(encoding="utf-8"))
        p = next(p for p in g.passes if p.kind == "image_based" and obj.name in p.draws)
        node = dict(node, passgraph=graph.name, pass_id=p.id)
    export_glb(obj, glb_path, node)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend_path), compress=True, copy=True)


if __name__ == "__main__":  # python -m jewel_mirror.turntable.blender.preview FOLDER
    import sys

    _folder = Path(sys.argv[1])
    write_preview(_folder, _folder / "jewel.glb", _folder / "jewel.blend")
    exit_process(0)  # skip Blender's exit-time leak report
