# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror preview JEWEL VIDEO ANCHORS.json --out preview.mp4``.

Renders the mirror preview (the jewel's pass graph executed by Blender over the mirrored
video, the jewel on the tracked anchor) with a progress line per frame on stderr::

    python -m jewel_mirror preview examples/crystal_brooch.json clip.mp4 ANCHORS.json \\
        --out preview.mp4 [--frames A:B] [--engine eevee|cycles] [--samples N]
        [--passgraph GRAPH.json] [--no-shadows] [--blur PX] [--recolour] [--overlay [PNG]]
        [--cloth-anchor ANCHOR]
        [--env-shots DIR] [--no-raytrace] [--mode passgraph|direct]

Several jewels on several anchors of one video: give one ANCHORS.json per anchor (named by
its file, ``left.ANCHORS.json`` -> ``left``, or ``NAME=PATH``) and put a jewel on an anchor with
``JEWEL@ANCHOR``; ``--jewel JEWEL[@ANCHOR]`` adds more jewels. A jewel without ``@`` goes on the
first anchor; an unknown anchor name is refused before Blender starts. A jewel may be a
turntable reconstruction folder (``python -m jewel_mirror turntable CAPTURE --out DIR``: DIR),
an image-based jewel whose blend of the two nearest captures follows the anchor's turn::

    python -m jewel_mirror preview brooch.json@left clip.mp4 left.ANCHORS.json \
        right.ANCHORS.json --jewel earring.json@right --out preview.mp4

``--frames A:B``: 0-based video frames, B exclusive. ``--passgraph``: execute this pass graph
(e.g. an edited export) instead of the one decomposed from the jewel. Every input is checked
before Blender starts: a missing or unreadable video, anchors for another video (frame size),
a jewel file that fails validation give one message, exit code 2 and no output file; the video
is written atomically (no partial file).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ..domain.errors import JewelError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "jewel",
        help="jewel file (.json or .toml) or turntable reconstruction folder " "(image-based), optionally @ANCHOR",
    )
    p.add_argument("video", help="the recorded mirror video")
    p.add_argument(
        "anchors",
        nargs="+",
        metavar="ANCHORS",
        help="its ANCHORS.json (python -m jewel_mirror track), one per anchor "
        "(NAME=PATH or PATH, named after the file)",
    )
    p.add_argument(
        "--jewel",
        dest="more_jewels",
        action="append",
        default=[],
        metavar="JEWEL[@ANCHOR]",
        help="one more jewel (repeatable)",
    )
    p.add_argument("--out", required=True, help="output video (.mp4)")
    p.add_argument("--frames", metavar="A:B", help="video frames A (inclusive) to B (exclusive)")
    p.add_argument("--engine", choices=["eevee", "cycles"], default="eevee")
    p.add_argument("--samples", type=int, default=16, help="render samples (default 16)")
    p.add_argument("--no-raytrace", action="store_true", help="EEVEE: raytracing off")
    p.add_argument(
        "--mode",
        choices=["passgraph", "direct"],
        default="passgraph",
        help="passgraph (decomposed, default) or direct (one render over the video)",
    )
    p.add_argument("--passgraph", type=Path, help="pass graph JSON to execute instead")
    p.add_argument("--no-shadows", action="store_true", help="decompose with shadows off")
    p.add_argument("--blur", type=float, help="mask blur radius in pixels (default 3)")
    p.add_argument(
        "--recolour",
        type=float,
        nargs="?",
        const=0.25,
        metavar="HUE_SHIFT",
        help="optional pass: recolour the tracked cloth (hue shift, default 0.25)",
    )
    p.add_argument(
        "--overlay", nargs="?", const="", metavar="PNG", help="optional pass: texture overlay on the tracked cloth"
    )
    p.add_argument(
        "--cloth-anchor",
        metavar="ANCHOR",
        help="the anchor whose tracked region --recolour and --overlay follow " "(default: the first)",
    )
    p.add_argument("--env-shots", help="folder of fixed environment shots (xp/xm/yp/zp/zm.png)")
    p.add_argument("--log", help="also write the preview's log (what it built, what it left out)")
    p.add_argument(
        "--dispersion",
        type=float,
        nargs="?",
        const=0.02,
        metavar="MIN_BG",
        help="render stones whose dispersion (B-G) is above MIN_BG (default "
        "0.02) per channel at their R/G/B IORs and combine (3 renders a frame)",
    )


def split_jewel(text: str) -> tuple[Path, str | None]:
    """``PATH@ANCHOR`` -> (PATH, ANCHOR); a path without ``@`` (or an existing file whose name
    holds one) -> (PATH, None)."""
    if "@" in text and not os.path.exists(text):
        path, anchor = text.rsplit("@", 1)
        if not anchor.strip():
            raise JewelError("jewel", text, "JEWEL or JEWEL@ANCHOR with an anchor name")
        return Path(path), anchor.strip()
    return Path(text), None


def _options(args):
    from dataclasses import replace

    from ..domain.decomposition import SceneOptions

    o = SceneOptions()
    if args.no_shadows:
        o = replace(o, shadows=False)
    if args.blur is not None:
        if not (0 <= args.blur <= 100):
            raise JewelError("--blur", args.blur, "a radius in [0, 100] pixels")
        o = replace(o, blur_radius=float(args.blur))
    return o


def check_out(path: str) -> str:
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise JewelError("--out", path, "a file in an existing folder")
    if os.path.isdir(path):
        raise JewelError("--out", path, "a file name, not a folder")
    return path


def run(args) -> int:
    from ..domain import config
    from ..session import blender_session, step
    from ..turntable.export import is_reconstruction, load_reconstruction
    from . import media

    if args.samples < 1 or args.samples > 65536:
        raise JewelError("--samples", args.samples, "a number of samples in [1, 65536]")
    check_out(args.out)
    jewels = []
    for text in [args.jewel, *args.more_jewels]:
        path, anchor = split_jewel(text)
        step(f"reading {path}")
        if is_reconstruction(path):  # an image-based jewel (python -m jewel_mirror turntable)
            jewels.append((load_reconstruction(path), anchor))
        else:
            jewels.append((config.load(path), anchor))
    graph = None
    if args.passgraph:
        from ..domain.passgraph import from_json

        try:
            text = args.passgraph.read_text(encoding="utf-8")
        except OSError as e:
            raise JewelError("--passgraph", str(args.passgraph), f"a readable file ({e.strerror})") from None
        graph = from_json(text)
    step(f"reading {args.video} and {', '.join(args.anchors)}")
    anchors, frames = media.load_anchor_set(args.video, args.anchors, args.frames)
    for cfg, anchor in jewels:
        if anchor is not None:
            media.check_anchor(f"anchor of {cfg.name}", anchor, anchors)
    if args.dispersion is not None and not (0 <= args.dispersion <= 1):
        raise JewelError("--dispersion", args.dispersion, "a B-G dispersion in [0, 1]")
    for name, inp in anchors.items():
        for note in inp.notes:
            step(f"note: {name}: {note}" if len(anchors) > 1 else f"note: {note}")
    if args.cloth_anchor is not None:
        media.check_anchor("--cloth-anchor", args.cloth_anchor, anchors)
    if args.overlay and not os.path.isfile(args.overlay):
        raise JewelError("--overlay", args.overlay, "an existing image file")
    options = _options(args)
    extras = []
    if args.recolour is not None:
        extras.append({"kind": "cloth_recolour", "hue_shift": args.recolour, "anchor": args.cloth_anchor})
    if args.overlay is not None:
        extras.append({"kind": "texture_overlay", "texture": args.overlay or None, "anchor": args.cloth_anchor})
    step("starting Blender")
    bpy = blender_session()
    from . import render, setup

    step(f"building the preview scene ({args.mode}, {args.engine}, {args.samples} samples)")
    settings = setup.PreviewOptions(
        engine=args.engine,
        samples=args.samples,
        raytrace=not args.no_raytrace,
        graph=graph,
        scene_options=options,
        frames=frames,
        extras=tuple(extras),
        env_shots=args.env_shots,
        mode=args.mode,
        scene=bpy.context.scene,
        dispersion=args.dispersion,
    )
    scene, state = setup.build_preview(jewels, anchors, settings)
    for line in scene["jm_log"]:
        step(f"  {line}")
    if args.log:
        from ..domain.config import write_atomic

        write_atomic(args.log, "\n".join(scene["jm_log"]) + "\n")
    path = render.render_video(scene, state, args.out, frames, progress=step)
    print(path)
    return 0
