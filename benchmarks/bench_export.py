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

Then two 20-jewel batches through the command line, ``--workers 1`` against ``--workers 2``, wall
clock including Blender's start (goal: parallel <= 60 % of serial): copies of the five examples
under distinct names (small jobs: each worker's fixed start weighs most), and copies of the
100-stone ring (the jobs outweigh the start).

    .venv/bin/python benchmarks/bench_export.py [--repeat 5] [--batch 20] [--no-batch]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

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
            stones = sum(1 for o in objects if o.type == "MESH"
                         and o.active_material and o.active_material.jewel_material.kind == "gem")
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
            rows.append({"jewel": label, "stones": stones, "nodes": len(objects),
                         "passes": len(result.graph.passes), "bare_s": min(bare),
                         "full_s": min(full), "decomp_s": min(decomp), "gltf_s": min(gltf_s),
                         "ratio": min(full) / min(bare), "ratio_unsafe": min(unsafe) / min(bare),
                         "report_s": rep})
    return rows


BATCHES = {"examples": ["crystal_brooch", "solitaire_ring", "pave_band", "halo_pendant",
                         "stud_earrings"],
           "rings": ["ring_100"]}
"""Batch name -> the jewels copied into it, in turn: example files, or :func:`configs` labels."""


def bench_batch(n: int, kind: str = "examples") -> dict:
    names = BATCHES[kind]
    made = configs()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = []
        for i in range(n):
            name = names[i % len(names)]
            data = copy.deepcopy(made[name]) if name in made else \
                json.loads((EXAMPLES / f"{name}.json").read_text())
            data["name"] = f"{data['name']}_{i:02d}"
            path = tmp / f"{data['name']}.json"
            path.write_text(json.dumps(data))
            files.append(str(path))
        times, cpu = {}, {}
        for jobs in (1, 2):
            out = tmp / f"out{jobs}"
            before = os.times()
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "jewel_mirror", "export", *files,
                                   "--out", str(out), "--workers", str(jobs), "--quiet"],
                                  cwd=ROOT, capture_output=True, text=True, stdin=subprocess.DEVNULL)
            times[jobs] = time.perf_counter() - t0
            after = os.times()
            cpu[jobs] = (after.children_user - before.children_user
                         + after.children_system - before.children_system)
            if proc.returncode != 0:
                raise SystemExit(f"batch --workers {jobs} failed: {proc.stderr[-2000:]}")
    return {"kind": kind, "jewels": n, "serial_s": times[1], "parallel_s": times[2],
            "fraction": times[2] / times[1], "serial_cpu_s": cpu[1], "parallel_cpu_s": cpu[2]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--batch", type=int, default=20)
    ap.add_argument("--no-batch", action="store_true")
    args = ap.parse_args(argv)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.2f}, Python {platform.python_version()}")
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
    print(f"{'jewel':<11} {'stones':>6} {'nodes':>6} {'passes':>6} {'bare s':>8} {'full s':>8} "
          f"{'decomp s':>9} {'gltf+hooks s':>12} {'ratio':>6} {'w/o replace':>11} {'report s':>9}")
    for r in rows:
        print(f"{r['jewel']:<11} {r['stones']:>6} {r['nodes']:>6} {r['passes']:>6} "
              f"{r['bare_s']:>8.3f} {r['full_s']:>8.3f} {r['decomp_s']:>9.3f} {r['gltf_s']:>12.3f} "
              f"{r['ratio']:>6.2f} {r['ratio_unsafe']:>11.2f} {r['report_s']:>9.3f}")
    print("decomp = domain rebuild from the Blender properties + decomposition + pass graph "
          "(JSON); gltf+hooks = node ids, glTF forms checked, variants, the exporter with our hooks (bare: the "
          "exporter alone); the rest of full is the atomic writes (no XML: opt-in); w/o replace = "
          "the ratio without the writes' moving into place (ext4 writes a replaced file's data out "
          "then: the price of atomic outputs, not of decomposition, pass graph or hooks; shown "
          "apart, the goal is on ratio)")
    for kind in () if args.no_batch else BATCHES:
        b = bench_batch(args.batch, kind)
        print(f"batch of {b['jewels']} ({', '.join(BATCHES[kind])}): serial (--workers 1) "
              f"{b['serial_s']:.2f} s, "
              f"2 workers {b['parallel_s']:.2f} s = {100 * b['fraction']:.0f} % of serial "
              f"(CPU time of the processes: {b['serial_cpu_s']:.2f} s serial, "
              f"{b['parallel_cpu_s']:.2f} s with 2 workers; a machine with another busy process "
              "cannot give the 2 workers 2 cores: compare with the load above)")
    print(f"# load after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    code = main()
    # bpy's exit handlers can hang after an export (see session.exit_process): leave without them
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
