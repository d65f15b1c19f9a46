# SPDX-License-Identifier: GPL-3.0-or-later
"""The runtime mirror against the Blender preview: milliseconds per frame and error.

Every jewel is exported (Blender's exporter), worn on a generated mirror recording (a textured
cloth moving, ground-truth anchors) at 640x360 and 1280x720 and rendered

* by the runtime mirror in headless Chromium (WebGL 2 on SwiftShader, this machine's CPU
  cores): the page's own milliseconds per frame (the frame's work waited for, not the
  read-back), with its colour passes single- and 4x multisampled, and the passes it executed;
* by the Blender preview of the same jewel, video and anchors (the pass graph executed by
  Blender: EEVEE 16 samples and Cycles 16 samples), seconds per frame, measured in the same run;

and one frame of each at 640x360 is compared on the jewel's region (the box where the
reference differs from the video, grown by 3 px) with the preview at Cycles ``--ref-samples``
(the reference: the same pass graph, path traced): PSNR and SSIM, error against run time.

Jewels: the solitaire, the crystal brooch, a ring with about 100 pave stones and a band with 1034
(the export benchmark's), and, held out (no choice of the runtime was tried on them), the halo
pendant and the stud earrings. Prints the table, writes ``benchmarks/out/bench_runtime.png``
and its section of ``benchmarks/README.md``.

    .venv/bin/python benchmarks/bench_runtime.py [--quick] [--frames 16] [--ref-samples 128]
        [--gl swiftshader|hardware]

``--quick``: 640x360 only, the reference at 32 samples.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_export  # noqa: E402 - the export benchmark's 100- and 1034-stone jewels
from readme import parse_args, publish  # noqa: E402

EXAMPLES = ROOT / "examples"
SIZES = ((640, 360), (1280, 720))
SECTION = "bench_runtime"
"""Its section of benchmarks/README.md and its results, benchmarks/out/bench_runtime.json."""
BUDGET_MS = 100.0
"""The budgeted column's frame budget (runtime/src/budget.js): the 1280x720 goal."""
ENGINE = {"eevee": "EEVEE", "cycles": "Cycles"}
SHOWN = ("solitaire", "brooch")
"""The jewels whose compared frames are shown side by side (benchmarks/out/runtime_vs_preview.png)."""


def jewels() -> list[tuple[str, dict, bool]]:
    """(label, jewel file data, held out)."""
    cfg = bench_export.configs()
    load = lambda name: json.loads((EXAMPLES / f"{name}.json").read_text())  # noqa: E731
    return [
        ("solitaire", cfg["solitaire"], False),
        ("brooch", load("crystal_brooch"), False),
        ("ring, 100 pave", cfg["ring_100"], False),
        ("band, 1034 pave", cfg["band_1000"], False),
        ("halo pendant", load("halo_pendant"), True),
        ("stud earrings", load("stud_earrings"), True),
    ]


def make_clip(folder: Path, w: int, h: int, n: int):
    """A generated mirror recording and its ANCHORS.json from the ground truth."""
    from jewel_mirror.tracking import synthetic

    seq = synthetic.make_sequence(
        w, h, n, image="coffee", noise=0.5, region=(int(w * 0.3), int(h * 0.3), int(w * 0.7), int(h * 0.7))
    )
    video = folder / f"clip_{w}x{h}.avi"
    synthetic.write_video(seq.frames, str(video), seq.fps)
    return video, Path(seq.write_anchors(str(folder / f"clip_{w}x{h}.ANCHORS.json"), str(video)))


def export_all(folder: Path, items) -> dict[str, Path]:
    files = []
    for _label, data, _held in items:
        path = folder / f"{data['name']}.json"
        path.write_text(json.dumps(data))
        files.append(path)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "jewel_mirror",
            "export",
            *map(str, files),
            "--out",
            str(folder),
            "--jobs",
            "1",
            "--quiet",
        ],
        capture_output=True,
        text=True,
    )
    if r.returncode:
        raise SystemExit(r.stderr[-3000:])
    return {label: folder / f"{data['name']}.glb" for label, data, _ in items}


def runtime_frames(glb, video, anchors, msaa, gl, keep=None, **session):
    """The page's ms per frame (median, the first two frames left out), passes executed, the
    picture of frame ``keep`` and the last frame's stats; ``session``: more of
    :class:`Session`'s fields (``stones``, ``budget``, ``page_options``). Under a budget the ms are
    the median of the second half of the frames (the level settled) and frame ``keep`` is
    rendered again at the end, at the level reached."""
    from jewel_mirror.mirror.cli import Session

    with Session([(glb, None)], str(video), [("clip", Path(anchors))], msaa=msaa, gl=gl, **session) as s:
        ms, passes, picture, stats = [], [], None, {}
        for i in s.range:
            rgb, stats = s.render(i)
            ms.append(stats["ms"])
            passes.append(stats["executed"])
            if i == keep:
                picture = rgb
        if session.get("budget") is not None:
            ms = ms[len(ms) // 2 :]
            if keep is not None:
                picture, _ = s.render(keep)
        errors = s.console_errors()
        gpu = next((line.split(";")[0] for line in s.log if line.startswith("WebGL 2 on")), "")
    if errors:
        raise SystemExit(f"the page reported errors: {errors[:3]}")
    return statistics.median(ms[2:] or ms), statistics.median(passes), picture, gpu, stats


PASS_GROUPS = ("video upload", "environment", "colour", "mask", "blur", "composite")


def pass_profile(glb, video, anchors, gl) -> dict:
    """Where a frame's time goes: median ms per group of passes (every pass waited for in
    turn, the page's ``profile``: the sum exceeds the frame's own ms by the waits)."""
    from jewel_mirror.mirror.cli import Session

    per = {g: [] for g in PASS_GROUPS}
    with Session(
        [(glb, None)], str(video), [("clip", Path(anchors))], msaa=0, gl=gl, page_options={"profile": True}
    ) as s:
        for i in s.range:
            _rgb, stats = s.render(i)
            if i < 2:
                continue
            sums = dict.fromkeys(PASS_GROUPS, 0.0)
            for label, v in stats["passMs"].items():
                sums[next((g for g in PASS_GROUPS if label.startswith(g)), "composite")] += v
            for g in PASS_GROUPS:
                per[g].append(sums[g])
    return {g: statistics.median(v) for g, v in per.items() if v}


def blender_frames(cfg_data, video, anchors, engine, samples, frames, keep=None):
    """The preview's seconds per frame (median of the frames after the first) and the picture
    of frame ``keep``."""
    import bpy

    from jewel_mirror.addon import scene as jscene
    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, render, setup

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    jscene.clear_caches()
    inputs, rng = media.load_inputs(str(video), str(anchors))
    scn, state = setup.build_preview(
        config.parse(cfg_data), inputs, engine=engine, samples=samples, scene=bpy.context.scene
    )
    fd, png = tempfile.mkstemp(suffix=".png")
    os.close(fd)
    times, picture = [], None
    for i in frames:
        t0 = time.perf_counter()
        rgb = render.render_frame(scn, state.frame_start + i, png)
        times.append(time.perf_counter() - t0)
        if i == keep:
            picture = rgb
    os.unlink(png)
    # the first frame also compiles shaders and syncs the scene: the later ones are the cost
    return statistics.median(times[1:] or times), picture


def metrics(img, ref, video_frame):
    """PSNR and SSIM of ``img`` against ``ref`` on the jewel's region (where the reference
    differs from the video, its box grown by 3 px)."""
    from skimage.metrics import structural_similarity

    changed = np.abs(ref.astype(np.int16) - video_frame).max(axis=2) > 8
    ys, xs = np.nonzero(changed)
    y0, y1 = max(ys.min() - 3, 0), min(ys.max() + 4, ref.shape[0])
    x0, x1 = max(xs.min() - 3, 0), min(xs.max() + 4, ref.shape[1])
    a = img[y0:y1, x0:x1].astype(np.float64) / 255
    b = ref[y0:y1, x0:x1].astype(np.float64) / 255
    mse = float(np.mean((a - b) ** 2))
    psnr = 99.0 if mse == 0 else 10 * np.log10(1 / mse)
    win = min(7, (min(a.shape[:2]) // 2) * 2 - 1)
    return psnr, float(structural_similarity(a, b, channel_axis=2, data_range=1.0, win_size=win))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="640x360 only, reference at 32 samples")
    ap.add_argument("--frames", type=int, default=16, help="frames rendered by the runtime (default 16)")
    ap.add_argument(
        "--blender-frames",
        type=int,
        default=2,
        help="frames rendered per Blender mode, the first left out of its time (default 2)",
    )
    ap.add_argument("--ref-samples", type=int, default=128)
    ap.add_argument("--gl", default="swiftshader", choices=["swiftshader", "hardware"])
    ap.add_argument(
        "--budget",
        type=float,
        default=BUDGET_MS,
        help=f"the frame budget of the budgeted column, ms (default {BUDGET_MS:g})",
    )
    ap.add_argument(
        "--engines",
        default="eevee,cycles",
        help="the Blender preview's engines timed (default eevee,cycles; EEVEE on these CPUs "
        "is the slower one by far)",
    )
    ap.add_argument("--sizes", help="sizes WxH,WxH (default 640x360,1280x720; --quick: 640x360)")
    args = parse_args(ap, argv, SECTION, render_section)
    if args.quick:
        args.ref_samples = 32
    engines = [e for e in args.engines.split(",") if e]
    if not engines or set(engines) - {"eevee", "cycles"}:
        raise SystemExit(f"--engines: eevee and/or cycles, not {args.engines!r}")
    sizes = (
        tuple(tuple(int(v) for v in t.split("x")) for t in args.sizes.split(","))
        if args.sizes
        else SIZES[:1]
        if args.quick
        else SIZES
    )
    args.engines = engines
    from jewel_mirror.session import blender_session

    items = jewels()
    keep = 4  # the frame compared with the reference
    tmp = Path(tempfile.mkdtemp(prefix="jm-bench-runtime-"))
    print(f"exporting {len(items)} jewels", file=sys.stderr, flush=True)
    glbs = export_all(tmp, items)
    blender_session()
    rows, gpu, shown = [], "", []
    for w, h in sizes:
        video, anchors = make_clip(tmp, w, h, args.frames)
        import cv2

        cap = cv2.VideoCapture(str(video))
        video_frames = []
        while True:
            ok, f = cap.read()
            if not ok:
                break
            video_frames.append(np.ascontiguousarray(f[:, ::-1, ::-1]))
        for label, data, held in items:
            row = {"jewel": label, "held_out": held, "size": f"{w}x{h}"}
            compare = (w, h) == SIZES[0]
            for msaa in (0, 4):
                ms, passes, pic, gpu, _ = runtime_frames(
                    glbs[label], video, anchors, msaa, args.gl, keep if compare else None
                )
                row[f"runtime{msaa}_ms"], row["passes"], row[f"runtime{msaa}_pic"] = ms, passes, pic
            # the same frames with every stone one refraction (the stones' share of the time)
            row["simple_ms"], *_ = runtime_frames(glbs[label], video, anchors, 0, args.gl, None, stones="simple")
            # under a frame budget: the level the stones settle at, and its picture
            row["budget_ms"], _p, row["budget_pic"], _g, last = runtime_frames(
                glbs[label], video, anchors, 0, args.gl, keep if compare else None, budget=args.budget
            )
            row["budget_stones"] = last["quality"]["stones"]
            row["profile"] = pass_profile(glbs[label], video, anchors, args.gl)
            bframes = range(keep - args.blender_frames + 1, keep + 1)
            for engine in args.engines:
                s, pic = blender_frames(data, video, anchors, engine, 16, bframes, keep if compare else None)
                row[f"{engine}_s"], row[f"{engine}_pic"] = s, pic
            if compare:
                _s, ref = blender_frames(data, video, anchors, "cycles", args.ref_samples, [keep], keep)
                for mode in ("runtime0", "runtime4", "budget", *args.engines):
                    row[f"{mode}_psnr"], row[f"{mode}_ssim"] = metrics(row[f"{mode}_pic"], ref, video_frames[keep])
                if label in SHOWN:
                    shown.append(
                        (
                            label,
                            [row["runtime0_pic"], *(row[f"{e}_pic"] for e in args.engines), ref],
                            video_frames[keep],
                            args.engines,
                        )
                    )
            fastest = min(row[f"{e}_s"] for e in args.engines)
            row["speedup"] = fastest * 1000 / row["runtime0_ms"]
            for k in [k for k in row if k.endswith("_pic")]:
                del row[k]
            rows.append(row)
            blender = ", ".join(f"{ENGINE[e]} 16 {row[f'{e}_s']:.2f} s" for e in args.engines)
            print(
                f"{label} {w}x{h}: runtime {row['runtime0_ms']:.1f} / {row['runtime4_ms']:.1f} ms "
                f"(msaa 0 / 4), under {args.budget:g} ms {row['budget_ms']:.1f} ms ({row['budget_stones']}), "
                f"{row['passes']:g} passes; {blender}; {row['speedup']:.0f}x",
                file=sys.stderr,
                flush=True,
            )
    plot(rows)
    if shown:
        side_by_side(shown, args.ref_samples)
    print(publish(SECTION, {"rows": rows, "args": vars(args), "gpu": gpu}, render_section))
    return 0


def render_section(results: dict) -> str:
    """The README section of saved results (``readme.publish``)."""
    from types import SimpleNamespace

    text = report(results["rows"], SimpleNamespace(**results["args"]), results["gpu"], results["machine"])
    return text + (
        "\n\n![runtime against the preview](out/bench_runtime.png)\n\n"
        "![the jewels in each](out/runtime_vs_preview.png)"
    )


def _cell(r, key, fmt):
    return format(r[key], fmt) if key in r else "-"


def report(rows, args, gpu, machine: str) -> str:
    engines = getattr(args, "engines", ["eevee", "cycles"])
    budget = getattr(args, "budget", None)
    budgeted = budget is not None and any("budget_ms" in r for r in rows)
    lines = [
        "## Runtime mirror against the Blender preview",
        "",
        f"`.venv/bin/python benchmarks/bench_runtime.py{' --quick' if args.quick else ''}"
        f"{'' if engines == ['eevee', 'cycles'] else ' --engines ' + ','.join(engines)}"
        f"{' --sizes ' + args.sizes if getattr(args, 'sizes', None) else ''}` on {machine}; "
        f"{gpu.replace('WebGL 2 on ', 'WebGL 2 on ')}. The runtime's ms (its stones traced, "
        "runtime/src/gems.js; beside it the same frames with every stone one refraction"
        + (
            f", and the stones under a frame budget of {budget:g} ms, runtime/src/budget.js: the median of "
            "the second half of the frames, at the level the stones settled at"
            if budgeted
            else ""
        )
        + "): the page's own, per frame "
        f"(median of {args.frames - 2} frames), the frame's GPU work waited for; Blender: seconds per "
        f"frame (median of {args.blender_frames}), the preview's pass graph (view layers and compositor)"
        + (
            ""
            if "eevee" in engines
            else "; EEVEE not timed in this run (on these CPUs it is the slower "
            "Blender mode by far: 4-17x Cycles 16 at 640x360)"
        )
        + ".",
        "",
        "| jewel | set | size | runtime ms (msaa 0 / 4) | stones one refraction, ms | "
        + (f"under {budget:g} ms: ms (stones) | " if budgeted else "")
        + "passes | EEVEE 16 s | Cycles 16 s | fastest Blender / runtime |",
        "|---|---|---|---:|---:|" + ("---|" if budgeted else "") + "---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['jewel']} | {'held-out' if r['held_out'] else 'dev'} | {r['size']} | "
            f"{r['runtime0_ms']:.1f} / {r['runtime4_ms']:.1f} | {_cell(r, 'simple_ms', '.1f')} | "
            + (f"{_cell(r, 'budget_ms', '.1f')} ({r.get('budget_stones', '-')}) | " if budgeted else "")
            + f"{r['passes']:g} | {_cell(r, 'eevee_s', '.2f')} | {_cell(r, 'cycles_s', '.2f')} | "
            f"{r['speedup']:.0f}x |"
        )
    modes = [m for m in ("runtime0", "runtime4", "budget", "eevee", "cycles") if any(f"{m}_psnr" in r for r in rows)]
    names = {
        "runtime0": "runtime",
        "runtime4": "runtime, msaa 4",
        "budget": f"runtime under {budget:g} ms" if budget else "",
        "eevee": "EEVEE 16",
        "cycles": "Cycles 16",
    }
    lines += [
        "",
        f"Error on the jewel's region of frame 4 at {rows[0]['size'] if rows else ''} against the preview at Cycles "
        f"{args.ref_samples} samples (the same pass graph, path traced), PSNR dB / SSIM:",
        "",
        "| jewel | set | " + " | ".join(names[m] for m in modes) + " |",
        "|---|---|" + "---:|" * len(modes),
    ]
    for r in rows:
        if "runtime0_psnr" not in r:
            continue
        cells = " | ".join(f"{r[f'{m}_psnr']:.2f} / {r[f'{m}_ssim']:.3f}" if f"{m}_psnr" in r else "-" for m in modes)
        lines.append(f"| {r['jewel']} | {'held-out' if r['held_out'] else 'dev'} | {cells} |")
    if any("profile" in r for r in rows):
        lines += [
            "",
            "Where a frame's time goes (stones traced, msaa 0): median ms per group of passes, each pass waited "
            "for in turn (the page's `profile` option; the waits add to the sum):",
            "",
            "| jewel | size | " + " | ".join(PASS_GROUPS) + " |",
            "|---|---|" + "---:|" * len(PASS_GROUPS),
        ]
        for r in rows:
            if "profile" in r:
                lines.append(
                    f"| {r['jewel']} | {r['size']} | "
                    + " | ".join(f"{r['profile'].get(g, 0):.1f}" for g in PASS_GROUPS)
                    + " |"
                )
    return "\n".join(lines)


def side_by_side(shown, ref_samples):
    """The jewel's region of the compared frame in each renderer, three times its size."""
    import cv2

    strips = []
    for label, pics, frame, engines in shown:
        titles = [
            "runtime (browser)",
            *(f"Blender {ENGINE[e]} 16" for e in engines),
            f"Cycles {ref_samples} (reference)",
        ]
        changed = np.abs(pics[-1].astype(np.int16) - frame).max(axis=2) > 8
        ys, xs = np.nonzero(changed)
        y0, y1 = max(ys.min() - 12, 0), min(ys.max() + 12, frame.shape[0])
        x0, x1 = max(xs.min() - 12, 0), min(xs.max() + 12, frame.shape[1])
        tiles = []
        for title, pic in zip(titles, pics):
            tile = cv2.resize(
                np.ascontiguousarray(pic[y0:y1, x0:x1, ::-1]), None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST
            )
            cv2.putText(
                tile, f"{label}: {title}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
            )
            tiles.append(tile)
        strips.append(np.concatenate(tiles, axis=1))
    width = max(s.shape[1] for s in strips)
    strips = [np.pad(s, ((0, 4), (0, width - s.shape[1]), (0, 0))) for s in strips]
    cv2.imwrite(str(OUT / "runtime_vs_preview.png"), np.concatenate(strips, axis=0))


def plot(rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5))
    labels = [f"{r['jewel']}\n{r['size']}" for r in rows]
    x = np.arange(len(rows))
    modes = (
        ("runtime0_ms", "runtime", 1),
        ("runtime4_ms", "runtime, msaa 4", 1),
        ("budget_ms", "runtime, budget", 1),
        ("eevee_s", "Blender EEVEE 16", 1000),
        ("cycles_s", "Blender Cycles 16", 1000),
    )
    modes = [m for m in modes if all(m[0] in r for r in rows)]
    for k, (key, name, scale) in enumerate(modes):
        a.bar(x + (k - (len(modes) - 1) / 2) * 0.16, [r[key] * scale for r in rows], 0.16, label=name)
    a.set_yscale("log")
    a.set_ylabel("ms per frame (log)")
    a.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
    a.axhline(100, color="grey", lw=0.8, ls="--")
    a.legend(fontsize=8)
    a.set_title("time per frame (SwiftShader on the CPU / Blender on the CPU)")
    marks = (
        ("runtime", "runtime0", "runtime0_ms", 1e-3, "o"),
        ("runtime, msaa 4", "runtime4", "runtime4_ms", 1e-3, "s"),
        ("runtime, budget", "budget", "budget_ms", 1e-3, "D"),
        ("EEVEE 16", "eevee", "eevee_s", 1, "^"),
        ("Cycles 16", "cycles", "cycles_s", 1, "v"),
    )
    for mode, pm, key_t, scale, marker in marks:
        pts = [(r[key_t] * scale, r[f"{pm}_psnr"]) for r in rows if f"{pm}_psnr" in r and key_t in r]
        if pts:
            b.scatter(*zip(*pts), marker=marker, label=mode)
    b.set_xscale("log")
    b.set_xlabel("seconds per frame (log)")
    b.set_ylabel("PSNR on the jewel's region, dB")
    b.set_title("error against run time (640x360, vs Cycles reference)")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "bench_runtime.png", dpi=110)


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    os._exit(code)  # bpy's exit handlers can hang (see jewel_mirror.session.exit_process)
