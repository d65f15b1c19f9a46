# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: export of the solitaire, a ~100-stone ring and a ~1000-stone band.

Per jewel (best of ``--repeat``, the two measurements alternated in the same process):

* ``bare``: Blender's glTF exporter on the jewel's objects as they are (their materials carry
  their glTF form, :mod:`jewel_mirror.nodes.materials`), nothing of ours (no variants, no
  hooks, our add-on not even visible to the exporter);
* ``full``: :func:`jewel_mirror.export.gltf.export_jewel` without the product report:
  decomposition + pass graph (JSON; the XML is opt-in and not written) + the glTF forms checked +
  variants + hooks + the same exporter + atomic writes. ``ratio = full / bare`` (goal < 1.3);
  ``w/o replace``: the same without the atomic writes (the pass graph written and every output
  moved into place), shown apart;
* ``report``: the product report (metal weight by mesh union), reported apart: it is not part
  of the glTF export's overhead.

Prints the per-jewel table and writes it as its section of ``benchmarks/README.md``
(``benchmarks/out/bench_export.json``; ``--report-only`` writes the section again from it).
Batches of jewels (the Dask workers, their start, throughput and scheduling overhead) are
measured by ``benchmarks/bench_batch.py``.

    .venv/bin/python benchmarks/bench_export.py [--repeat 5] [--report-only]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from readme import parse_args, publish  # noqa: E402

SECTION = "bench_export"
"""Its section of benchmarks/README.md and its results, benchmarks/out/bench_export.json."""

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def configs() -> dict[str, dict]:
    solitaire = json.loads((EXAMPLES / "solitaire_ring.json").read_text())
    pave = json.loads((EXAMPLES / "pave_band.json").read_text())
    ring100 = copy.deepcopy(pave)
    ring100["name"] = "pave_ring_100"
    ring100["parts"][1]["params"].update(rows=3, start_angle=-112, end_angle=112)
    band1000 = copy.deepcopy(pave)
    band1000["name"] = "pave_band_1000"
    band1000["parts"][0]["params"]["width"] = 10.0
    band1000["parts"][1]["stone"]["width"] = 0.65
    band1000["parts"][1]["params"].update(rows=11, start_angle=-180, end_angle=180, gap=0.05)
    return {"solitaire": solitaire, "ring_100": ring100, "band_1000": band1000}


def bench_jewels(repeat: int) -> list[dict]:
    from jewel_mirror import session
    from jewel_mirror.domain import config

    bpy = session.blender_session()
    from jewel_mirror.addon import scene
    from jewel_mirror.export import gltf

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for label, data in configs().items():
            bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
            scene.clear_caches()
            cfg = config.parse(data)
            root = scene.create_jewel(cfg)
            objects = gltf.jewel_objects(root)
            stones = sum(
                1
                for o in objects
                if o.type == "MESH" and o.active_material and o.active_material.jewel_material.kind == "gem"
            )
            bare, full, decomp, gltf_s, unsafe = [], [], [], [], []
            gltf.export_jewel(root, tmp, report=False)  # warm-up (imports, caches)
            for _ in range(repeat):
                t0 = time.perf_counter()
                gltf.export_objects(objects, tmp / f"{label}.bare.glb", bare=True)
                bare.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                result = gltf.export_jewel(root, tmp, report=False)
                full.append(time.perf_counter() - t0)
                decomp.append(result.seconds["decompose_passgraph"])
                gltf_s.append(result.seconds["gltf"])
                unsafe.append(full[-1] - result.seconds["write"])
            t0 = time.perf_counter()
            from jewel_mirror.domain import report, weights

            built = scene.built_jewel(root)
            report.product_report(built, weights.jewel_weights(built))
            rep = time.perf_counter() - t0
            rows.append(
                {
                    "jewel": label,
                    "stones": stones,
                    "nodes": len(objects),
                    "passes": len(result.graph.passes),
                    "bare_s": min(bare),
                    "full_s": min(full),
                    "decomp_s": min(decomp),
                    "gltf_s": min(gltf_s),
                    "ratio": min(full) / min(bare),
                    "ratio_unsafe": min(unsafe) / min(bare),
                    "report_s": rep,
                }
            )
    return rows


GOAL = 1.3
"""Goal on ``ratio``: the full export at most this many times Blender's exporter alone."""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = parse_args(ap, argv, SECTION, render_section)
    # Blender and its exporter print on file descriptor 1: keep it on stderr while exporting
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        rows = bench_jewels(args.repeat)
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
    print(publish(SECTION, {"rows": rows, "repeat": args.repeat}, render_section))
    return 0


def render_section(results: dict) -> str:
    """The README section of saved results (``readme.publish``)."""
    lines = [
        "## Export: the product's export against Blender's exporter alone",
        "",
        f"`.venv/bin/python benchmarks/bench_export.py` on {results['machine']}. Seconds, best of "
        f"{results['repeat']} runs of each, the two exports alternated in one process: *bare* Blender's glTF "
        "exporter alone on the jewel's objects; *full* the product's export without the product report "
        "(decomposition and pass graph, glTF forms checked, variants, the exporter with its hooks, atomic "
        f"writes). Goal: *ratio* = full / bare under {GOAL}.",
        "",
        "| jewel | stones | nodes | passes | bare s | full s | decomp s | gltf+hooks s | ratio | "
        "w/o replace | report s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in results["rows"]:
        lines.append(
            f"| {r['jewel']} | {r['stones']} | {r['nodes']} | {r['passes']} | {r['bare_s']:.3f} | "
            f"{r['full_s']:.3f} | {r['decomp_s']:.3f} | {r['gltf_s']:.3f} | {r['ratio']:.2f} | "
            f"{r['ratio_unsafe']:.2f} | {r['report_s']:.3f} |"
        )
    met = all(r["ratio"] < GOAL for r in results["rows"])
    lines += [
        "",
        f"Goal ratio < {GOAL}: {'met' if met else 'not met'} for "
        f"{'every jewel' if met else ', '.join(r['jewel'] for r in results['rows'] if r['ratio'] >= GOAL)}.",
        "",
        "*decomp*: the domain rebuilt from the Blender properties, the decomposition and the pass graph "
        "(JSON; the XML is opt-in and not written). *gltf+hooks*: node ids, glTF forms checked, variants, "
        "the exporter with our hooks. The rest of *full* is the atomic writes; *w/o replace* is the ratio "
        "without moving the outputs into place (ext4 writes a replaced file's data out then: the price of "
        "atomic outputs, not of the decomposition, the pass graph or the hooks; shown apart, the goal is on "
        "*ratio*). *report*: the product report (metal weight by mesh union), not part of the glTF export. "
        "Batches of jewels are measured by `benchmarks/bench_batch.py` (its own section).",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    from jewel_mirror.session import exit_process

    exit_process(main())  # bpy's exit handlers can hang after an export (see session.exit_process)
