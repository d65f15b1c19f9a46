# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: decomposition + pass-graph build (+ JSON) for 10 / 100 / 1000 / 10000 parts.

The scene is a pave band (:func:`jewel_mirror.domain.decomposition.pave_band_scene`): one metal
band and ``n - 1`` round stones around it, over the default range of views (yaw +-45 deg, pitch
+-10 deg). Prints, per configuration, the time of each stage (best of ``--repeat`` runs), the
time per part, the work sizes (candidate pairs, behind relations) and the growth exponent
``log(t2 / t1) / log(n2 / n1)`` between consecutive sizes (2 would be all-pairs).

    .venv/bin/python benchmarks/bench_decomposition.py [--sizes 10 100 1000 10000]
        [--repeat 3] [--plot benchmarks/out/bench_decomposition.png]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `jewel_mirror` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from jewel_mirror.domain.decomposition import SceneOptions, decompose, pave_band_scene  # noqa: E402
from jewel_mirror.domain.passgraph import build_passgraph, to_json  # noqa: E402

CONFIGS = {
    "merge": (SceneOptions(), True),
    "merge, instances not declared": (SceneOptions(), False),
    "impostor+batch": (SceneOptions(cycle_rule="impostor", batch=True), True),
}
"""name -> (options, whether the stones are declared identical instances (``Part.instance_of``,
what ``scene_from_built`` does for a pave): with the merge rule, a pave whose neighbours already
see each other in one cycle is not searched further)."""


def run(n: int, options: SceneOptions, repeat: int, instances: bool = True) -> dict:
    scene = pave_band_scene(n, options)
    if not instances:
        for part in scene.parts:
            part.instance_of = None
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        dec = decompose(scene)
        t1 = time.perf_counter()
        graph = build_passgraph(dec)
        t2 = time.perf_counter()
        text = to_json(graph)
        t3 = time.perf_counter()
        sample = (t1 - t0, t2 - t1, t3 - t2)
        best = sample if best is None or sum(sample) < sum(best) else best
    return {"n": n, "decompose": best[0] * 1e3, "graph": best[1] * 1e3, "json": best[2] * 1e3,
            "pairs": dec.stats["candidate_pairs"], "behind": dec.stats["behind_relations"],
            "units": len(dec.units), "passes": len(graph.passes), "bytes": len(text)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--plot", default=str(Path(__file__).parent / "out" / "bench_decomposition.png"),
                    help="write a PNG plot here ('' for none)")
    args = ap.parse_args(argv)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}")
    results = {}
    for name, (options, instances) in CONFIGS.items():
        decompose(pave_band_scene(20, options))  # warm-up
        rows = [run(n, options, args.repeat if n < 10000 else 1, instances) for n in args.sizes]
        results[name] = rows
        print(f"\n## cycle rule / batching: {name}")
        print(f"{'parts':>6} {'decomp ms':>10} {'graph ms':>9} {'json ms':>8} {'total ms':>9} "
              f"{'ms/part':>8} {'growth':>6} {'pairs':>8} {'us/pair':>7} {'behind':>8} {'units':>6} "
              f"{'passes':>6} {'json kB':>8}")
        prev = None
        for r in rows:
            total = r["decompose"] + r["graph"]
            growth = "" if prev is None else \
                f"{math.log(total / prev[1]) / math.log(r['n'] / prev[0]):.2f}"
            print(f"{r['n']:>6} {r['decompose']:>10.1f} {r['graph']:>9.1f} {r['json']:>8.1f} "
                  f"{total:>9.1f} {total / r['n']:>8.3f} {growth:>6} {r['pairs']:>8} "
                  f"{1e3 * r['decompose'] / max(r['pairs'], 1):>7.2f} "
                  f"{r['behind']:>8} {r['units']:>6} {r['passes']:>6} {r['bytes'] / 1e3:>8.1f}")
            prev = (r["n"], total)
    print("\ntotal = decomposition + pass-graph build (JSON shown apart); growth = exponent "
          "between consecutive sizes; pairs = pairs given to the per-direction test after the "
          "continuous broad phase (without the instance shortcut it grows with the band's width "
          "until every stone sees the far side: ~80 per stone)")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for name, rows in results.items():
            ns = [r["n"] for r in rows]
            ax.loglog(ns, [r["decompose"] + r["graph"] for r in rows], "o-", label=name)
        ns = [r["n"] for r in next(iter(results.values()))]
        first = next(iter(results.values()))[0]
        base = first["decompose"] + first["graph"]
        ax.loglog(ns, [base * n / ns[0] for n in ns], "k:", label="linear")
        ax.loglog(ns, [base * (n / ns[0]) ** 2 for n in ns], "k--", label="quadratic")
        ax.set_xlabel("parts")
        ax.set_ylabel("decomposition + pass graph (ms)")
        ax.set_ylim(bottom=0.5)
        ax.legend()
        ax.grid(True, which="both", alpha=0.3)
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot: {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
