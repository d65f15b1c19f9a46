# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror export``: export jewels for the runtime mirror (what CI runs)::

    python -m jewel_mirror export CONFIG_OR_BLEND... --out DIR [--format glb|gltf] [--workers N]
        [--scheduler tcp://HOST:PORT] [--resume] [--yes] [--collection NAME] [--xml]

and ``python -m jewel_mirror sweep CONFIG... --list``: a sweep's products and files, nothing built.

A ``.blend`` gives every jewel of the extension in it; one without any (a designer's own
model) gives all its mesh objects as one model named after the file, and ``--collection NAME``
the objects of that collection, named after it, classified from their materials
(:mod:`.selection`). A jewel file with a ``sweep`` gives one file per combination of its
geometry values, its material combinations as variants (:mod:`jewel_mirror.domain.sweep`).

For every jewel NAME: ``NAME.glb`` (``--format gltf``: ``NAME.gltf`` + ``NAME.bin``),
``NAME.passgraph.json`` and ``NAME.report.json`` (``--xml``: also ``NAME.passgraph.xml``) in DIR,
each written atomically (a failed export leaves earlier good output untouched). Jewels are
exported on Dask (:mod:`.batch`): an embedded cluster of ``--workers`` processes (default one
per core) or the workers of a running scheduler (``--scheduler``); a progress line per jewel on
stderr, a summary at the end. Exit code 0 if every jewel was written, 2 if some input was wrong
(bad file, failed validation, an unreachable scheduler: the reason is printed), 1 if an export
failed unexpectedly; the good jewels are written either way.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .mapping import FORMATS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="CONFIG_OR_BLEND",
        help="jewel files (.json/.toml, a sweep: all its products) or .blend files " "(every jewel in them)",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--format", choices=FORMATS, default="glb", help="glb (binary, default) or gltf (JSON + .bin)")
    parser.add_argument(
        "--workers",
        "--jobs",
        dest="workers",
        type=int,
        default=0,
        metavar="N",
        help="worker processes of the embedded Dask cluster (default: one per core)",
    )
    parser.add_argument(
        "--scheduler",
        default="",
        metavar="tcp://HOST:PORT",
        help="run on this Dask scheduler's workers (started with `dask worker "
        "ADDRESS`) instead of an embedded cluster",
    )
    parser.add_argument("--resume", action="store_true", help="skip jewels whose outputs are newer than their input")
    parser.add_argument("--yes", action="store_true", help="export more products than the stated maximum (1000)")
    parser.add_argument(
        "--collection",
        default="",
        metavar="NAME",
        help=".blend inputs: export the objects of this collection as one model of "
        "one's own, classified from their materials (without it: every jewel of "
        "the file, or all its mesh objects if it has none)",
    )
    parser.add_argument("--xml", action="store_true", help="also write NAME.passgraph.xml (the pass graph's XML form)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines, only failures")


def run(args) -> int:
    from .batch import export_all

    if args.workers < 0:
        print(f"error: --workers: got {args.workers}, expected 0 or more", file=sys.stderr)
        return 2
    if args.scheduler and args.workers:
        print(
            f"error: --workers: got {args.workers}, expected none with --scheduler (its "
            "workers are the ones started with `dask worker`)",
            file=sys.stderr,
        )
        return 2
    t0 = time.perf_counter()

    def progress(done, total, o):
        if o.ok and not args.quiet:
            how = "skipped (up to date)" if o.skipped else f"({o.seconds:.2f} s)"
            again = " [retried: its worker was lost]" if o.retried else ""
            print(
                f"[{done}/{total}] ok {o.name} {how}{again}: " + ", ".join(Path(p).name for p in o.paths),
                file=sys.stderr,
                flush=True,
            )
        elif not o.ok:
            print(f"[{done}/{total}] FAILED {o.source}: {o.error}", file=sys.stderr, flush=True)

    def announce(line):
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    outcomes = export_all(
        args.inputs,
        args.out,
        args.format,
        args.workers,
        progress,
        args.collection,
        getattr(args, "xml", False),
        scheduler=args.scheduler,
        resume=args.resume,
        yes=args.yes,
        announce=announce,
    )
    good = [o for o in outcomes if o.ok]
    bad = [o for o in outcomes if not o.ok]
    skipped = [o for o in good if o.skipped]
    retried = [o for o in outcomes if o.retried]
    products = sum(o.products for o in good)
    seconds = time.perf_counter() - t0
    print(
        f"exported {len(good)} of {len(outcomes)} jewels to {args.out} in {seconds:.1f} s"
        + (f" ({products} products)" if products != len(good) else "")
        + (f"; {len(skipped)} up to date, skipped" if skipped else "")
        + (
            f"; {len(retried)} retried after their worker was lost: " + ", ".join(o.name for o in retried)
            if retried
            else ""
        )
        + (f"; {len(bad)} failed:" if bad else ""),
        file=sys.stderr,
    )
    for o in bad:
        print(f"  {o.source}: {o.error}", file=sys.stderr)
    for o in good:
        print(f"{o.name}\t" + "\t".join(o.paths))
    if not bad:
        return 0
    return 2 if all(o.user_error for o in bad) else 1


# --- sweep --list -----------------------------------------------------------------------------
def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "configs", nargs="+", type=Path, metavar="CONFIG", help="jewel files (.json/.toml) with or without a sweep"
    )
    parser.add_argument(
        "--list",
        action="store_true",
        help="print every product (name, its file, its variant) and the counts; "
        "nothing is built (the default, and the only mode: `export` builds)",
    )


def run_sweep(args) -> int:
    """Print each product: its name, its file and its material variant (``-`` for none), a tab
    between them; then the counts on stderr."""
    from ..domain import sweep

    products = files = 0
    for path in args.configs:
        _cfg, found = sweep.load(path)
        for f in found:
            for p in f.products:
                print(f"{p.name}\t{p.file}\t{p.variant or '-'}")
        products += sum(len(f.products) for f in found)
        files += len(found)
    print(
        f"{products} product{'s' if products != 1 else ''} in {files} file"
        f"{'s' if files != 1 else ''}"
        + (f" (more than {sweep.MAX_PRODUCTS}: export needs --yes)" if products > sweep.MAX_PRODUCTS else ""),
        file=sys.stderr,
    )
    return 0
