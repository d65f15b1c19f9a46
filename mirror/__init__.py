# SPDX-License-Identifier: GPL-3.0-or-later
"""The web runtime mirror (``runtime/``, a page on three.js), served and driven from Python.

* :mod:`.server`: a local HTTP server on 127.0.0.1 that serves the page, the exports, anchors
  and fixed shots it reads, a frame server for any video OpenCV decodes (frame-exact), and a
  sink for the frames a headless page renders.
* :mod:`.chromium`: headless Chromium (Debian's ``chromium``) driven through playwright, no
  browser downloaded; the page's console and errors collected.
* :mod:`.cli`: ``python -m jewel_mirror mirror``: the frames rendered in the real browser and
  written as PNGs or an MP4, or ``--serve`` for a person.

Blender-free (a jewel file given to the command is exported through Blender first, in
:mod:`.cli`); the page itself reads only the exported files (``docs/passgraph.md``,
``docs/export.md``, ``docs/anchors.md``), never Python internals.
"""
