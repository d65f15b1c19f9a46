# SPDX-License-Identifier: GPL-3.0-or-later
"""Authoring speed: building jewels, regenerating one property, weighing.

    .venv/bin/python benchmarks/bench_authoring.py [--repeat N] [--no-blender] [--plot FILE]

Prints (and writes its section of ``benchmarks/README.md``) a table of median times (and the
spread) for: the solitaire ring; a ring with 100 pavé stones; pavé bands of 10, 100 and 1000
stones (to show the growth); regenerating one property of the centre stone; the report (exact
metal union + spacing checks); then one 6.5 mm stone of every cut, and placing 1000 stones
around a band and over a surface. "domain" is the Blender-free build (config -> meshes and
matrices), "blender" the whole build into Blender objects, "regenerate" a property edit through
the update callback. Goals on a 2-core machine: 100-stone ring < 0.5 s, one-property
regeneration < 100 ms, 1000 stones < 3 s, growing no worse than linearly.
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from readme import parse_args, publish  # noqa: E402

SECTION = "bench_authoring"
"""Its section of benchmarks/README.md and its results, benchmarks/out/bench_authoring.json."""


def solitaire() -> dict:
    return json.loads((ROOT / "examples" / "solitaire_ring.json").read_text())


def ring_with_pave(count: int) -> dict:
    cfg = solitaire()
    cfg["name"] = f"ring_pave_{count}"
    cfg["parts"][0]["params"].update(width=3.0, bottom_width=2.5)
    cfg["parts"].append(
        {
            "id": "shoulders",
            "kind": "pave",
            "parent": "band",
            "stone": {"cut": "round", "gem": "diamond", "width": 1.0},
            "params": {"count": count, "rows": 2, "gap": 0.1, "start_angle": -170, "end_angle": 170, "margin": 0.2},
        }
    )
    return cfg


def pave_band(count: int) -> dict:
    return {
        "format": "jewel_mirror.jewel",
        "version": 1,
        "name": f"pave_band_{count}",
        "metal": "platinum_950",
        "parts": [
            {
                "id": "band",
                "kind": "shank",
                "ring_size": {"system": "us", "size": 8},
                "params": {"width": 15.0, "thickness": 2.0, "profile": "court"},
            },
            {
                "id": "pave",
                "kind": "pave",
                "parent": "band",
                "stone": {"cut": "round", "gem": "diamond", "width": 0.8},
                "params": {"count": count, "gap": 0.08, "margin": 0.2},
            },
        ],
    }


def timed(fn, repeat: int) -> tuple[float, float, float]:
    """(median, min, max) wall seconds of ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), min(times), max(times)


def measure_parts(repeat: int) -> dict:
    """One stone of every cut, and 1000 stones placed: (median, min, max) s of ``4 * repeat``
    and ``repeat`` runs."""
    from jewel_mirror.domain import cuts, scatter
    from jewel_mirror.domain.mounts import shank

    n = 4 * repeat
    out = {"cuts": {}, "placed": {}, "cut_runs": n}
    for cut in cuts.CUT_NAMES:
        cuts.build_stone(cut, 6.5)
        out["cuts"][cut] = timed(lambda c=cut: cuts.build_stone(c, 6.5), n)
    band = shank(inner_diameter=30.0, width=15.0, thickness=3.0, profile="flat")
    places = (
        ("around a band", lambda: scatter.around_band(outer_radius=30.0, width=8.0, diameter=1.0, gap=0.1, count=1000)),
        ("over a surface", lambda: scatter.over_surface(band, diameter=1.0, gap=0.1, count=1000)),
    )
    for name, place in places:
        out["placed"][name] = timed(place, max(1, repeat))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-blender", action="store_true")
    parser.add_argument("--plot", type=Path, default=ROOT / "benchmarks" / "out" / "authoring.png")
    args = parse_args(parser, argv, SECTION, render_section)

    from jewel_mirror.domain import build, config, weights

    cases = [("solitaire ring", solitaire()), ("ring + 100 pave", ring_with_pave(100))]
    cases += [(f"pave band {n}", pave_band(n)) for n in (10, 100, 1000)]
    parsed = {name: config.parse(copy.deepcopy(data)) for name, data in cases}
    build.build(parsed["solitaire ring"])  # warm imports (scipy, manifold3d) out of the timings

    rows = []
    for name, _ in cases:
        cfg = parsed[name]
        stones = sum(len(p.world_matrices()) for p in build.build(cfg).parts if p.role == "stone")
        domain = timed(lambda: build.build(cfg), args.repeat)
        report = timed(lambda: weights.jewel_weights(build.build(cfg)), max(1, args.repeat // 2))
        rows.append({"case": name, "stones": stones, "domain": domain, "report": report})
        print(f"  measured {name}", file=sys.stderr, flush=True)

    regen = None
    if not args.no_blender:
        import bpy

        import jewel_mirror
        from jewel_mirror.addon import scene

        bpy.ops.wm.read_factory_settings(use_empty=True)
        jewel_mirror.register()
        for row, (name, _) in zip(rows, cases):

            def blender_build():
                bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
                scene.create_jewel(parsed[name])

            row["blender"] = timed(blender_build, args.repeat)
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
        root = scene.create_jewel(parsed["ring + 100 pave"])
        centre = bpy.data.objects[f"{root.name}:centre"]
        values = iter([1.0 + 0.01 * i for i in range(1, 1000)])
        regen = timed(lambda: setattr(centre.jewel_part.stone, "carat", next(values)), args.repeat * 4)
        assert not centre.jewel_part.error, centre.jewel_part.error
    results = {"rows": rows, "regenerate": regen, "parts": measure_parts(args.repeat), "repeat": args.repeat}
    plot(rows, args.plot)
    print(publish(SECTION, results, render_section))
    return 0


def _ms(t) -> str:
    return f"{1000 * t[0]:.1f} ({1000 * t[1]:.0f}-{1000 * t[2]:.0f})"


def render_section(results: dict) -> str:
    """The README section of saved results (``readme.publish``)."""
    rows, regen, parts = results["rows"], results["regenerate"], results["parts"]
    lines = [
        "## Authoring",
        "",
        f"`.venv/bin/python benchmarks/bench_authoring.py` on {results['machine']}. Median ms (min-max) of "
        f"{results['repeat']} runs: *domain* the Blender-free build (jewel file -> meshes and matrices), "
        "*Blender* the whole build into Blender objects, *report* the exact metal union and spacing checks. "
        "Goals on 2 cores: the 100-stone ring under 0.5 s, one property regenerated under 100 ms, 1000 "
        "stones under 3 s, growing no worse than linearly.",
        "",
        "| jewel | stones | domain build | Blender build | report |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['stones']} | {_ms(r['domain'])} | "
            f"{_ms(r['blender']) if 'blender' in r else '-'} | {_ms(r['report'])} |"
        )
    band = [r for r in rows if r["case"].startswith("pave band")]
    per_stone = [1000 * r["blender" if "blender" in r else "domain"][0] / r["stones"] for r in band]
    lines += [
        "",
        "ms per stone, pave bands "
        + " / ".join(str(r["stones"]) for r in band)
        + ": "
        + " / ".join(f"{x:.2f}" for x in per_stone),
    ]
    if regen is not None:
        lines += ["", f"One property of the centre stone regenerated (ring + 100 pave): {_ms(regen)} ms."]
    lines += [
        "",
        f"One 6.5 mm stone per cut (mesh, facets, checks), median ms (min-max) of {parts['cut_runs']} runs:",
        "",
        "| cut | ms |",
        "|---|---:|",
    ]
    lines += [f"| {cut} | {_ms(t)} |" for cut, t in parts["cuts"].items()]
    lines += ["", "1000 stones of 1 mm placed with 0.1 mm gaps, ms:", "", "| where | ms |", "|---|---:|"]
    lines += [f"| {name} | {_ms(t)} |" for name, t in parts["placed"].items()]
    lines += ["", "![build time against stones](out/authoring.png)"]
    return "\n".join(lines)


def plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    band = [r for r in rows if r["case"].startswith("pave band")]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    n = [r["stones"] for r in band]
    for key, label in (("domain", "domain build"), ("blender", "Blender build"), ("report", "report")):
        if all(key in r for r in band):
            ax.loglog(n, [r[key][0] for r in band], "o-", label=label)
    ax.loglog(n, [band[0]["domain"][0] * x / n[0] for x in n], "k:", label="linear")
    ax.set_xlabel("stones in the pave band")
    ax.set_ylabel("seconds (median)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    from jewel_mirror.session import exit_process

    exit_process(main())
