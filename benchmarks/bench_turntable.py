# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the image-based jewel: held-out view error against capture density, blend mode
and run time; visual hull IoU / Chamfer against voxel resolution and reconstruction time.

    .venv/bin/python benchmarks/bench_turntable.py [--jewels crystal_brooch,glass_pendant,solitaire_ring]
        [--report-only]
    .venv/bin/python benchmarks/bench_turntable.py --detail [--jewel crystal_brooch] [--size 128]
        [--samples 64] [--out benchmarks/out] [--views-only]

The default run (its section of benchmarks/README.md, through benchmarks/readme.py; results in
benchmarks/out/bench_turntable.json): every jewel of :data:`JEWELS` (the brooch, a pendant with
a pale stone in an open bezel against a grey backdrop seen through it, with a second backdrop
per view, and the solitaire ring, held out of every choice of the code), each captured by
Cycles with the held-out views below; per density (91, 46, 23, 12 views) the naive blend and
ours (with and without its fallback to the naive blend), linear and Bezier, on the same 18
held-out views, Bezier against linear on highlights, and the hull (64 voxels) against the true
mesh and the exact visual hull of the same views (the pendant's also without its second
backdrop).

``--runtime``: the renderers' frames, added to the saved results: per jewel and density the
reconstruction exported as ``turntable`` does, its held-out views drawn by the runtime mirror
(headless Chromium) and by Blender's node group (Cycles, in a child process), beside the naive
blend and ours on the same views; also scored against a second render of each held-out view.

``--detail``: one jewel in detail, printed only (the former full analysis):

A Cycles capture of a bundled jewel (:mod:`jewel_mirror.turntable.blender.render_capture`: 91 views,
2 degrees, +-90, camera raised 20 degrees, denoised, in a child process) plus held-out views at
odd degrees (half way between two captures of the 91) and *between* (at half degrees: a quarter
of the way, where the Bezier and linear blends differ); captures of 46, 23 and 12 views are
every 2nd/4th/8th view of it. Every line is printed for the odd, the between and all held-out
views. For each
density it renders the held-out views with the naive peer (the two nearest images blended, no
geometry) and with ours (:func:`jewel_mirror.turntable.blending.render_view`: hull warp +
residual flow, flow only, none, selected per pixel by photo-consistency), each with the three
blend modes (nearest, linear, Bezier), on the same views and the same masks, printing PSNR
(full frame, jewel region = pixels differing from the background, the highlights = the
brightest 10% of jewel pixels), SSIM and ms per view; ours with the hull carved with the
tilted capture's views too (``tilted``); ablations (hull warp alone, hull + flow,
flow alone) in linear mode; the Bezier blend against the linear one on highlights per view, and
for several steepness values. Then hull IoU and Chamfer (mm) to the true mesh for several
resolutions with reconstruction times, and IoU to the *exact visual hull of the true mesh*
from the same views (silhouettes rasterised from truth.npz at 4x the pixels, carved at 160,
:func:`jewel_mirror.turntable.evaluate.exact_visual_hull`):
what no silhouette method can exceed. Plot: OUT/bench_turntable.png (another ``--jewel``:
OUT/bench_turntable_JEWEL.png). The capture is cached
in OUT/turntable_capture_* (rebuilt if absent). ``--views-only``: the held-out view tables and
the noise floor only (no tilted capture, no hull tables, no plot), e.g. for a capture with less
noise (``--samples 1024``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))

from jewel_mirror.turntable import blending, capture, evaluate, pipeline  # noqa: E402

sys.path.insert(0, HERE)
from readme import parse_args, publish  # noqa: E402

SECTION = "bench_turntable"
"""Its section of benchmarks/README.md and its results, benchmarks/out/bench_turntable.json."""
JEWELS = {
    "crystal_brooch": dict(description="the paper's brooch: a silver plate under an emerald-cut topaz; green backdrop"),
    "glass_pendant": dict(
        description="a pale glass-like stone (aquamarine, IOR 1.58) in an open-backed gold bezel with a bail "
        "(benchmarks/jewels/glass_pendant.json); grey backdrop seen through the stone, a second "
        "(green) backdrop per view",
        render=dict(backdrop=(0.5, 0.5, 0.5), second_backdrop=(0.05, 0.35, 0.08), see_through=True),
    ),
    "solitaire_ring": dict(
        description="a diamond solitaire ring (the ring's hole must stay open); green backdrop", held_out=True
    ),
}
"""The benchmark's jewels; ``held_out``: no choice of the code (segmentation, fallback rule)
was tuned on it."""
VIEW_METHODS = ("naive-linear", "naive-bezier", "ours-linear", "ours-bezier", "select-linear")

HELDOUT_ODD = [-83.0, -61.0, -37.0, -13.0, 3.0, 21.0, 45.0, 67.0, 85.0]
HELDOUT_BETWEEN = [-74.5, -52.5, -29.5, -8.5, 9.5, 30.5, 51.5, 72.5, 88.5]
HELDOUT = HELDOUT_ODD + HELDOUT_BETWEEN
RIGS = {
    "the ring + full turns tilted -60 and 60 deg": [(0.0, 90), (-60.0, 180), (60.0, 180)],
    "the ring + full turns tilted -60, -30, 30, 60 deg": [(0.0, 90)] + [(t, 180) for t in (-60.0, -30.0, 30.0, 60.0)],
}
"""Capture rigs for the visual hull bound: (tilt of the second axis, half range of the turn)."""
TILTED = [(float(a), t) for t in (-60.0, 60.0) for a in range(-180, 180, 8)]
"""The tilted views rendered for the hull with a second axis (full turns at 8 deg)."""
STEEPNESS = (0.5, 1.0, 2.0, 4.0, 8.0)
"""Bezier steepness values compared (4, the default, included)."""
SETS = {"odd": set(HELDOUT_ODD), "between": set(HELDOUT_BETWEEN), "all": set(HELDOUT)}
METHODS = (
    "naive-nearest",
    "naive-linear",
    "naive-bezier",
    "ours-nearest",
    "ours-linear",
    "ours-bezier",
    "tilted-linear",
    "warp-linear",
    "hull-linear",
    "flow-linear",
)
"""``tilted``: ours with the hull carved with the tilted views too (the ring's images blended)."""


def _cached_capture(a, folder: str, step: float, half_range: float, **kw) -> None:
    """Render the Cycles capture of ``a.jewel`` into ``folder`` in a child process, unless it
    is there already (``kw``: :func:`~jewel_mirror.turntable.blender.render_capture.render`'s)."""
    if os.path.isfile(os.path.join(folder, "manifest.json")):
        return
    t = time.perf_counter()
    args = ", ".join(f"{k}={v!r}" for k, v in kw.items())
    code = (
        "import sys,os; from jewel_mirror.turntable.blender import render_capture as r; "
        f"r.render({_jewel_file(a.jewel)!r}, {folder!r}, "
        f"{step}, {half_range}, {a.size}, {a.samples}, {args}, progress=lambda m: None); "
        "sys.stdout.flush(); os._exit(0)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    print(f"rendered {folder} in {time.perf_counter() - t:.1f} s")


def _second_renders(a, jewel: str, folder: str) -> dict:
    """Every held-out view rendered again with other seeds (a second capture of two views and
    the held-out ones, with the jewel's own backdrops, cached beside the first): angle -> image.
    A target whose noise no capture shares: the captures' own noise cannot be copied into it."""
    second = _jewel_capture(a, jewel, folder + "_second", 180.0, seed=100_000)
    return {ang: img for ang, img, _ in second.heldout}


def _jewel_capture(a, jewel: str, folder: str, step: float, **kw):
    """A capture of ``jewel`` over +-90 deg in ``step`` deg with the held-out views, with the
    jewel's own backdrops, rendered once and cached (``kw``: more of ``render``'s), loaded."""
    render = dict(JEWELS[jewel].get("render", {}), **kw)
    _cached_capture(
        argparse.Namespace(jewel=jewel, size=a.size, samples=a.samples), folder, step, 90.0, heldout=HELDOUT, **render
    )
    return capture.load(folder)


def _noise_floor(a, folder: str, full) -> None:
    """The reference's own noise: PSNR of each held-out view against its second render
    (:func:`_second_renders`), per set. A noise-free prediction would score about 3 dB above it
    (half the error power), a perfect prediction with its own noise exactly it."""
    second = _second_renders(a, a.jewel, folder)
    cells = []
    for name in ("odd", "between"):
        values = [evaluate.psnr(img, second[ang]) for ang, img, _ in full.heldout if ang in SETS[name]]
        cells.append(f"{name} {np.mean(values):.2f} dB ({min(values):.2f}-{max(values):.2f})")
    print(
        "\nnoise floor: each held-out view against a render of it with other seeds, full frame: "
        + ", ".join(cells)
        + " (a noise-free prediction would score about 3 dB more)"
    )


def _where_the_iou_goes(cap, tilted, truth) -> None:
    """The tilted hull at 64 voxels step by step towards the bound: the pipeline's segmented
    silhouettes; the true mesh's silhouettes (pixel centres) at the capture's pixels and at
    twice as many; then the exact visual hull of the same rig (4x the pixels, 160 voxels)."""
    from jewel_mirror.turntable import calibration, hull, raster, silhouettes

    v, f = truth["vertices"], truth["faces"]
    K = calibration.intrinsics(cap)[0]
    angles = list(cap.angles) + [t[0] for t in tilted]
    tilts = [0.0] * len(cap.angles) + [t[1] for t in tilted]
    w, h = cap.size
    seg = silhouettes.segment_all(list(cap.images) + [t[2] for t in tilted], cap.background, pipeline.Options().segment)
    volume = hull.auto_volume(seg[: len(cap.angles)], K, cap.camera, cap.angles)
    print("\nwhere the tilted hull's IoU goes (46 + tilted views, 64 voxels, the true rig)")

    def rig_at(scale):  # the projections of every view with ``scale`` times the pixels
        return calibration.projections(calibration.scaled_intrinsics(K, scale), cap.camera, angles, tilts)

    steps = [("segmented silhouettes (the pipeline's)", seg, rig_at(1))]
    for scale in (1, 2):
        Ps = rig_at(scale)
        steps.append(
            (
                f"true silhouettes, {scale}x the pixels",
                [raster.mesh_mask(v, f, P, (h * scale, w * scale)) for P in Ps],
                Ps,
            )
        )
    for label, sils, Ps in steps:
        r = hull.reconstruct(sils, Ps, volume, 64)
        print(f"  {label:<44} IoU {evaluate.iou(r.vertices, r.faces, v, f):.3f}")
    rig = [(cap.camera, cap.angles)] + [
        (cap.camera, [t[0] for t in tilted if t[1] == tilt], tilt) for tilt in sorted({t[1] for t in tilted})
    ]
    vb = evaluate.exact_visual_hull_of_rigs(cap.K, rig, cap.size, v, f)
    print(f"  {'exact visual hull of this rig (the bound)':<44} IoU {evaluate.iou(*vb, v, f):.3f}")


def detail(argv=None):
    """The one-jewel analysis (``--detail``): every method and ablation, the tilted rig, the
    noise floor, hull resolutions, the IoU's losses step by step and the plot."""
    p = argparse.ArgumentParser()
    p.add_argument("--detail", action="store_true")
    p.add_argument("--jewel", default="crystal_brooch")
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--out", default=os.path.join(HERE, "out"))
    p.add_argument("--resolutions", default="32,48,64,96,128")
    p.add_argument(
        "--views-only",
        action="store_true",
        help="held-out views and noise floor only (no tilted capture, hull or plot)",
    )
    a = p.parse_args(argv)
    methods = [m for m in METHODS if not (a.views_only and m.startswith("tilted"))]
    # "_n": every shot rendered with its own seed (independent noise, as photographs)
    folder = _capture_folder(a.out, a.jewel, a.size, a.samples)
    _cached_capture(a, folder, 2.0, 90.0, heldout=HELDOUT, **JEWELS.get(a.jewel, {}).get("render", {}))
    full = capture.load(folder)
    truth = np.load(os.path.join(folder, "truth.npz"))
    rows = []
    models = {}
    print(
        f"\nheld-out views: odd {HELDOUT_ODD} deg, between {HELDOUT_BETWEEN} deg; {a.jewel}, "
        f"{a.size} px; PSNR of the full frame, the jewel region (jw) and its highlights (hl)"
    )
    print(
        f"{'views':>5} {'method':>14} {'set':>7} {'PSNR':>6} {'PSNRjw':>6} {'PSNRhl':>6} {'SSIM':>6} "
        f"{'ms/view':>8} {'vs naive':>8}"
    )
    tilted = None
    if not a.views_only:
        tilted_folder = folder + "_tilted"
        _cached_capture(a, tilted_folder, 8.0, 88.0, heldout=[], tilted=TILTED)
        tilted = capture.load(tilted_folder, with_heldout=False).tilted
    for every in (1, 2, 4, 8):
        keep = np.arange(0, len(full.angles), every)
        cap = capture.subset(full, keep)
        model = pipeline.reconstruct(cap, pipeline.Options(textures=False))
        models[len(keep)] = model
        # the same warp through the hull carved with the tilted views too (a better hull)
        model_tilted = (
            None
            if tilted is None
            else pipeline.reconstruct(dataclasses.replace(cap, tilted=tilted), pipeline.Options(textures=False))
        )
        for method in methods:
            each = []
            for ang, img, _ in full.heldout:
                t = time.perf_counter()
                how, mode = method.split("-")
                if how == "naive":
                    out = blending.naive_view(cap.images, cap.angles, ang, mode)
                elif how == "tilted":
                    out = blending.render_view(model_tilted, ang, mode, method="select")
                else:
                    out = blending.render_view(model, ang, mode, method="select" if how == "ours" else how)
                ms = 1000 * (time.perf_counter() - t)
                jw = np.abs(img.astype(float) - full.background).max(axis=2) > 20
                hl = evaluate.highlight_mask(img, full.background)
                each.append(
                    dict(
                        angle=ang,
                        psnr=evaluate.psnr(out, img),
                        psnr_jewel=evaluate.psnr(out, img, jw),
                        psnr_hl=evaluate.psnr(out, img, hl),
                        ssim=evaluate.ssim(out, img),
                        ms=ms,
                    )
                )
            for name, angles in SETS.items():
                sel = [e for e in each if e["angle"] in angles]
                r = dict(
                    views=len(keep),
                    method=method,
                    set=name,
                    **{k: float(np.mean([e[k] for e in sel])) for k in ("psnr", "psnr_jewel", "psnr_hl", "ssim")},
                    ms=float(np.median([e["ms"] for e in sel])),
                    psnr_hl_each=[e["psnr_hl"] for e in sel],
                    psnr_each=[e["psnr"] for e in sel],
                )
                rows.append(r)
                ref = next(
                    (
                        q
                        for q in rows
                        if q["views"] == r["views"] and q["set"] == name and q["method"] == "naive-" + mode
                    ),
                    r,
                )
                print(
                    f"{r['views']:>5} {method:>14} {name:>7} {r['psnr']:6.2f} {r['psnr_jewel']:6.2f} "
                    f"{r['psnr_hl']:6.2f} {r['ssim']:6.3f} {r['ms']:8.1f} {r['psnr'] - ref['psnr']:+8.2f}"
                )
    _noise_floor(a, folder, full)
    print("\nBezier vs linear on highlights (dB per held-out view, + = Bezier better):")
    for v in (91, 46, 23, 12):
        for how in ("ours", "naive"):
            for name in ("odd", "between"):
                lin = next(r for r in rows if r["views"] == v and r["set"] == name and r["method"] == how + "-linear")[
                    "psnr_hl_each"
                ]
                bez = next(r for r in rows if r["views"] == v and r["set"] == name and r["method"] == how + "-bezier")[
                    "psnr_hl_each"
                ]
                d = np.array(bez) - np.array(lin)
                print(
                    f"  {v:>3} views {how:>5} {name:>7}: mean {d.mean():+.3f}, min {d.min():+.3f}: "
                    + " ".join(f"{x:+.2f}" for x in d)
                )
    print(
        "\nBezier steepness (ours, every held-out view): highlight PSNR minus the linear blend's, " "mean / worst view"
    )
    print(f"{'steepness':>9} " + " ".join(f"{str(v) + ' views':>16}" for v in models))
    highlights = [evaluate.highlight_mask(img, full.background) for _, img, _ in full.heldout]
    for steep in STEEPNESS:
        cells = []
        for v, model in models.items():
            # the linear blend's, per held-out view in order, from the table above
            lin = next(r for r in rows if r["views"] == v and r["set"] == "all" and r["method"] == "ours-linear")[
                "psnr_hl_each"
            ]
            d = [
                evaluate.psnr(blending.render_view(model, ang, "bezier", steepness=steep), img, hl) - ref
                for (ang, img, _), hl, ref in zip(full.heldout, highlights, lin)
            ]
            cells.append(f"{np.mean(d):+7.3f} / {np.min(d):+6.3f}")
        print(f"{steep:>9g} " + " ".join(f"{c:>16}" for c in cells))
    if a.views_only:
        return 0
    cap = capture.subset(full, np.arange(0, len(full.angles), 2))
    exact = evaluate.exact_visual_hull(cap.K, cap.camera, cap.angles, cap.size, truth["vertices"], truth["faces"])
    print(
        f"\nexact visual hull of the true mesh (46 views): IoU with the true mesh "
        f"{evaluate.iou(exact[0], exact[1], truth['vertices'], truth['faces']):.3f} (the bound)"
    )
    print("the same bound for richer rigs (a second rotation axis: the jewel tilted; 4 deg steps):")
    for label, rigs in RIGS.items():
        rr = [(cap.camera, cap.angles if span == 90 else np.arange(-180.0, 180.0, 4.0), tilt) for tilt, span in rigs]
        vb = evaluate.exact_visual_hull_of_rigs(cap.K, rr, cap.size, truth["vertices"], truth["faces"])
        print(f"  {label:<44} IoU {evaluate.iou(*vb, truth['vertices'], truth['faces']):.3f}")
    print("visual hull vs the true mesh (46 views)")
    print(
        f"{'res':>4} {'carving':>9} {'voxel mm':>8} {'IoU':>6} {'IoU exVH':>8} {'Chamfer mm':>10} {'time s':>7} "
        f"{'cover':>6}"
    )
    hull_rows = []
    for carving, resolutions in (
        ("subpixel", [int(x) for x in a.resolutions.split(",")]),
        ("footprint", [64, 128]),
        ("centre", [64, 128]),
    ):
        for res in resolutions:
            t = time.perf_counter()
            model = pipeline.reconstruct(cap, pipeline.Options(resolution=res, textures=False, carving=carving))
            dt = time.perf_counter() - t
            i = evaluate.iou(model.vertices, model.faces, truth["vertices"], truth["faces"])
            ix = evaluate.iou(model.vertices, model.faces, *exact)
            c = evaluate.chamfer(model.vertices, model.faces, truth["vertices"], truth["faces"])
            h = float(np.max(model.volume["size"])) / res
            if carving == "subpixel":
                hull_rows.append((res, h, i, c, dt, ix))
            print(
                f"{res:>4} {carving:>9} {h:8.3f} {i:6.3f} {ix:8.3f} {c:10.3f} {dt:7.2f} {model.coverage.min():6.3f}"
                + ("  (not covering)" if carving == "centre" else "")
            )
    print(f"\nthe 46 views + {len(tilted)} tilted views (full turns at 8 deg, tilts -60 and 60 deg)")
    for res in (64, 128):
        t = time.perf_counter()
        model = pipeline.reconstruct(
            dataclasses.replace(cap, tilted=tilted), pipeline.Options(resolution=res, textures=False)
        )
        dt = time.perf_counter() - t
        i = evaluate.iou(model.vertices, model.faces, truth["vertices"], truth["faces"])
        c = evaluate.chamfer(model.vertices, model.faces, truth["vertices"], truth["faces"])
        print(f"{res:>4} subpixel IoU {i:.3f} Chamfer {c:.3f} mm {dt:6.2f} s cover {model.coverage.min():.3f}")
    _where_the_iou_goes(cap, tilted, truth)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
        for method in ("naive-linear", "ours-nearest", "ours-linear", "ours-bezier", "hull-linear", "flow-linear"):
            rr = [r for r in rows if r["method"] == method and r["set"] == "all"]
            ax[0].plot([r["views"] for r in rr], [r["psnr_jewel"] for r in rr], "o-", label=method)
            ax[1].plot([r["ms"] for r in rr], [r["psnr_jewel"] for r in rr], "o", label=method)
        ax[0].set_xlabel("captured views")
        ax[0].set_ylabel("held-out PSNR, jewel region (dB)")
        ax[0].legend()
        ax[1].set_xlabel("ms per rendered view")
        ax[1].set_ylabel("PSNR (dB)")
        ax[1].legend()
        ax[2].plot([r[0] for r in hull_rows], [r[2] for r in hull_rows], "o-", label="IoU true mesh")
        ax[2].plot([r[0] for r in hull_rows], [r[5] for r in hull_rows], "^-", label="IoU exact visual hull")
        ax[2].legend(loc="lower left")
        ax2 = ax[2].twinx()
        ax2.plot([r[0] for r in hull_rows], [r[3] for r in hull_rows], "s--r", label="Chamfer mm")
        ax[2].set_xlabel("voxels along longest side")
        ax[2].set_ylabel("IoU")
        ax2.set_ylabel("Chamfer (mm)")
        fig.tight_layout()
        path = os.path.join(
            a.out, "bench_turntable.png" if a.jewel == "crystal_brooch" else f"bench_turntable_{a.jewel}.png"
        )
        fig.savefig(path, dpi=90)
        print(f"\nplot: {path}")
    except ImportError:
        pass
    return 0


def _capture_folder(out: str, jewel: str, size: int, samples: int) -> str:
    # "_n": every shot rendered with its own seed (independent noise, as photographs)
    return os.path.join(out, f"turntable_capture_{jewel}_{size}px_{samples}spp_e20_h{len(HELDOUT)}_n")


def _jewel_file(jewel: str) -> str:
    bundled = os.path.join(os.path.dirname(HERE), "examples", jewel + ".json")
    return bundled if os.path.isfile(bundled) else os.path.join(HERE, "jewels", jewel + ".json")


def _contained(v, f, tv, tf) -> float:
    """The share of the true volume inside the hull (a conservative hull: 1)."""
    from jewel_mirror.turntable.evaluate import _manifold

    a, b = _manifold(v, f, 1), _manifold(tv, tf, 2)
    return float((a ^ b).volume() / b.volume())


def _benchmark_capture(a, jewel: str):
    """The jewel's benchmark capture (2 deg steps over +-90, the held-out views), rendered once
    and cached: (its spec, its folder, the capture loaded)."""
    folder = _capture_folder(a.out, jewel, a.size, a.samples)
    return JEWELS[jewel], folder, _jewel_capture(a, jewel, folder, 2.0)


def measure_jewel(a, jewel: str) -> dict:
    """One jewel: held-out views at every density (naive and ours, linear and Bezier; ours
    without its fallback to the naive blend beside it) and the hull against the truth and the
    exact visual hull at every density (for a capture with a second backdrop: with it and
    without it)."""
    spec, folder, full = _benchmark_capture(a, jewel)
    truth = np.load(os.path.join(folder, "truth.npz"))
    tv, tf = truth["vertices"], truth["faces"]
    views, hulls = [], []
    for every in (1, 2, 4, 8):
        keep = np.arange(0, len(full.angles), every)
        cap = capture.subset(full, keep)
        t = time.perf_counter()
        notes = []
        model = pipeline.reconstruct(cap, pipeline.Options(textures=False), progress=lambda s, m: notes.append(m))
        dt = time.perf_counter() - t
        exact = evaluate.exact_visual_hull(cap.K, cap.camera, cap.angles, cap.size, tv, tf)
        variants = [("ours", model, dt, notes)]
        if cap.second is not None:  # the same capture without its second backdrop
            one = dataclasses.replace(cap, second=None)
            t = time.perf_counter()
            notes1 = []
            m1 = pipeline.reconstruct(one, pipeline.Options(textures=False), progress=lambda s, m: notes1.append(m))
            variants.append(("one backdrop", m1, time.perf_counter() - t, notes1))
        for label, m, secs, nn in variants:
            uncertain = next((n for n in nn if n.startswith("uncertain")), "")
            hulls.append(
                dict(
                    views=len(keep),
                    silhouettes=label if cap.second is not None else "one backdrop",
                    iou_exact=evaluate.iou(m.vertices, m.faces, *exact),
                    iou_truth=evaluate.iou(m.vertices, m.faces, tv, tf),
                    contained=_contained(m.vertices, m.faces, tv, tf),
                    exact_contained=_contained(*exact, tv, tf),
                    cover=float(m.coverage.min()),
                    seconds=secs,
                    uncertain=int(uncertain.split(" in ")[-1].split(" views")[0]) if uncertain else 0,
                )
            )
            print(json.dumps({"jewel": jewel, **hulls[-1]}), flush=True)
        for method in VIEW_METHODS:
            how, mode = method.split("-")
            each = []
            for ang, img, _ in full.heldout:
                t = time.perf_counter()
                if how == "naive":
                    out = blending.naive_view(cap.images, cap.angles, ang, mode)
                else:
                    out = blending.render_view(model, ang, mode, method="select", fallback=how == "ours")
                ms = 1000 * (time.perf_counter() - t)
                hl = evaluate.highlight_mask(img, full.background)
                each.append(dict(angle=ang, psnr=evaluate.psnr(out, img), psnr_hl=evaluate.psnr(out, img, hl), ms=ms))
            views.append(
                dict(
                    views=len(keep),
                    method=method,
                    psnr=float(np.mean([e["psnr"] for e in each])),
                    psnr_each=[e["psnr"] for e in each],
                    psnr_hl_each=[e["psnr_hl"] for e in each],
                    ms=float(np.median([e["ms"] for e in each])),
                )
            )
            print(f"{jewel} {len(keep)} {method} {views[-1]['psnr']:.2f} dB {views[-1]['ms']:.0f} ms", flush=True)
    return dict(
        jewel=jewel, held_out=bool(spec.get("held_out")), description=spec["description"], views=views, hulls=hulls
    )


RUNTIME_METHODS = (
    "naive-linear",
    "naive-bezier",
    "ours-linear",
    "ours-bezier",
    "runtime-linear",
    "runtime-bezier",
    "blender-linear",
    "blender-bezier",
)
"""The renderers' rows (``--runtime``): the runtime mirror's and Blender's node group's frames,
the peers on the same views in the same run."""


def blender_views(folder, angles, modes) -> dict:
    """The reconstruction in ``folder`` drawn by its Blender material (the "JM Image-Based"
    group, Cycles) from the capture camera at ``angles`` in each blend mode of ``modes``, in
    one child process (Blender's own): per mode, (premultiplied linear colour, coverage) per
    view and the median ms a view."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "views.npz")
        code = (
            "import sys,os; from jewel_mirror.turntable.blender import views; "
            f"views.main({str(folder)!r}, {out!r}, {[float(x) for x in angles]!r}, {list(modes)!r}); "
            "sys.stdout.flush(); os._exit(0)"
        )
        subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, timeout=1200)
        d = np.load(out)
        return {m: (list(zip(d[f"colour_{m}"], d[f"alpha_{m}"])), float(d[f"ms_{m}"])) for m in modes}


def measure_runtime(a, jewel: str) -> dict:
    """One jewel's runtime rows: per density the reconstruction exported as the turntable
    command does (jewel.glb by the Blender stage), its held-out views drawn by the runtime
    mirror in headless Chromium from the capture camera (:mod:`jewel_mirror.turntable.mirror_views`)
    and by its Blender material (:func:`blender_views`), composited on the capture's backdrop,
    beside the naive blend and ``render_view`` on the same views; and the runtime at three of
    the density's own capture angles against those captures."""
    from jewel_mirror.turntable import mirror_views

    spec, folder, full = _benchmark_capture(a, jewel)
    second = _second_renders(a, jewel, folder)
    rows, checks = [], []
    angles = [ang for ang, _, _ in full.heldout]
    for every in (1, 2, 4, 8):
        keep = np.arange(0, len(full.angles), every)
        cap = capture.subset(full, keep)
        model = pipeline.reconstruct(cap, pipeline.Options(atlas_size=64))
        out = os.path.join(a.out, f"turntable_runtime_{jewel}_{len(keep)}")
        t = time.perf_counter()
        mirror_views.export(model, out)
        export_s = time.perf_counter() - t
        own = [int(len(keep) * q) for q in (0.25, 0.5, 0.75)]
        frames = {}
        for mode, (views, ms) in blender_views(out, angles, ("linear", "bezier")).items():
            frames["blender-" + mode] = ([mirror_views.over(c, al, full.background) for c, al in views], ms)
        for mode in ("linear", "bezier"):
            mirror_views.set_blend(out, mode)
            views, ms = mirror_views.render(out, angles + [float(cap.angles[k]) for k in own])
            frames["runtime-" + mode] = ([mirror_views.over(c, al, full.background) for c, al in views], ms)
        check = [evaluate.psnr(frames["runtime-bezier"][0][len(angles) + i], cap.images[k]) for i, k in enumerate(own)]
        checks.append(dict(views=len(keep), angles=[float(cap.angles[k]) for k in own], psnr=check))
        print(
            f"{jewel} {len(keep)} runtime at its capture angles: {', '.join(f'{x:.1f}' for x in check)} dB", flush=True
        )
        for method in RUNTIME_METHODS:
            how, mode = method.split("-")
            each, each_second = [], []
            for n, (ang, img, _) in enumerate(full.heldout):
                if how == "naive":
                    img_out = blending.naive_view(cap.images, cap.angles, ang, mode)
                elif how == "ours":
                    img_out = blending.render_view(model, ang, mode, method="select", fallback=True)
                else:
                    img_out = frames[method][0][n]
                each.append(evaluate.psnr(img_out, img))
                each_second.append(evaluate.psnr(img_out, second[ang]))
            rows.append(
                dict(
                    views=len(keep),
                    method=method,
                    psnr=float(np.mean(each)),
                    psnr_each=each,
                    psnr_second=float(np.mean(each_second)),
                    ms=frames[method][1] if method in frames else None,
                    export_s=export_s,
                )
            )
            print(f"{jewel} {len(keep)} {method} {rows[-1]['psnr']:.2f} dB", flush=True)
    return dict(jewel=jewel, held_out=bool(spec.get("held_out")), views=rows, checks=checks)


def render_runtime(results: dict) -> list[str]:
    """The runtime rows' tables (empty without ``--runtime`` results)."""
    rt = results.get("runtime")
    if not rt:
        return []
    lines = [
        "",
        f"The runtime mirror's frames (`{rt['command']}`, {rt['seconds'] / 60:.1f} min, "
        f"{rt['machine']}): the reconstruction exported as `turntable` does, its image-based pass "
        "(projective lookups through the hull from the two capture cameras nearest the view "
        "angle, occlusion by the hull's depth, per-pixel fallback to the raw captures' blend) drawn "
        "by headless Chromium (SwiftShader) from the capture camera at the 18 held-out angles, "
        "composited on the capture's backdrop; the Python reference (`render_view`) and the naive "
        "blend on the same views in the same run. Held-out PSNR (dB, full frame):",
        "",
        "| jewel | views | naive linear | ours linear | runtime linear | runtime vs naive "
        "| naive Bezier | ours Bezier | runtime Bezier | runtime vs naive | worst view vs naive "
        "| runtime ms/frame |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    rows = list(_density_rows(sorted(rt["jewels"], key=lambda r: r["held_out"])))
    for name, v, row in rows:
        nl, ol, rl = row["naive-linear"], row["ours-linear"], row["runtime-linear"]
        nb, ob, rb = row["naive-bezier"], row["ours-bezier"], row["runtime-bezier"]
        worst = min(np.array(rb["psnr_each"]) - np.array(nb["psnr_each"]))
        lines.append(
            f"| {name} | {v} | {nl['psnr']:.2f} | {ol['psnr']:.2f} | {rl['psnr']:.2f} "
            f"| {rl['psnr'] - nl['psnr']:+.2f} | {nb['psnr']:.2f} | {ob['psnr']:.2f} | {rb['psnr']:.2f} "
            f"| {rb['psnr'] - nb['psnr']:+.2f} | {worst:+.2f} | {rb['ms']:.0f} |"
        )
    if all("psnr_second" in m for _, _, r in rows for m in r.values()):
        lines += [
            "",
            "The same frames against a second render of each held-out view with other seeds (its "
            "noise shared with no capture: a blend cannot copy the captures' own noise into it; the "
            "held-out renders above and the captures come from one Blender session). PSNR dB:",
            "",
            "| jewel | views | naive linear | ours linear | runtime linear | runtime vs naive "
            "| naive Bezier | ours Bezier | runtime Bezier | runtime vs naive |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, v, row in rows:
            c = {m: row[m]["psnr_second"] for m in row}
            lines.append("| " + " | ".join([name, str(v), *_versus(c, ("naive", "ours", "runtime"))]) + " |")
    if all("blender-linear" in r for _, _, r in rows):
        lines += [
            "",
            'Blender\'s "JM Image-Based" node group (`nodes/ibr.py`: the same projective lookups, '
            "occlusion by the hull's depth and per-pixel fallback as the runtime's pass, built of "
            "shader nodes), the imported reconstruction rendered by Cycles from the capture camera at "
            "the same 18 held-out angles (one point per pixel at its centre, "
            "`turntable/blender/views.py`), composited on the capture's backdrop. Held-out PSNR "
            "(dB, full frame):",
            "",
            "| jewel | views | naive linear | runtime linear | Blender linear | Blender vs naive "
            "| naive Bezier | runtime Bezier | Blender Bezier | Blender vs naive | Blender vs runtime "
            "| Blender ms/view |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for name, v, row in rows:
            c = {m: row[m]["psnr"] for m in row}
            cells = _versus(c, ("naive", "runtime", "blender"))
            cells += [f"{c['blender-bezier'] - c['runtime-bezier']:+.2f}", f"{row['blender-bezier']['ms']:.0f}"]
            lines.append("| " + " | ".join([name, str(v), *cells]) + " |")
    lines += [
        "",
        "The camera conventions checked: the runtime at three of each density's own capture "
        "angles against those captures (PSNR, dB; the Python reference gives them back exactly).",
        "",
        "| jewel | views | angles | PSNR |",
        "|---|---|---|---|",
    ]
    for r in sorted(rt["jewels"], key=lambda r: r["held_out"]):
        name = r["jewel"] + (" *held out*" if r["held_out"] else "")
        for c in r["checks"]:
            lines.append(
                f"| {name} | {c['views']} | {', '.join(f'{x:g}' for x in c['angles'])} "
                f"| {', '.join(f'{x:.1f}' for x in c['psnr'])} |"
            )
    return lines


def _versus(c: dict, shown) -> list:
    """Table cells, linear then Bezier: the PSNR of each of ``shown`` (methods' names) and the
    last one's against the naive blend."""
    cells = []
    for mode in ("linear", "bezier"):
        cells += [f"{c[f'{m}-{mode}']:.2f}" for m in shown]
        cells.append(f"{c[f'{shown[-1]}-{mode}'] - c[f'naive-{mode}']:+.2f}")
    return cells


def _density_rows(jewels: list):
    """(jewel's name, views, {method: result}) for every jewel and density measured."""
    for r in jewels:
        name = r["jewel"] + (" *held out*" if r["held_out"] else "")
        for v in (91, 46, 23, 12):
            row = {x["method"]: x for x in r["views"] if x["views"] == v}
            if row:
                yield name, v, row


def render_section(results: dict) -> str:
    lines = [
        "## Image-based jewels from turntable captures: held-out views and the visual hull, three jewels",
        "",
        f"Machine: {results['machine']}. Command: `{results['command']}` ({results['seconds'] / 60:.1f} min, "
        "the captures cached). Captures rendered by Cycles (`turntable/blender/render_capture.py`), "
        f"{results['size']} px, {results['samples']} spp denoised, 91 views at 2 deg over +-90 deg; 46, 23 "
        "and 12 views are every 2nd, 4th, 8th of them. Held-out views: 18 at angles no capture has "
        "(odd degrees and quarter steps). The held-out jewel's rows (*held out*) come from a jewel no "
        "choice of the code was tuned on.",
        "",
    ]
    for r in results["jewels"]:
        lines.append(f"- {r['jewel']}{' (held out)' if r['held_out'] else ''}: {r['description']}")
    lines += [
        "",
        "Held-out PSNR (full frame, dB): naive = the two nearest captures blended; ours = "
        "`blending.render_view` (hull warp + flow, flow, raw, per pixel by photo-consistency) "
        "with its fallback to the naive blend where the hull's flow fails its forward-backward check "
        "while the hull predicts the two captures less than 2 px apart; *no fallback* = the same "
        "without it. Goals: ours >= naive - 0.05 dB everywhere, "
        ">= +2 dB at 23 and 12 views.",
        "",
        "| jewel | views | naive linear | ours linear | vs naive | no fallback vs naive | naive Bezier "
        "| ours Bezier | vs naive | worst view vs naive | ms/view ours |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, v, row in _density_rows(results["jewels"]):
        nl, ol, sl = row["naive-linear"], row["ours-linear"], row["select-linear"]
        nb, ob = row["naive-bezier"], row["ours-bezier"]
        worst = min(np.array(ol["psnr_each"]) - np.array(nl["psnr_each"]))
        lines.append(
            f"| {name} | {v} | {nl['psnr']:.2f} | {ol['psnr']:.2f} | {ol['psnr'] - nl['psnr']:+.2f} "
            f"| {sl['psnr'] - nl['psnr']:+.2f} | {nb['psnr']:.2f} | {ob['psnr']:.2f} "
            f"| {ob['psnr'] - nb['psnr']:+.2f} | {worst:+.2f} | {ol['ms']:.0f} |"
        )
    lines += [
        "",
        "Bezier against linear on the highlights (the brightest 10 % of the jewel's pixels), ours, "
        "dB: mean over the held-out views, and the single-view extremes.",
        "",
        "| jewel | views | mean | worst view | best view |",
        "|---|---|---|---|---|",
    ]
    for name, v, row in _density_rows(results["jewels"]):
        d = np.array(row["ours-bezier"]["psnr_hl_each"]) - np.array(row["ours-linear"]["psnr_hl_each"])
        lines.append(f"| {name} | {v} | {d.mean():+.3f} | {d.min():+.3f} | {d.max():+.3f} |")
    lines += [
        "",
        "Visual hull (64 voxels, the pipeline's segmentation, carving and meshing) against the true "
        "mesh and the *exact visual hull* of the true mesh from the same views "
        "(`evaluate.exact_visual_hull`: what no silhouette method can exceed). Goals: the hull "
        "contains >= 99 % of the true volume, IoU with the exact visual hull >= 0.9. *one backdrop*: "
        "the capture's second backdrop ignored (holes through stones filled by their cues); "
        "uncertain = views the log names as uncertain.",
        "",
        "| jewel | views | silhouettes | true volume inside | IoU exact VH | IoU true mesh "
        "| exact VH: true volume inside | silhouette cover | uncertain views | s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results["jewels"]:
        name = r["jewel"] + (" *held out*" if r["held_out"] else "")
        for h in r["hulls"]:
            sils = "two backdrops" if h["silhouettes"] == "ours" else h["silhouettes"]
            lines.append(
                f"| {name} | {h['views']} | {sils} | {100 * h['contained']:.1f} % "
                f"| {h['iou_exact']:.3f} | {h['iou_truth']:.3f} | {100 * h['exact_contained']:.1f} % "
                f"| {100 * h['cover']:.1f} % | {h['uncertain']} | {h['seconds']:.1f} |"
            )
    lines += render_runtime(results)
    lines += [
        "",
        "One jewel in detail (ablations, the tilted rig, the noise floor, voxel resolutions): "
        "`benchmarks/bench_turntable.py --detail [--jewel NAME]`, printed only.",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    if argv is None:
        argv = sys.argv[1:]
    if "--detail" in argv:
        return detail(argv)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jewels", default=",".join(JEWELS))
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--out", default=os.path.join(HERE, "out"))
    p.add_argument("--detail", action="store_true", help="one jewel in detail (--jewel), printed only")
    p.add_argument(
        "--runtime",
        action="store_true",
        help="only the runtime mirror's rows (headless Chromium), added to the saved results",
    )
    a = parse_args(p, argv, SECTION, render_section)
    t = time.perf_counter()
    if a.runtime:
        from readme import load_results, machine

        saved = load_results(SECTION)
        if saved is None:
            p.error("--runtime adds to the saved results: run the benchmark without it first")
        jewels = [measure_runtime(a, j) for j in a.jewels.split(",")]
        command = "benchmarks/bench_turntable.py --runtime" + (
            "" if a.jewels == ",".join(JEWELS) else f" --jewels {a.jewels}"
        )
        # a run of some jewels replaces theirs and keeps the others' (runs in parts add up)
        before = saved.get("runtime") or dict(jewels=[], seconds=0.0)
        names = {r["jewel"] for r in jewels}
        kept = [r for r in before["jewels"] if r["jewel"] not in names]
        jewels = kept + jewels
        order = list(JEWELS)
        jewels.sort(key=lambda r: order.index(r["jewel"]) if r["jewel"] in order else len(order))
        seconds = (before["seconds"] if kept else 0.0) + time.perf_counter() - t
        if {r["jewel"] for r in jewels} == set(JEWELS):
            command = "benchmarks/bench_turntable.py --runtime"
        saved["runtime"] = dict(jewels=jewels, command=command, seconds=seconds, machine=machine())
        print(publish(SECTION, saved, render_section))
        return 0
    jewels = [measure_jewel(a, j) for j in a.jewels.split(",")]
    command = "benchmarks/bench_turntable.py" + ("" if a.jewels == ",".join(JEWELS) else f" --jewels {a.jewels}")
    results = dict(jewels=jewels, size=a.size, samples=a.samples, command=command, seconds=time.perf_counter() - t)
    print(publish(SECTION, results, render_section))
    return 0


if __name__ == "__main__":
    sys.exit(main())
