# SPDX-License-Identifier: GPL-3.0-or-later
"""The headless session: progress lines, a Blender session for a command, leaving the process.

Used by the command line (``cli.py``) and every command's own module (``*/cli.py``,
``export/batch.py``, the turntable's Blender entry points); nothing in the Blender glue below
them imports it.
"""

from __future__ import annotations

import gc
import os
import sys


def step(message: str) -> None:
    """One progress line on stderr."""
    print(message, file=sys.stderr, flush=True)


def exit_process(code: int):
    """Leave the process with ``code``. Once ``bpy`` is loaded, skip the C++ exit handlers:
    bpy 4.5's teardown can deadlock (its delayed-close thread waits on a condition variable
    that a static destructor is destroying), hanging a finished run forever. Everything this
    package writes is closed (and atomically renamed) before we get here."""
    sys.stdout.flush()
    sys.stderr.flush()
    if "bpy" in sys.modules:
        os._exit(code)
    sys.exit(code)


def blender_session():
    """Import bpy, start from an empty factory scene and register the extension's classes."""
    import bpy

    from .addon import registration

    bpy.ops.wm.read_factory_settings(use_empty=True)
    registration.register()
    # Blender's and the exporter's modules are long-lived: moved out of the collector's view,
    # a full collection no longer walks them (about 30 ms each, falling into any export)
    gc.collect()
    gc.freeze()
    return bpy
