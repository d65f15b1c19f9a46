# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark of the image-based jewel: held-out view error against capture density, blend mode
and run time; visual hull IoU / Chamfer against voxel resolution and reconstruction time.

    .venv/bin/python benchmarks/bench_turntable.py [--jewel crystal_brooch] [--size 128]
        [--samples 64] [--out benchmarks/out]

A Cycles capture of a bundled jewel (:mod:`jewel_mirror.turntable.render_capture`: 91 views,
2 degrees, +-90, camera raised 20 degrees, denoised, in a child process) plus held-out views at
odd degrees; captures of 46, 23 and 12 views are every 2nd/4th/8th view of it. For each
density it renders the held-out views with the naive peer (the two nearest images blended, no
geometry) and with ours (:func:`jewel_mirror.turntable.blending.render_view`: hull warp +
residual flow, flow only, none, selected per pixel by photo-consistency), each with the three
blend modes (nearest, linear, Bezier), on the same views and the same masks, printing PSNR
(full frame, jewel region = pixels differing from the background, the highlights = the
brightest 10% of jewel pixels), SSIM and ms per view; ablations (hull warp alone, hull + flow,
flow alone) in linear mode. Then hull IoU and Chamfer (mm) to the true mesh for several
resolutions with reconstruction times, and IoU to the *exact visual hull of the true mesh*
from the same views (silhouettes rasterised from truth.npz at 4x the pixels, carved at 160,
:func:`jewel_mirror.turntable.evaluate.exact_visual_hull`):
what no silhouette method can exceed. Plot: OUT/bench_turntable.png. The capture is cached
in OUT/turntable_capture_* (rebuilt if absent).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))

from jewel_mirror.turntable import blending, capture, evaluate, pipeline  # noqa: E402

HELDOUT = [-83.0, -61.0, -37.0, -13.0, 3.0, 21.0, 45.0, 67.0, 85.0]
METHODS = ("naive-nearest", "naive-linear", "naive-bezier", "ours-nearest", "ours-linear", "ours-bezier",
           "warp-linear", "hull-linear", "flow-linear")


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--jewel", default="crystal_brooch")
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--out", default=os.path.join(HERE, "out"))
    p.add_argument("--resolutions", default="32,48,64,96,128")
    a = p.parse_args(argv)
    folder = os.path.join(a.out, f"turntable_capture_{a.jewel}_{a.size}px_{a.samples}spp_e20")
    root = os.path.dirname(HERE)
    if not os.path.isfile(os.path.join(folder, "manifest.json")):
        t = time.perf_counter()
        code = ("import sys,os; from jewel_mirror.turntable import render_capture as r; "
                f"r.render({os.path.join(root, 'examples', a.jewel + '.json')!r}, {folder!r}, 2.0, 90.0, "
                f"{a.size}, {a.samples}, heldout={HELDOUT!r}, progress=lambda m: None); "
                "sys.stdout.flush(); os._exit(0)")
        subprocess.run([sys.executable, "-c", code], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        print(f"rendered {folder} in {time.perf_counter() - t:.1f} s")
    full = capture.load(folder)
    truth = np.load(os.path.join(folder, "truth.npz"))
    rows = []
    print(f"\nheld-out views {HELDOUT} deg, {a.jewel}, {a.size} px")
    print(f"{'views':>5} {'method':>14} {'PSNR':>6} {'PSNRjw':>6} {'PSNRhl':>6} {'SSIM':>6} {'ms/view':>8} "
          f"{'vs naive':>8}")
    for every in (1, 2, 4, 8):
        keep = np.arange(0, len(full.angles), every)
        cap = capture.subset(full, keep)
        model = pipeline.reconstruct(cap, pipeline.Options(textures=False))
        for method in METHODS:
            ps, pj, ph, ss, ms = [], [], [], [], []
            for ang, img, _ in full.heldout:
                t = time.perf_counter()
                how, mode = method.split("-")
                if how == "naive":
                    out = blending.naive_view(cap.images, cap.angles, ang, mode)
                else:
                    out = blending.render_view(model, ang, mode, method="select" if how == "ours" else how)
                ms.append(1000 * (time.perf_counter() - t))
                jw = np.abs(img.astype(float) - full.background).max(axis=2) > 20
                hl = evaluate.highlight_mask(img, full.background)
                ps.append(evaluate.psnr(out, img))
                pj.append(evaluate.psnr(out, img, jw))
                ph.append(evaluate.psnr(out, img, hl))
                ss.append(evaluate.ssim(out, img))
            r = dict(views=len(keep), method=method, psnr=np.mean(ps), psnr_jewel=np.mean(pj),
                     psnr_hl=np.mean(ph), ssim=np.mean(ss), ms=np.median(ms), psnr_hl_each=ph)
            rows.append(r)
            ref = next((q for q in rows if q["views"] == r["views"] and q["method"] == "naive-" + mode), r)
            print(f"{r['views']:>5} {method:>14} {r['psnr']:6.2f} {r['psnr_jewel']:6.2f} {r['psnr_hl']:6.2f} "
                  f"{r['ssim']:6.3f} {r['ms']:8.1f} {r['psnr'] - ref['psnr']:+8.2f}")
    print("\nBezier vs linear on highlights (dB per held-out view, + = Bezier better):")
    for v in (91, 46, 23, 12):
        for how in ("ours", "naive"):
            lin = next(r for r in rows if r["views"] == v and r["method"] == how + "-linear")["psnr_hl_each"]
            bez = next(r for r in rows if r["views"] == v and r["method"] == how + "-bezier")["psnr_hl_each"]
            d = np.array(bez) - np.array(lin)
            print(f"  {v:>3} views {how:>5}: mean {d.mean():+.3f}, min {d.min():+.3f}: "
                  + " ".join(f"{x:+.2f}" for x in d))
    cap = capture.subset(full, np.arange(0, len(full.angles), 2))
    exact = evaluate.exact_visual_hull(cap.K, cap.camera, cap.angles, cap.size, truth["vertices"],
                                       truth["faces"])
    print(f"\nexact visual hull of the true mesh (46 views): IoU with the true mesh "
          f"{evaluate.iou(exact[0], exact[1], truth['vertices'], truth['faces']):.3f} (the bound)")
    print("visual hull vs the true mesh (46 views)")
    print(f"{'res':>4} {'carving':>9} {'voxel mm':>8} {'IoU':>6} {'IoU exVH':>8} {'Chamfer mm':>10} {'time s':>7} "
          f"{'cover':>6}")
    hull_rows = []
    for carving, resolutions in (("subpixel", [int(x) for x in a.resolutions.split(",")]),
                                 ("footprint", [64, 128]), ("centre", [64, 128])):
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
            print(f"{res:>4} {carving:>9} {h:8.3f} {i:6.3f} {ix:8.3f} {c:10.3f} {dt:7.2f} {model.coverage.min():6.3f}"
                  + ("  (not covering)" if carving == "centre" else ""))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
        for method in ("naive-linear", "ours-nearest", "ours-linear", "ours-bezier", "hull-linear", "flow-linear"):
            rr = [r for r in rows if r["method"] == method]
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
        path = os.path.join(a.out, "bench_turntable.png")
        fig.savefig(path, dpi=90)
        print(f"\nplot: {path}")
    except ImportError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
