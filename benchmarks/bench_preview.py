# SPDX-License-Identifier: GPL-3.0-or-later
"""Mirror preview: error against run time.

One frame of a synthetic mirror clip (tracking/synthetic.py, ground-truth anchors) with the
crystal brooch on the tracked cloth, rendered by:

* EEVEE (direct: every part in one render over the video) at several sample counts, raytracing
  on and off;
* the decomposed pass-graph preview (view layers + compositor generated from the pass graph),
  EEVEE and Cycles;
* Cycles (direct) at 16/64/256 samples;
* the preview's optional dispersion pass (three renders at per-channel IORs, combined) on
  Cycles 64 and EEVEE 16 RT, to measure what it buys for this stone against its 3x cost;

all compared with the reference: Cycles at ``--ref-samples`` with dispersion (three renders at
per-channel IORs, :mod:`jewel_mirror.preview.reference`). Error on the jewel's region (the
bounding box, padded by 3 px, of the pixels where the reference differs from the video): PSNR
and SSIM, and NVIDIA FLIP when ``flip_evaluator`` imports. Prints a table, writes
``benchmarks/out/preview_error_time.png``, saves its results as ``benchmarks/out/bench_preview.json``
and writes its section of ``benchmarks/README.md`` (``benchmarks/readme.py``; ``--report-only``
writes it again from the saved results), and states the crossover (the fastest mode reaching
each PSNR level).

    .venv/bin/python benchmarks/bench_preview.py [--size 128] [--ref-samples 512] [--quick]

Why EEVEE's stone stays near 18 dB (topaz emerald cut on a silver plate, isolated with
minimal scenes: a glass box over an emissive checker, and the preview scene with one setting
changed at a time, EEVEE 4 spp at 128x96):

* Refraction works in this set-up: with an emissive checker on the plate the checker shows
  through the stone; the stone's alpha is 1 (film transparency is not the cause); removing the
  Volume Absorption, SLAB vs SPHERE thickness, full-resolution ray tracing, screen-trace
  quality and denoising change the PSNR by at most 0.4 dB; a black world turns plate *and*
  stone black: what the stone shows is the plate's own reflection of the environment.
* The Thickness written on the Material Output was ignored: EEVEE uses an *unlinked* socket's
  value not at all (it guesses a thickness from the bounds; thickness 0 unlinked renders the
  same picture as 10.8 mm unlinked, linked 0 does not). The preview now links a Value node
  (``JM EEVEE Thickness``); for this stone EEVEE's guess equalled the stone's depth, so the
  picture does not change.
* What remains is EEVEE's model: one screen-space refraction through a slab (or sphere) of
  that thickness, landing on the plate right behind the stone, which EEVEE shades as it looks
  in front (its bright reflection of the room), tinted once: the "milky" stone. The reference
  (Cycles) sees through the table mostly light that total internal reflection at the emerald
  cut's pavilion steps and the plate under the stone bring back from the viewer's side of the
  environment (the live video: the user), tinted and absorbed at each pass: a darker,
  saturated stone with a dark step frame. In-stone multiple reflection has no EEVEE setting;
  on the stone's pixels EEVEE is at 12 dB, on the rest of the jewel region at 20 dB.

Dispersion: the per-channel pass costs 3 renders; for topaz (B-G 0.014) it moves the PSNR by
hundredths of a dB (the table prints it), so the preview leaves it out below B-G 0.02 and logs
that (``--dispersion MIN_BG``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
sys.path.insert(0, str(Path(__file__).resolve().parent))
from readme import load_results, parse_args, publish  # noqa: E402

SECTION = "bench_preview"
"""Its section of benchmarks/README.md and its results, benchmarks/out/bench_preview.json."""


def make_clip(folder, w, h, n=3):
    from jewel_mirror.tracking import synthetic

    seq = synthetic.make_sequence(
        w, h, n, image="coffee", noise=0.5, region=(int(w * 0.3), int(h * 0.3), int(w * 0.7), int(h * 0.7))
    )
    video = os.path.join(folder, "clip.avi")
    seq.save(video)
    return video, seq.write_anchors(os.path.join(folder, "ANCHORS.json"), video)


def metrics(img, ref, box):
    from skimage.metrics import structural_similarity

    y0, y1, x0, x1 = box
    a = img[y0:y1, x0:x1].astype(np.float64) / 255
    b = ref[y0:y1, x0:x1].astype(np.float64) / 255
    mse = float(np.mean((a - b) ** 2))
    psnr = 99.0 if mse == 0 else 10 * np.log10(1 / mse)
    ssim = float(
        structural_similarity(a, b, channel_axis=2, data_range=1.0, win_size=min(7, (min(a.shape[:2]) // 2) * 2 - 1))
    )
    flip = None
    try:
        import flip_evaluator as flip_mod

        flip = float(flip_mod.evaluate(b.astype(np.float32), a.astype(np.float32), "LDR")[1])
    except Exception:  # noqa: BLE001 - not installed / API differs
        flip = None
    return psnr, ssim, flip


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=128, help="video width (height 3/4)")
    ap.add_argument("--ref-samples", type=int, default=512)
    ap.add_argument("--quick", action="store_true", help="fewer modes (smoke run)")
    ap.add_argument("--jewel", default=str(ROOT / "examples" / "crystal_brooch.json"))
    ap.add_argument("--replot", action="store_true", help="redraw the plot from the last JSON")
    args = parse_args(ap, argv, SECTION, render_section)
    if args.replot:
        d = load_results(SECTION)
        plot(d["rows"], *d["size"], d["reference_samples"])
        return 0
    sys.path.insert(0, str(ROOT.parent))
    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, reference, render, setup
    from jewel_mirror.session import blender_session

    w, h = args.size, args.size * 3 // 4
    tmp = tempfile.mkdtemp(prefix="jm-bench-preview-")
    video, anchors = make_clip(tmp, w, h)
    png = os.path.join(tmp, "f.png")
    cfg = config.load(args.jewel)
    inputs, _ = media.load_inputs(video, anchors)
    frame = 1
    eevee_samples = [1, 4] if args.quick else [1, 4, 16, 64]
    cycles_samples = [16] if args.quick else [16, 64, 256]
    rows = []

    def timed(label, scene, state, engine, samples, raytrace=True, repeat=1, dispersion=False):
        setup._set_engine(scene, engine, samples, raytrace)
        stones = reference.dispersive_stones(scene, 0.0)[0] if dispersion else {}
        state.last_frame = None
        render.render_frame(scene, state.frame_start + frame, png) if engine == "eevee" else None
        t = time.perf_counter()
        for _ in range(repeat):
            state.last_frame = None
            img = reference.render_channels(scene, state.frame_start + frame, png, stones)
        dt = (time.perf_counter() - t) / repeat
        print(f"  {label}: {dt:.2f} s", file=sys.stderr, flush=True)
        return label, engine, samples, dt, img

    results = []
    # direct scene: reference, Cycles, EEVEE
    bpy = blender_session()
    scene, state = setup.build_preview(cfg, inputs, engine="cycles", samples=16, mode="direct", scene=bpy.context.scene)
    t = time.perf_counter()
    ref = reference.render_dispersive(scene, state.frame_start + frame, png, args.ref_samples)
    t_ref = time.perf_counter() - t
    print(f"  reference (Cycles {args.ref_samples} x 3 channels): {t_ref:.1f} s", file=sys.stderr)
    for n in cycles_samples:
        results.append(timed(f"Cycles {n}", scene, state, "cycles", n))
    results.append(timed("Cycles 64 dispersion", scene, state, "cycles", 64, dispersion=True))
    for rt in (True, False):
        for n in eevee_samples:
            results.append(timed(f"EEVEE {n}{' RT' if rt else ''}", scene, state, "eevee", n, rt))
    results.append(timed("EEVEE 16 RT dispersion", scene, state, "eevee", 16, True, dispersion=True))
    video_img = np.array(bpy.data.images["JM Video"].pixels[:]).reshape(h, w, 4)[::-1, :, :3]
    video_img = (video_img * 255 + 0.5).astype(np.uint8)
    # decomposed pass-graph preview
    bpy = blender_session()
    scene, state = setup.build_preview(cfg, inputs, engine="eevee", samples=16, scene=bpy.context.scene)
    for n in [4] if args.quick else [4, 16]:
        results.append(timed(f"pass graph EEVEE {n} RT", scene, state, "eevee", n, True))
    results.append(timed("pass graph Cycles 16", scene, state, "cycles", 16))

    diff = np.abs(ref.astype(int) - video_img.astype(int)).max(-1) > 8
    ys, xs = np.nonzero(diff)
    if len(ys):
        box = (max(ys.min() - 3, 0), min(ys.max() + 4, h), max(xs.min() - 3, 0), min(xs.max() + 4, w))
    else:
        box = (0, h, 0, w)
    for label, engine, samples, dt, img in results:
        psnr, ssim, flip = metrics(img, ref, box)
        rows.append(
            {
                "mode": label,
                "engine": engine,
                "samples": samples,
                "seconds": dt,
                "psnr": psnr,
                "ssim": ssim,
                "flip": flip,
                "nan": bool(not np.all(np.isfinite(img))),
            }
        )
    header = f"{'mode':<24} {'s/frame':>8} {'PSNR dB':>8} {'SSIM':>6} {'FLIP':>6}"
    print(
        f"\nMirror preview, {w}x{h}, 1 frame, jewel region {box[3]-box[2]}x{box[1]-box[0]} px; "
        f"reference Cycles {args.ref_samples} spp x3 (dispersion) {t_ref:.1f} s"
    )
    print(header)
    for r in sorted(rows, key=lambda r: r["seconds"]):
        fl = f"{r['flip']:.3f}" if r["flip"] is not None else "  n/a"
        print(f"{r['mode']:<24} {r['seconds']:8.2f} {r['psnr']:8.2f} {r['ssim']:6.3f} {fl:>6}")
    print("\ncrossover (fastest mode reaching each error level):")
    crossover = {}
    for name, key, levels, better in (
        ("PSNR", "psnr", (18, 20, 25, 30, 35), 1),
        ("FLIP", "flip", (0.2, 0.1, 0.05, 0.03), -1),
    ):
        for level in levels:
            ok = [r for r in rows if r[key] is not None and better * (r[key] - level) >= 0]
            best = min(ok, key=lambda r: r["seconds"]) if ok else None
            unit = " dB" if key == "psnr" else ""
            op = ">=" if better > 0 else "<="
            text = f"{best['mode']} ({best['seconds']:.2f} s)" if best else "none"
            crossover[f"{name} {op} {level:g}"] = best["mode"] if best else None
            print(f"  {name} {op} {level:g}{unit}: {text}")
    by = {r["mode"]: r for r in rows}
    for a, b in (("Cycles 64", "Cycles 64 dispersion"), ("EEVEE 16 RT", "EEVEE 16 RT dispersion")):
        if a in by and b in by:
            print(
                f"  dispersion pass on {a}: {by[a]['psnr']:.2f} -> {by[b]['psnr']:.2f} dB, "
                f"{by[a]['seconds']:.2f} -> {by[b]['seconds']:.2f} s"
            )
    OUT.mkdir(parents=True, exist_ok=True)
    publish(
        SECTION,
        {
            "size": [w, h],
            "box": list(map(int, box)),
            "reference_seconds": t_ref,
            "reference_samples": args.ref_samples,
            "rows": rows,
            "crossover": crossover,
            "machine": _machine(),
            "quick": bool(args.quick),
        },
        render_section,
    )
    plot(rows, w, h, args.ref_samples)
    import cv2

    cv2.imwrite(str(OUT / "preview_reference.png"), ref[..., ::-1])
    tiles = [ref] + [img for *_x, img in results]
    names = ["reference"] + [label for label, *_x in results]
    sheet = []
    for img, name in zip(tiles, names):
        t = cv2.resize(img, (w * 2, h * 2), interpolation=cv2.INTER_NEAREST)[..., ::-1].copy()
        cv2.putText(t, name, (2, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1)
        sheet.append(t)
    while len(sheet) % 4:
        sheet.append(np.zeros_like(sheet[0]))
    rows_img = [np.concatenate(sheet[i : i + 4], 1) for i in range(0, len(sheet), 4)]
    cv2.imwrite(str(OUT / "preview_modes.png"), np.concatenate(rows_img, 0))
    print(f"wrote {OUT / 'preview_error_time.png'}")
    return 0


def render_section(results: dict) -> str:
    """The README section of saved results (``readme.publish``)."""
    w, h = results["size"]
    y0, y1, x0, x1 = results["box"]
    lines = [
        "## Mirror preview: error against run time",
        "",
        f"`.venv/bin/python benchmarks/bench_preview.py{' --quick' if results.get('quick') else ''}` on "
        f"{results['machine']}. One frame of a synthetic mirror clip with the crystal brooch on the tracked "
        f"cloth, {w}x{h}; error on the jewel's region ({x1 - x0}x{y1 - y0} px) against Cycles at "
        f"{results['reference_samples']} samples per channel at the per-channel IORs "
        f"({results['reference_seconds']:.1f} s). Plots: `out/preview_error_time.png`, `out/preview_modes.png`.",
        "",
        "| mode | s/frame | PSNR dB | SSIM | FLIP |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in sorted(results["rows"], key=lambda r: r["seconds"]):
        flip = "n/a" if r.get("flip") is None else f"{r['flip']:.3f}"
        lines.append(f"| {r['mode']} | {r['seconds']:.2f} | {r['psnr']:.2f} | {r['ssim']:.3f} | {flip} |")
    lines += ["", "The fastest mode reaching each error level:", "", "| level | mode |", "|---|---|"]
    for level, mode in results["crossover"].items():
        lines.append(f"| {level} | {mode or 'none'} |")
    return "\n".join(lines)


def _machine() -> str:
    import platform

    try:
        import bpy

        blender = bpy.app.version_string
    except ImportError:  # pragma: no cover
        blender = "?"
    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Blender {blender} (EEVEE through Mesa on the CPU)"
    )


def plot(rows, w, h, ref_samples):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    families = (
        ("Cycles", "o", lambda m: m.startswith("Cycles") and "dispersion" not in m),
        ("+ dispersion pass", "*", lambda m: "dispersion" in m),
        ("EEVEE RT", "s", lambda m: m.startswith("EEVEE") and m.endswith("RT")),
        ("EEVEE", "D", lambda m: m.startswith("EEVEE") and not m.endswith("RT") and "dispersion" not in m),
        ("pass graph EEVEE RT", "^", lambda m: m.startswith("pass graph EEVEE")),
        ("pass graph Cycles", "v", lambda m: m.startswith("pass graph Cycles")),
    )
    for lab, marker, sel in families:
        s2 = sorted((r for r in rows if sel(r["mode"])), key=lambda r: r["seconds"])
        if not s2:
            continue
        ls = "none" if "dispersion" in lab else "-"  # one point per base mode, not a curve
        kw = dict(marker=marker, label=lab, linestyle=ls, markersize=9 if ls == "none" else 6)
        ax[0].plot([r["seconds"] for r in s2], [r["psnr"] for r in s2], **kw)
        ax[1].plot([r["seconds"] for r in s2], [r["ssim"] for r in s2], **kw)
        fl = [r for r in s2 if r.get("flip") is not None]
        ax[2].plot([r["seconds"] for r in fl], [r["flip"] for r in fl], **kw)
    for a, name in zip(ax, ("PSNR (dB)", "SSIM", "FLIP (lower is better)")):
        a.set_xscale("log")
        a.set_xlabel("seconds per frame (this CPU, EEVEE via Mesa)")
        a.set_ylabel(name + " on the jewel region")
        a.grid(True, alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle(f"Mirror preview error vs time, {w}x{h}, ref Cycles {ref_samples} spp x3")
    fig.tight_layout()
    fig.savefig(OUT / "preview_error_time.png", dpi=110)


if __name__ == "__main__":
    sys.exit(main())
