# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror export``: export jewels for the runtime mirror (what CI runs)::

    python -m jewel_mirror export CONFIG_OR_BLEND... --out DIR [--format glb|gltf] [--jobs N]
        [--collection NAME] [--xml]

A ``.blend`` gives every jewel of the extension in it; one without any (a designer's own
model) gives all its mesh objects as one model named after the file, and ``--collection NAME``
the objects of that collection, named after it, classified from their materials
(:mod:`.selection`).

For every jewel NAME: ``NAME.glb`` (``--format gltf``: ``NAME.gltf`` + ``NAME.bin``),
``NAME.passgraph.json`` and ``NAME.report.json`` (``--xml``: also ``NAME.passgraph.xml``) in DIR, each written
atomically (a failed export leaves earlier good output untouched). Jewels are exported in
parallel worker processes (``--jobs``, default one per CPU), a progress line per jewel on
stderr, a summary at the end. Exit code 0 if every jewel was written, 2 if some input was wrong
(bad file, failed validation: the reason is printed), 1 if an export failed unexpectedly; the
good jewels are written either way.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .mapping import FORMATS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("inputs", nargs="+", metavar="CONFIG_OR_BLEND",
                        help="jewel files (.json/.toml) or .blend files (every jewel in them)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--format", choices=FORMATS, default="glb",
                        help="glb (binary, default) or gltf (JSON + .bin)")
    parser.add_argument("--jobs", type=int, default=0, metavar="N",
                        help="worker processes (default: one per CPU; 1: no worker processes)")
    parser.add_argument("--collection", default="", metavar="NAME",
                        help=".blend inputs: export the objects of this collection as one model of "
                        "one's own, classified from their materials (without it: every jewel of "
                        "the file, or all its mesh objects if it has none)")
    parser.add_argument("--xml", action="store_true",
                        help="also write NAME.passgraph.xml (the pass graph's XML form)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines, only failures")


def run(args) -> int:
    from .batch import export_all, prints_on_stderr

    if args.jobs < 0:
        print(f"error: --jobs: got {args.jobs}, expected 0 or more", file=sys.stderr)
        return 2
    t0 = time.perf_counter()

    def progress(done, total, o):
        if o.ok and not args.quiet:
            print(f"[{done}/{total}] ok {o.name} ({o.seconds:.2f} s): "
                  + ", ".join(Path(p).name for p in o.paths), file=sys.stderr, flush=True)
        elif not o.ok:
            print(f"[{done}/{total}] FAILED {o.source}: {o.error}", file=sys.stderr, flush=True)

    with prints_on_stderr():  # Blender's prints (in this process with --jobs 1)
        outcomes = export_all(args.inputs, args.out, args.format, args.jobs, progress,
                              args.collection, getattr(args, "xml", False))
    good = [o for o in outcomes if o.ok]
    bad = [o for o in outcomes if not o.ok]
    seconds = time.perf_counter() - t0
    print(f"exported {len(good)} of {len(outcomes)} jewels to {args.out} in {seconds:.1f} s"
          + (f"; {len(bad)} failed:" if bad else ""), file=sys.stderr)
    for o in bad:
        print(f"  {o.source}: {o.error}", file=sys.stderr)
    for o in good:
        print(f"{o.name}\t" + "\t".join(o.paths))
    if not bad:
        return 0
    return 2 if all(o.user_error for o in bad) else 1
