# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: catalogue-scale batch export on Dask (an embedded cluster of warm Blender workers).

A sweep of the examples (:func:`sweeps`: metals, gems, cuts, stone sizes and ring sizes of six
jewels; 236 products in 38 files, ``--quick`` 22 products in 7 files) is exported with 1 and
2 worker processes, each a fresh embedded ``LocalCluster``:

* ``start s``: the cluster and its workers up, every worker's ``bpy`` loaded (what a worker
  pays once: ``bpy s``, its own share of it);
* ``batch s``: the sweep on the warm workers, from the first job submitted to the last output
  written; ``products/min`` and ``files/min`` over it (and over start + batch);
* ``busy``: the fraction of the workers' wall time spent inside export jobs (the sum of the
  jobs' own seconds over workers x batch s; goal >= 90 %);
* ``starts``: Blender starts per worker over the batch (1: the start paid once) and the jobs
  each worker ran;
* ``overhead ms/task``: 400 no-op tasks through the same cluster, workers x wall / tasks: what
  the scheduler costs a worker per task (goal <= 5 ms); the median gap a worker waits
  between two of them (Dask's task stream); and the CPU time per task of the scheduler with
  the command, and of the workers (what other work on the machine does not change).

    .venv/bin/python benchmarks/bench_batch.py [--quick] [--workers 1 2] [--report-only]

Its plot: ``benchmarks/out/bench_batch.png``.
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

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from readme import load_results, publish, report_only  # noqa: E402

SECTION = "bench_batch"
ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NOOP_TASKS = 400


def sweeps(quick: bool) -> dict[str, list]:
    """Example -> its sweep axes."""
    metals3 = ["gold_18k_yellow", "gold_18k_rose", "platinum_950"]
    if quick:
        return {
            "solitaire_ring": [
                {"axis": "metal", "values": metals3[:2]},
                {"axis": "gem", "part": "centre", "values": ["diamond", "ruby"]},
                {"axis": "ring_size", "part": "band", "values": [6, 7]},
            ],
            "signet_ring": [
                {"axis": "metal", "values": metals3},
                {"axis": "ring_size", "part": "band", "values": [8, 9, 10, 11]},
            ],
            "crystal_brooch": [{"axis": "gem", "part": "crystal", "values": ["topaz", "citrine"]}],
        }
    return {
        "solitaire_ring": [
            {"axis": "metal", "values": metals3 + ["gold_18k_white"]},
            {"axis": "gem", "part": "centre", "values": ["diamond", "ruby", "sapphire"]},
            {"axis": "size", "part": "centre", "values": [0.5, 1.0]},
            {"axis": "ring_size", "part": "band", "values": [5, 6, 7, 8, 9, 10]},
        ],
        "signet_ring": [
            {"axis": "metal", "values": metals3 + ["silver_925"]},
            {"axis": "ring_size", "part": "band", "values": [7, 8, 9, 10, 11, 12, 13, 14]},
        ],
        "pave_band": [
            {"axis": "metal", "values": ["platinum_950", "gold_18k_white"]},
            {"axis": "ring_size", "part": "band", "values": ["L", "N", "P"]},
        ],
        "halo_pendant": [
            {"axis": "metal", "values": ["gold_18k_white", "platinum_950"]},
            {"axis": "gem", "part": "centre", "values": ["sapphire", "ruby", "emerald"]},
            {"axis": "cut", "part": "centre", "values": ["round", "oval", "cushion"]},
        ],
        "stud_earrings": [
            {"axis": "metal", "values": ["gold_14k_white", "gold_14k_yellow"]},
            {"axis": "size", "part": "left_stone", "values": [0.25, 0.5, 0.75]},
            {"axis": "size", "part": "right_stone", "values": [0.25, 0.5, 0.75]},
        ],
        "crystal_brooch": [
            {"axis": "metal", "values": ["silver_925", "gold_18k_yellow"]},
            {"axis": "gem", "part": "crystal", "values": ["topaz", "citrine", "amethyst"]},
            {"axis": "size", "part": "crystal", "values": [14.0, 16.0, 18.0]},
        ],
    }


def _files(tmp: Path, quick: bool) -> list[str]:
    paths = []
    for example, axes in sweeps(quick).items():
        data = json.loads((EXAMPLES / f"{example}.json").read_text())
        data.pop("$schema", None)
        data["sweep"] = copy.deepcopy(axes)
        path = tmp / f"{example}.json"
        path.write_text(json.dumps(data))
        paths.append(str(path))
    return paths


def _noop(x):
    return x


def _median_gap(records) -> float:
    """The median idle time of a worker between the end of one task and the start of its next
    (Dask's task stream: the scheduler's and the transfers' share, seen by the worker)."""
    import statistics

    by_worker: dict[str, list] = {}
    for r in records:
        for s in r["startstops"]:
            if s["action"] == "compute":
                by_worker.setdefault(r["worker"], []).append((s["start"], s["stop"]))
    gaps = [b[0] - a[1] for spans in by_worker.values() for a, b in zip(sorted(spans), sorted(spans)[1:])]
    return statistics.median(gaps) if gaps else float("nan")


def bench(workers: int, files: list[str], tmp: Path) -> dict:
    from jewel_mirror.export import batch

    t0 = time.perf_counter()
    with batch.cluster(workers) as c:
        start = time.perf_counter() - t0
        before = c.client.run(batch.worker_state)
        t1 = time.perf_counter()
        outcomes = batch.export_all(files, tmp / f"out{workers}", workers=workers, on=c)
        span = time.perf_counter() - t1
        after = c.client.run(batch.worker_state)
        bad = [o for o in outcomes if not o.ok]
        if bad:
            raise SystemExit(f"{len(bad)} jobs failed: {bad[0].error}")
        futures = c.client.map(_noop, range(NOOP_TASKS), pure=False)  # the scheduler warmed
        c.client.gather(futures)
        from distributed import get_task_stream

        with get_task_stream(client=c.client) as stream:
            cpu_workers = sum(c.client.run(time.process_time).values())
            t2, cpu_here = time.perf_counter(), time.process_time()
            futures = c.client.map(_noop, range(NOOP_TASKS, 2 * NOOP_TASKS), pure=False)
            c.client.gather(futures)
            noop, cpu_here = time.perf_counter() - t2, time.process_time() - cpu_here
            cpu_workers = sum(c.client.run(time.process_time).values()) - cpu_workers
        gap = _median_gap(stream.data)
    busy = sum(o.seconds for o in outcomes)
    written = sum(p.stat().st_size for p in (tmp / f"out{workers}").iterdir())
    products = sum(o.products for o in outcomes)
    pids_kept = {a: s["pid"] for a, s in before.items()} == {a: s["pid"] for a, s in after.items()}
    return {
        "workers": workers,
        "files": len(outcomes),
        "products": products,
        "start_s": start,
        "bpy_s": max(s["seconds"] for s in before.values()),
        "batch_s": span,
        "products_per_min": 60 * products / span,
        "files_per_min": 60 * len(outcomes) / span,
        "products_per_min_with_start": 60 * products / (span + start),
        "busy": busy / (workers * span),
        "job_s_mean": busy / len(outcomes),
        "starts_per_worker": 1 if pids_kept else 2,
        "jobs_per_worker": sorted(s.get("jobs", 0) for s in after.values()),
        "overhead_ms": 1000 * workers * noop / NOOP_TASKS,
        "gap_ms": 1000 * gap,
        "cpu_scheduler_ms": 1000 * cpu_here / NOOP_TASKS,
        "cpu_worker_ms": 1000 * cpu_workers / NOOP_TASKS,
        "mb_per_file": written / len(outcomes) / 1e6,
    }


PLOT = Path(__file__).resolve().parent / "out" / "bench_batch.png"


def plot(results: dict, path: Path = PLOT) -> None:
    """Products per minute (warm, and with the start) and the busy fraction, by workers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = results["rows"]
    x = [r["workers"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2))
    a.bar([v - 0.18 for v in x], [r["products_per_min"] for r in rows], 0.36, label="warm workers")
    a.bar([v + 0.18 for v in x], [r["products_per_min_with_start"] for r in rows], 0.36, label="start included")
    a.set(xlabel="workers", ylabel="products per minute", xticks=x)
    a.legend(fontsize=8)
    b.bar(x, [100 * r["busy"] for r in rows], 0.5, color="tab:green")
    b.axhline(90, color="k", ls="--", lw=1, label="goal 90 %")
    b.set(xlabel="workers", ylabel="busy in export jobs, %", xticks=x, ylim=(0, 100))
    b.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{rows[0]['products']} products in {rows[0]['files']} files", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render_section(results: dict) -> str:
    rows = results["rows"]
    lines = [
        "## Batch export on Dask: products per minute, the warm workers' busy time, the scheduler's cost",
        "",
        f"Machine: {results['machine']}; load before the run {results['load']:.2f}. Command: "
        f"`{results['command']}`. A sweep of the examples (metals, gems, cuts, stone and ring sizes): "
        f"{rows[0]['products']} products in {rows[0]['files']} files (the products that differ only in "
        "materials are variants of one file). Each row: a fresh embedded cluster of that many worker "
        "processes, one thread each.",
        "",
        "| workers | start s | bpy s per worker | batch s | products/min | files/min | products/min with start "
        "| busy (goal >= 90 %) | mean job s | Blender starts per worker | jobs per worker "
        "| scheduler ms/task (goal <= 5) | worker's gap between tasks ms "
        "| CPU ms/task: scheduler + client, workers | MB written per file |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['workers']} | {r['start_s']:.2f} | {r['bpy_s']:.2f} | {r['batch_s']:.1f} "
            f"| {r['products_per_min']:.0f} | {r['files_per_min']:.1f} "
            f"| {r['products_per_min_with_start']:.0f} | {100 * r['busy']:.1f} % | {r['job_s_mean']:.2f} "
            f"| {r['starts_per_worker']} | {', '.join(map(str, r['jobs_per_worker']))} "
            f"| {r['overhead_ms']:.2f} | {r['gap_ms']:.2f} "
            f"| {r['cpu_scheduler_ms']:.2f}, {r['cpu_worker_ms']:.2f} | {r['mb_per_file']:.2f} |"
        )
    one = next((r for r in rows if r["workers"] == 1), None)
    two = next((r for r in rows if r["workers"] == 2), None)
    if one and two:
        lines += [
            "",
            f"2 workers against 1: {one['batch_s'] / two['batch_s']:.2f}x the products per "
            "minute on these 2 cores (shared with other work: see the load).",
        ]
    lines += ["", "![products per minute and busy time by workers](out/bench_batch.png)"]
    lines += [
        "",
        "busy = the jobs' own seconds (in the worker: a factory-empty scene, the jewel built, "
        "decomposed and exported, its files written) over workers x batch s; the rest is the "
        "scheduler, the transfer of a job and its outcome, and the tail (a worker idle while the "
        "last job runs). scheduler ms/task = workers x wall / tasks for "
        f"{NOOP_TASKS} no-op tasks through the same cluster (submitted at once, gathered), the "
        "worker's gap = the median time a worker waits between one of them and its next "
        "(Dask's task stream); CPU ms/task = the CPU time the scheduler and the command (one "
        "process: the embedded cluster's scheduler runs in it) and the workers spent on them, "
        "per task: the cost that does not depend on what else the machine runs. What this "
        "means for 10 000 products on 10 machines: [docs/batch.md](../docs/batch.md).",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a small sweep (22 products in 7 files)")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args(argv)
    if args.report_only:
        code = report_only(SECTION, render_section)
        if code == 0:
            plot(load_results(SECTION))
        return code
    load = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = _files(tmp, args.quick)
        for n in args.workers:
            r = bench(n, files, tmp)
            rows.append(r)
            print(json.dumps(r), flush=True)
    command = (
        "benchmarks/bench_batch.py"
        + (" --quick" if args.quick else "")
        + ("" if args.workers == [1, 2] else " --workers " + " ".join(map(str, args.workers)))
    )
    print(publish(SECTION, {"rows": rows, "load": load, "command": command}, render_section))
    plot(load_results(SECTION))
    return 0


if __name__ == "__main__":
    from jewel_mirror.session import exit_process

    exit_process(main())  # after bpy's teardown could hang (see session.exit_process)
