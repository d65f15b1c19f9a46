# SPDX-License-Identifier: GPL-3.0-or-later
"""Open in Mirror from Blender: the active jewel exported and served to the system's browser.

One :class:`~.server.MirrorServer` serves every Open in Mirror of a Blender session (on
127.0.0.1: nothing leaves the computer), with the exports in temporary folders; both go when the
extension is disabled or Blender quits (:func:`stop`)."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path

from ..domain.errors import JewelError

_SERVER = None
_FOLDERS: list[Path] = []


def export_for_mirror(obj) -> Path:
    """The ``NAME.glb`` of a jewel object for the page: a modelled jewel exported now (Blender's
    exporter, with its pass graph beside it), an imported image-based jewel's reconstruction
    (its folder's ``jewel.glb``)."""
    from ..addon.scene import find_root
    from ..export.gltf import export_jewel
    from ..turntable.blender.model import CAPTURE_FOLDER

    root = find_root(obj)
    if root is None:
        folder = Path(obj.get(CAPTURE_FOLDER, ""))
        glb = folder / "jewel.glb"
        if not glb.is_file():
            raise JewelError(
                "jewel", obj.name, "a jewel, or an imported turntable capture whose " "folder has its jewel.glb"
            )
        return glb
    folder = Path(tempfile.mkdtemp(prefix="jewel-mirror-"))
    _FOLDERS.append(folder)
    result = export_jewel(root, folder, report=False)
    return next(p for p in result.paths if p.suffix == ".glb")


def serve(jewels, video, anchors, extras=(), setting_steps=None) -> str:
    """Serve the page on these inputs; returns its URL. ``jewels``: ``[(NAME.glb, anchor)]``;
    ``anchors``: ``['NAME=PATH' | 'PATH']``; ``setting_steps``: stones that see their setting
    (:func:`.page.see_setting`)."""
    global _SERVER
    from ..preview.media import split_named
    from .page import page_config, page_url
    from .server import MirrorServer, runtime_ready

    if not runtime_ready():
        raise JewelError(
            "runtime", "runtime/vendor/three", "the extension's copy of three.js " "(a built extension carries it)"
        )
    if _SERVER is None:
        _SERVER = MirrorServer().start()
        atexit.register(stop)
    named = [split_named(a) for a in anchors]
    cfg = page_config(_SERVER, jewels, video, named, extras=extras, setting_steps=setting_steps)
    return page_url(_SERVER, cfg)


def stop() -> None:
    """Stop the server and remove the exports it served."""
    global _SERVER
    if _SERVER is not None:
        _SERVER.close()
        _SERVER = None
    while _FOLDERS:
        shutil.rmtree(_FOLDERS.pop(), ignore_errors=True)
