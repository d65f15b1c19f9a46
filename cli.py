# SPDX-License-Identifier: GPL-3.0-or-later
"""The headless command line: ``python -m jewel_mirror SUBCOMMAND ...``.

Every subcommand prints a line per step on stderr, its result on stdout, and exits 0 on
success, 2 on a user mistake (the :class:`JewelError` message, without a traceback) and 1 on an
unexpected failure. Subcommands that need Blender import the ``bpy`` module lazily.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .domain.errors import JewelError
from .export import cli as export_cli
from .mirror import cli as mirror_cli
from .preview import cli as preview_cli
from .session import blender_session, step
from .tracking import cli as tracking_cli
from .turntable import cli as turntable_cli

ROOT = Path(__file__).resolve().parent
EXAMPLES = ROOT / "examples"


# --- report -------------------------------------------------------------------------------
def _report_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", type=Path, help="jewel file (.json or .toml)")
    p.add_argument("--out", type=Path, help="folder for NAME.report.json/.csv/.html and NAME.png")
    p.add_argument("--no-picture", action="store_true", help="skip the rendered picture")
    p.add_argument("--size", type=int, default=256, help="picture size in pixels (default 256)")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples (default 16)")


def run_report(args) -> int:
    from .domain import build, config, report, weights

    step(f"reading {args.config}")
    cfg = config.load(args.config)
    if args.out is None or args.no_picture:
        step(f"building {cfg.name} ({len(cfg.parts)} parts)")
        jewel = build.build(cfg)
        step("weighing")
        rep = report.product_report(jewel, weights.jewel_weights(jewel))
        if args.out is not None:
            for path in report.write_all(rep, args.out):
                step(f"wrote {path}")
        print(report.to_text(rep), end="")
        return 0
    for message in write_report_with_picture(cfg, args.out, args.size, args.samples, source=str(args.config)):
        step(message)
    return 0


def write_report_with_picture(cfg, out: Path, size: int, samples: int, source: str = ""):
    """Build ``cfg`` in Blender, write its report files with a rendered picture; yields
    progress lines and finally prints the report table."""
    from .domain import report

    yield "starting Blender"
    blender_session()
    from .addon import reporting, scene

    yield f"building {cfg.name} ({len(cfg.parts)} parts) in Blender"
    root = scene.create_jewel(cfg, source_file=source)
    yield f"rendering a {size}x{size} picture with Cycles ({samples} samples)"
    paths = reporting.write_report(root, out, size=size, samples=samples)
    for path in paths:
        yield f"wrote {path}"
    import json

    print(report.to_text(json.loads(root.jewel.report_json)), end="")


# --- schema, validate, demo ---------------------------------------------------------------
def _schema_args(p):
    p.add_argument("--out", type=Path, help="write the schema here instead of printing it")


def run_schema(args) -> int:
    from .domain import config

    text = config.schema_text()
    if args.out:
        config.write_atomic(args.out, text)
        step(f"wrote {args.out}")
    else:
        print(text, end="")
    return 0


def _validate_args(p):
    p.add_argument("configs", type=Path, nargs="+", help="jewel files to check")


def run_validate(args) -> int:
    from .domain import sweep

    failed = 0
    for path in args.configs:
        try:
            cfg, files = sweep.load(path)  # a sweep: its axes and every design it derives
            products = sum(len(f.products) for f in files)
            print(
                f"ok {path}: {cfg.name}, {len(cfg.parts)} parts"
                + (f", a sweep of {products} products in {len(files)} files" if cfg.sweep else "")
            )
        except JewelError as err:
            failed += 1
            print(f"error: {err}", file=sys.stderr)
    return 2 if failed else 0


def _demo_args(p):
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder (default out/demo)")
    p.add_argument("--example", default="solitaire_ring", help="bundled example to build")
    p.add_argument(
        "--mirror-example",
        default="crystal_brooch",
        help="bundled example worn in the mirror preview (default: the paper's brooch)",
    )
    p.add_argument(
        "--no-mirror", action="store_true", help="only the report and picture (no export, tracking or mirror preview)"
    )


DEMO_VIDEO = {"size": (240, 180), "frames": 12, "fps": 12.0, "samples": 8}
"""The demo's generated mirror recording: small, so that the whole demo takes about a minute."""
DEMO_CAPTURE = {"step": 8, "half_range": 88, "size": 96, "samples": 8}
"""The demo's turntable capture: 23 Cycles views at 8 degrees, 96 px (a few seconds)."""


def _demo_subcommand(*argv, module: str = "jewel_mirror") -> None:
    """Run one of our subcommands (``python -m module ...``) as a child process (its own
    Blender session), its progress lines passed through; a failure stops the demo with its
    exit code."""
    import subprocess

    proc = subprocess.run([sys.executable, "-m", module, *map(str, argv)], stdin=subprocess.DEVNULL)
    if proc.returncode != 0:
        raise SystemExit(proc.returncode)


def run_demo(args) -> int:
    """The whole product on bundled samples: the example's report and picture; then, unless
    ``--no-mirror``, the glTF + pass-graph export of both examples, a turntable capture of the
    example (Cycles) reconstructed as an image-based jewel, a generated mirror recording (a
    person's cloth moving, nothing downloaded) with two anchors tracked, and the mirror
    preview of the brooch and the image-based jewel worn on it (Cycles, a few samples), and the
    same in the runtime mirror (the web page, in headless Chromium)."""
    from .domain import config

    path = EXAMPLES / f"{args.example}.json"
    step(f"demo: {path.name} -> {args.out}")
    cfg = config.load(path)
    for message in write_report_with_picture(cfg, args.out, 256, 16, source=str(path)):
        step(message)
    if args.no_mirror:
        return 0
    mirror = EXAMPLES / f"{args.mirror_example}.json"
    config.load(mirror)  # a bad example fails here, before any work
    out = Path(args.out).resolve()
    step("demo: export (glTF + pass graph + report)")
    _demo_subcommand("export", path, *([mirror] if mirror != path else []), "--out", out / "export", "--workers", "1")
    cap = DEMO_CAPTURE
    views = len(range(-cap["half_range"], cap["half_range"] + 1, cap["step"]))
    step(f"demo: a turntable capture of {cfg.name} ({views} views, {cap['size']} px, Cycles) " f"-> {out / 'capture'}")
    _demo_subcommand(
        path,
        out / "capture",
        "--step",
        cap["step"],
        "--half-range",
        cap["half_range"],
        "--size",
        cap["size"],
        "--samples",
        cap["samples"],
        module="jewel_mirror.turntable.blender.render_capture",
    )
    step("demo: the image-based jewel (visual hull, atlas, view strip, glTF + pass graph)")
    _demo_subcommand("turntable", out / "capture", "--out", out / "image_based")
    from .tracking import synthetic

    w, h = DEMO_VIDEO["size"]
    region = (int(w * 0.3), int(h * 0.3), int(w * 0.7), int(h * 0.7))
    anchor = ((region[0] + region[2]) // 2, (region[1] + region[3]) // 2)
    video = out / "mirror.avi"
    step(f"demo: recording a mirror video ({w}x{h}, {DEMO_VIDEO['frames']} frames) -> {video}")
    seq = synthetic.make_sequence(
        w, h, DEMO_VIDEO["frames"], image="coffee", noise=0.5, fps=DEMO_VIDEO["fps"], region=region, anchor=anchor
    )
    synthetic.write_video(seq.frames, str(video), DEMO_VIDEO["fps"])
    anchors = out / "mirror.ANCHORS.json"
    beside = out / "beside.ANCHORS.json"  # a second anchor on the cloth, for the image-based jewel
    step("demo: tracking two anchors")
    for where, at in ((anchors, anchor), (beside, (region[0] + (region[2] - region[0]) // 8, anchor[1]))):
        _demo_subcommand(
            "track", video, "--region", ",".join(map(str, region)), "--anchor", ",".join(map(str, at)), "--out", where
        )
    step("demo: mirror preview")
    _demo_subcommand(
        "preview",
        f"{mirror}@mirror",
        video,
        anchors,
        beside,
        "--jewel",
        f"{out / 'image_based'}@beside",
        "--out",
        out / "preview.mp4",
        "--engine",
        "cycles",
        "--samples",
        DEMO_VIDEO["samples"],
        "--log",
        out / "preview.log",
    )
    step("demo: the runtime mirror (the same export, video and anchors in headless Chromium)")
    _demo_subcommand(
        "mirror",
        f"{out / 'export' / mirror.stem}.glb@mirror",
        f"{out / 'image_based'}@beside",
        "--video",
        video,
        "--anchors",
        anchors,
        "--anchors",
        beside,
        "--out",
        out / "runtime.mp4",
    )
    step(f"demo: done, see {out}")
    return 0


COMMANDS = {
    "report": (_report_args, run_report, "build a jewel and print (and write) its product report"),
    "validate": (_validate_args, run_validate, "check jewel files against the schema"),
    "schema": (_schema_args, run_schema, "print the JSON Schema of jewel files"),
    "demo": (_demo_args, run_demo, "the whole product on bundled samples: report, export, tracking, mirror preview"),
    "track": (tracking_cli.add_arguments, tracking_cli.run, "track jewel anchors in a mirror video"),
    "turntable": (
        turntable_cli.add_arguments,
        turntable_cli.run,
        "reconstruct an image-based jewel from a turntable capture",
    ),
    "export": (
        export_cli.add_arguments,
        export_cli.run,
        "export jewels as glTF + pass graph + report (on Dask workers, headless)",
    ),
    "sweep": (
        export_cli.add_sweep_arguments,
        export_cli.run_sweep,
        "list a jewel file's sweep: its products and files, nothing built",
    ),
    "preview": (
        preview_cli.add_arguments,
        preview_cli.run,
        "render the mirror preview of a jewel over a tracked video",
    ),
    "mirror": (
        mirror_cli.add_arguments,
        mirror_cli.run,
        "the runtime mirror in a real browser: frames rendered headless, or --serve",
    ),
}
"""Every subcommand: (add its arguments, run it, its one-line help)."""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m jewel_mirror", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")
    for name, (add, run, help_text) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        add(sp)
        sp.set_defaults(run=run)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except JewelError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
