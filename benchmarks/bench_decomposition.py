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
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `jewel_mirror` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from jewel_mirror.domain.decomposition import SceneOptions, decompose, pave_band_scene  # noqa: E402
from jewel_mirror.domain.passgraph import build_passgraph, to_json  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from readme import parse_args, publish  # noqa: E402

SECTION = "bench_decomposition"
"""Its section of benchmarks/README.md and its results, benchmarks/out/bench_decomposition.json."""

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
    return {
        "n": n,
        "decompose": best[0] * 1e3,
        "graph": best[1] * 1e3,
        "json": best[2] * 1e3,
        "pairs": dec.stats["candidate_pairs"],
        "behind": dec.stats["behind_relations"],
        "units": len(dec.units),
        "passes": len(graph.passes),
        "bytes": len(text),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--plot",
        default=str(Path(__file__).parent / "out" / "bench_decomposition.png"),
        help="write a PNG plot here ('' for none)",
    )
    args = parse_args(ap, argv, SECTION, render_section)
    results = {}
    for name, (options, instances) in CONFIGS.items():
        decompose(pave_band_scene(20, options))  # warm-up
        results[name] = [run(n, options, args.repeat if n < 10000 else 1, instances) for n in args.sizes]
    print(publish(SECTION, {"configs": results, "args": {"sizes": args.sizes, "repeat": args.repeat}}, render_section))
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


def render_section(results: dict) -> str:
    """The README section of saved results (``readme.publish``)."""
    args = results["args"]
    lines = [
        "## Decomposition and pass graph",
        "",
        f"`.venv/bin/python benchmarks/bench_decomposition.py` on {results['machine']}; a pave band of n "
        f"parts (`pave_band_scene`), best of {args['repeat']} runs (one at 10000 parts). total = "
        "decomposition + pass-graph build (JSON apart), ms; growth = exponent between consecutive "
        "sizes (2 would be all-pairs); pairs = pairs given to the per-direction test after the "
        "broad phase. Plot: `benchmarks/out/bench_decomposition.png`.",
    ]
    configs = results["configs"]
    for name in sorted(configs, key=lambda n: (list(CONFIGS).index(n) if n in CONFIGS else len(CONFIGS), n)):
        rows = configs[name]
        lines += [
            "",
            f"**{name}**",
            "",
            "| parts | decompose ms | graph ms | json ms | total ms | ms/part | growth | pairs | "
            "behind | units | passes | json kB |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        prev = None
        for r in rows:
            total = r["decompose"] + r["graph"]
            growth = "" if prev is None else f"{math.log(total / prev[1]) / math.log(r['n'] / prev[0]):.2f}"
            lines.append(
                f"| {r['n']} | {r['decompose']:.1f} | {r['graph']:.1f} | {r['json']:.1f} | {total:.1f} | "
                f"{total / r['n']:.3f} | {growth} | {r['pairs']} | {r['behind']} | {r['units']} | "
                f"{r['passes']} | {r['bytes'] / 1e3:.1f} |"
            )
            prev = (r["n"], total)
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
