# SPDX-License-Identifier: GPL-3.0-or-later
"""The runtime's gems against Cycles: error on the stones' own pixels against milliseconds.

* **Every convex cut x {diamond, sapphire, emerald, moissanite}**, loose, in a studio (a dark
  room with soft boxes, an equirectangular image given to both): the runtime's studio render
  (``mirror --environment``: the traced gem shader, supersampled 3x) against Cycles at
  ``--ref-samples`` with per-channel IORs, beside three.js's own transmission
  (MeshPhysicalMaterial), the runtime's single refraction and, on a subset, EEVEE: PSNR, SSIM
  and FLIP on the stone's pixels (its silhouette projected by Blender's camera). Cuts held out:
  every cut but the round, the emerald and the baguette (the three looked at while writing the
  shader) has its own rows.
* **Bounce limit x dispersion x picture size**: a round diamond (tuned) and a cushion
  moissanite (held out) filling a 640x360 and a 1280x720 frame: the page's ms per frame and the
  stone-pixel PSNR for bounce limits 0..10 and 16, with and without dispersion, EEVEE and the two
  single-refraction peers on the same frames; where the curve flattens.
* **In the mirror**: the crystal brooch (and, held out, the halo pendant and the stud earrings)
  worn on a generated recording at 640x360: stone-pixel and jewel-region PSNR of the traced
  stones, the single refraction and EEVEE against the Cycles preview; the 1034-stone band's ms
  per frame traced, traced without the level of detail and with the single refraction.
* **Level of detail**: a diamond from 4 to 256 pixels across, the rule's bounce limit and
  dispersion against the full ones: error and time.

Prints the tables, writes ``benchmarks/out/bench_gems.png`` (error against time),
``benchmarks/out/gems_diamond.png`` (a diamond in the runtime, Cycles and EEVEE at one size) and
its section of ``benchmarks/README.md``. Cycles references are kept in
``benchmarks/out/gems/`` (by their parameters) for reruns.

    .venv/bin/python benchmarks/bench_gems.py [--quick] [--ref-samples 256] [--size 96] [--sweep-samples 128]
        [--only cuts|sweep|mirror|band|lod]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "out"
CACHE = OUT / "gems"
sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_export  # noqa: E402 - the 1034-stone band
import bench_runtime  # noqa: E402 - the mirror recording, the preview's frames
from readme import parse_args, publish  # noqa: E402

SECTION = "bench_gems"
"""Its section of benchmarks/README.md and its results, benchmarks/out/bench_gems.json."""
GEMS = ("diamond", "sapphire", "emerald", "moissanite")
TUNED = ("round", "emerald", "baguette")
VIEW = {"yaw": 12.0, "pitch": 62.0, "fov": 30.0}
EEVEE_CASES = {
    ("round", "diamond"),
    ("round", "sapphire"),
    ("cushion", "moissanite"),
    ("princess", "diamond"),
    ("pear", "emerald"),
    ("asscher", "diamond"),
    ("emerald", "emerald"),
    ("oval", "sapphire"),
}
SWEEP = (("round", "diamond", False), ("cushion", "moissanite", True))
BOUNCES = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 16, 24, 32)


def convex_cuts() -> list[str]:
    from jewel_mirror.domain.cuts import CUT_NAMES, build_stone
    from jewel_mirror.domain.mesh import convex_planes, facet_polygons

    out = []
    for cut in CUT_NAMES:
        mesh = build_stone(cut, 6.0).mesh
        if convex_planes(mesh.vertices, facet_polygons(mesh))[0] is not None:
            out.append(cut)
    return out


def loose(cut: str, gem: str, width: float = 6.0) -> dict:
    return {
        "format": "jewel_mirror.jewel",
        "version": 1,
        "name": f"{cut}_{gem}",
        "metal": "gold_18k_yellow",
        "parts": [
            {"id": "stone", "kind": "stone", "stone": {"cut": cut, "gem": gem, "size_by": "width", "width": width}}
        ],
    }


def studio_environment(path: Path) -> Path:
    """A jeweller's studio, equirectangular (Blender's convention, +Z up): a dark grey room,
    brighter towards the ceiling, four soft boxes around and one above, a warm floor."""
    import cv2

    h, w = 512, 1024
    lon = (np.arange(w) + 0.5) / w * 2 * math.pi - math.pi
    lat = math.pi / 2 - (np.arange(h) + 0.5) / h * math.pi
    LON, LAT = np.meshgrid(lon, lat)
    img = (0.04 + 0.10 * (np.sin(LAT) + 1) / 2)[..., None] * np.array([1.0, 1.0, 1.05])
    img = np.broadcast_to(img, (h, w, 3)).copy()
    img[LAT < -0.05] = [0.12, 0.09, 0.06]
    for lon0, lat0, dl, dh, level in (
        (-2.4, 0.25, 0.35, 0.30, 1.0),
        (-0.9, 0.45, 0.30, 0.22, 0.9),
        (0.7, 0.15, 0.25, 0.40, 0.8),
        (2.2, 0.35, 0.40, 0.25, 1.0),
        (0.0, 1.35, 3.2, 0.18, 0.95),
    ):
        d_lon = np.angle(np.exp(1j * (LON - lon0)))
        box = (np.abs(d_lon) < dl) & (np.abs(LAT - lat0) < dh)
        img[box] = level
    enc = np.where(img <= 0.0031308, 12.92 * img, 1.055 * img ** (1 / 2.4) - 0.055)
    cv2.imwrite(str(path), np.clip(enc * 255 + 0.5, 0, 255).astype(np.uint8)[..., ::-1])
    return path


# ---------------------------------------------------------------------------------------------
# Blender: Cycles and EEVEE studio renders, the stone's silhouette
# ---------------------------------------------------------------------------------------------
def blender_studio(cfg_data, env, view, size, engine, samples, seed=0):
    """(rgb, mask, seconds) of a studio render by Blender; Cycles with per-channel IORs. Cached."""
    import cv2

    key = hashlib.sha1(
        json.dumps([cfg_data, str(env), view, size, engine, samples, seed, _env_stamp(env)], sort_keys=True).encode()
    ).hexdigest()[:16]
    png, mask_png, meta = CACHE / f"{key}.png", CACHE / f"{key}.mask.png", CACHE / f"{key}.json"
    if png.exists() and mask_png.exists() and meta.exists():
        return (
            cv2.imread(str(png))[..., ::-1].copy(),
            cv2.imread(str(mask_png), 0) > 0,
            json.loads(meta.read_text())["seconds"],
        )
    import bpy

    from jewel_mirror.addon import scene as jscene
    from jewel_mirror.domain import config
    from jewel_mirror.preview import studio

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    jscene.clear_caches()
    scene = studio.build_studio(
        config.parse(cfg_data), str(env), view, size, engine=engine, samples=samples, scene=bpy.context.scene
    )
    if engine == "cycles":
        scene.cycles.seed = seed
    CACHE.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rgb = studio.render_studio(scene, str(png), dispersion=engine == "cycles")
    seconds = time.perf_counter() - t0
    mask = studio.stone_mask(scene, size)
    cv2.imwrite(str(png), rgb[..., ::-1])
    cv2.imwrite(str(mask_png), mask.astype(np.uint8) * 255)
    meta.write_text(json.dumps({"seconds": seconds}))
    return rgb, mask, seconds


def _env_stamp(env) -> str:
    return hashlib.sha1(Path(env).read_bytes()).hexdigest()[:12]


# ---------------------------------------------------------------------------------------------
# Metrics on a mask
# ---------------------------------------------------------------------------------------------
def metrics(img, ref, mask) -> dict:
    """PSNR, SSIM and FLIP of ``img`` against ``ref`` (sRGB uint8) on ``mask``'s pixels."""
    from skimage.metrics import structural_similarity

    a = img.astype(np.float64) / 255
    b = ref.astype(np.float64) / 255
    mse = float(np.mean((a[mask] - b[mask]) ** 2))
    psnr = 99.0 if mse == 0 else 10 * math.log10(1 / mse)
    _s, smap = structural_similarity(a, b, channel_axis=2, data_range=1.0, win_size=7, full=True)
    ssim = float(smap.mean(axis=2)[mask].mean())
    try:
        import flip_evaluator

        fmap = flip_evaluator.evaluate(b.astype(np.float32), a.astype(np.float32), "LDR", applyMagma=False)[0]
        flip = float(np.asarray(fmap)[..., 0][mask].mean())
    except Exception:  # noqa: BLE001 - FLIP is optional for the table
        flip = float("nan")
    return {"psnr": psnr, "ssim": ssim, "flip": flip}


# ---------------------------------------------------------------------------------------------
# The runtime
# ---------------------------------------------------------------------------------------------
class StudioPage:
    """One headless page for every studio render of the run (opened again for each)."""

    def __init__(self):
        self.session = None

    def render(
        self,
        glb,
        env,
        view,
        size,
        supersample=3,
        repeat=1,
        msaa="auto",
        stones=None,
        bounces=None,
        dispersion=None,
        page_options=None,
    ):
        """(rgb, ms, log): the runtime's studio render, ms the median of ``repeat`` frames
        after the first."""
        from jewel_mirror.mirror.cli import Session, supersampled

        W, H = size
        n = max(supersample, 1)
        studio = {"environment": str(env), "view": view}
        options = {
            k: v for k, v in (("stones", stones), ("bounces", bounces), ("dispersion", dispersion)) if v is not None
        }
        options.update(page_options or {})
        if self.session is None:
            self.session = Session(
                [(Path(glb), None)], "", [], size=(W * n, H * n), studio=studio, msaa=msaa, page_options=options
            ).__enter__()
        else:
            self.session.msaa = msaa
            self.session.reopen(glb, studio, (W * n, H * n), **options)
        before = len(self.session.console_errors())
        ms = []
        for _ in range(repeat + (repeat > 1)):
            rgb, stats = self.session.render(0)
            ms.append(stats["ms"])
        errors = self.session.console_errors()[before:]
        if errors:
            raise SystemExit(f"the page reported errors: {errors[:3]}")
        return supersampled(rgb, n), statistics.median(ms[1:] or ms), self.session.log

    def close(self):
        if self.session is not None:
            self.session.__exit__(None, None, None)
            self.session = None


PAGE = StudioPage()


def runtime_studio(glb, env, view, size, supersample=3, repeat=1, **options):
    return PAGE.render(glb, env, view, size, supersample, repeat, **options)


def export(folder: Path, configs: list[dict]) -> dict[str, Path]:
    items = [(c["name"], c, False) for c in configs]
    return bench_runtime.export_all(folder, items)


# ---------------------------------------------------------------------------------------------
# The parts of the benchmark
# ---------------------------------------------------------------------------------------------
def cuts_table(tmp, env, args):
    cuts = convex_cuts()
    if args.quick:
        cuts = ["round", "cushion", "princess"]
    configs = {(c, g): loose(c, g) for c in cuts for g in GEMS}
    glbs = export(tmp, list(configs.values()))
    size = (args.size, args.size)
    rows = []
    for (cut, gem), cfg in configs.items():
        ref, mask, ref_s = blender_studio(cfg, env, VIEW, size, "cycles", args.ref_samples)
        row = {"cut": cut, "gem": gem, "held_out": cut not in TUNED, "pixels": int(mask.sum()), "cycles_s": ref_s}
        glb = glbs[cfg["name"]]
        for mode in ("traced", "threejs", "simple"):
            rgb, ms, _log = runtime_studio(glb, env, VIEW, size, stones=mode)
            row[mode] = metrics(rgb, ref, mask)
            row[f"{mode}_ms"] = ms
            if (cut, gem) == ("round", "diamond"):
                row[f"{mode}_pic"] = rgb
        if (cut, gem) in EEVEE_CASES and not args.quick:
            rgb, _m, secs = blender_studio(cfg, env, VIEW, size, "eevee", 16)
            row["eevee"], row["eevee_s"] = metrics(rgb, ref, mask), secs
            if (cut, gem) == ("round", "diamond"):
                row["eevee_pic"] = rgb
            other, _m, _s = blender_studio(cfg, env, VIEW, size, "cycles", args.ref_samples, seed=1)
            row["ref_noise"] = metrics(other, ref, mask)  # two seeds: the reference's own noise
        if (cut, gem) == ("round", "diamond"):
            row["cycles_pic"], row["mask_pic"] = ref, mask
        rows.append(row)
        print(
            f"{cut} {gem}: traced {row['traced']['psnr']:.1f} dB, three.js {row['threejs']['psnr']:.1f}, "
            f"single {row['simple']['psnr']:.1f}" + (f", EEVEE {row['eevee']['psnr']:.1f}" if "eevee" in row else ""),
            file=sys.stderr,
            flush=True,
        )
    return rows


def sweep_table(tmp, env, args):
    sizes = ((640, 360),) if args.quick else ((640, 360), (1280, 720))
    bounces = (0, 2, 4, 8, 16) if args.quick else BOUNCES
    configs = {(c, g): loose(c, g) for c, g, _h in SWEEP}
    glbs = export(tmp, list(configs.values()))
    view = dict(VIEW, fov=20.0)
    rows = []
    for cut, gem, held in SWEEP:
        cfg = configs[(cut, gem)]
        glb = glbs[cfg["name"]]
        ref, mask, ref_s = blender_studio(cfg, env, view, sizes[0], "cycles", args.sweep_samples)
        eevee, _m, eevee_s = blender_studio(cfg, env, view, sizes[0], "eevee", 16)
        peers = {"EEVEE 16": (metrics(eevee, ref, mask)["psnr"], eevee_s * 1000)}
        for w, h in sizes:

            def error(rgb):
                import cv2

                small = rgb if (w, h) == sizes[0] else cv2.resize(rgb, sizes[0], interpolation=cv2.INTER_AREA)
                return metrics(small, ref, mask)["psnr"]

            for mode in ("threejs", "simple"):
                rgb, ms, _log = runtime_studio(glb, env, view, (w, h), supersample=1, repeat=3, stones=mode, msaa=0)
                rows.append(
                    {
                        "stone": f"{cut} {gem}",
                        "held_out": held,
                        "size": f"{w}x{h}",
                        "mode": mode,
                        "dispersion": True,
                        "bounces": None,
                        "ms": ms,
                        "psnr": error(rgb),
                    }
                )
            for dispersion in (True, False):
                for b in bounces:
                    rgb, ms, _log = runtime_studio(
                        glb,
                        env,
                        view,
                        (w, h),
                        supersample=1,
                        repeat=3,
                        msaa=0,
                        bounces=b,
                        dispersion=dispersion,
                        page_options={"gemLod": False},
                    )
                    rows.append(
                        {
                            "stone": f"{cut} {gem}",
                            "held_out": held,
                            "size": f"{w}x{h}",
                            "mode": "traced",
                            "dispersion": dispersion,
                            "bounces": b,
                            "ms": ms,
                            "psnr": error(rgb),
                        }
                    )
                    print(
                        f"{cut} {gem} {w}x{h} dispersion {dispersion} bounces {b}: {ms:.1f} ms, "
                        f"{rows[-1]['psnr']:.2f} dB",
                        file=sys.stderr,
                        flush=True,
                    )
            first = (w, h) == sizes[0]
            rows.append(
                {
                    "stone": f"{cut} {gem}",
                    "held_out": held,
                    "size": f"{w}x{h}",
                    "mode": "EEVEE 16",
                    "dispersion": False,
                    "bounces": None,
                    "ms": peers["EEVEE 16"][1] if first else None,
                    "psnr": peers["EEVEE 16"][0] if first else None,
                }
            )
        rows.append(
            {
                "stone": f"{cut} {gem}",
                "held_out": held,
                "size": f"{sizes[0][0]}x{sizes[0][1]}",
                "mode": f"Cycles {args.sweep_samples} (reference)",
                "dispersion": True,
                "bounces": None,
                "ms": ref_s * 1000,
                "psnr": None,
            }
        )
    return rows


def mirror_reference(cfg_data, video, anchors, samples, frame) -> np.ndarray:
    """The Blender preview's frame path traced with the stones at their per-channel IORs (three
    Cycles renders combined, ``preview.reference``): the mirror's reference. Cached."""
    key = hashlib.sha1(
        json.dumps([cfg_data, samples, frame], sort_keys=True).encode()
        + Path(video).read_bytes()
        + Path(anchors).read_bytes()
    ).hexdigest()[:16]
    cached = CACHE / f"mirror-{key}.npy"
    if cached.exists():
        return np.load(cached)
    import bpy

    from jewel_mirror.addon import scene as jscene
    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, reference, setup

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    jscene.clear_caches()
    inputs, _rng = media.load_inputs(str(video), str(anchors))
    scn, state = setup.build_preview(
        config.parse(cfg_data), inputs, engine="cycles", samples=samples, scene=bpy.context.scene
    )
    fd, png = tempfile.mkstemp(suffix=".png")
    os.close(fd)
    try:
        setup.update_frame(scn, state.frame_start + frame)
        ref = reference.render_dispersive(scn, state.frame_start + frame, png, samples)
    finally:
        os.unlink(png)
    CACHE.mkdir(parents=True, exist_ok=True)
    np.save(cached, ref)
    return ref


def mask_resources(glb) -> list[str]:
    """The mask resources of the colour passes that draw only refractive parts."""
    graph = json.loads(Path(glb).with_suffix(".passgraph.json").read_text())
    shading = {n["id"]: n["shading"] for n in graph["nodes"]}
    colour = {
        p["output"]
        for p in graph["passes"]
        if p["kind"] == "colour" and p["draws"] and all(shading.get(d) == "refractive" for d in p["draws"])
    }
    return [
        p["output"]
        for p in graph["passes"]
        if p["kind"] == "mask" and any(i["resource"] in colour for i in p["inputs"])
    ]


def mirror_table(tmp, args):
    from jewel_mirror.mirror.cli import Session

    PAGE.close()  # one playwright at a time

    load = lambda name: json.loads((ROOT / "examples" / f"{name}.json").read_text())  # noqa: E731
    items = [
        ("crystal brooch", load("crystal_brooch"), False),
        ("solitaire ring", load("solitaire_ring"), False),
        ("pave band", load("pave_band"), False),
        ("halo pendant", load("halo_pendant"), True),
        ("stud earrings", load("stud_earrings"), True),
    ]
    glbs = bench_runtime.export_all(tmp, items)
    w, h = 640, 360
    video, anchors = bench_runtime.make_clip(tmp, w, h, 8)
    keep = 4
    rows = []
    for label, data, held in items:
        native = {}  # the mirror's own frames per (stones, options): their ms, and their picture at 1x
        ref = mirror_reference(data, video, anchors, args.ref_samples, keep)
        eevee_s, eevee = bench_runtime.blender_frames(data, video, anchors, "eevee", 16, [keep - 1, keep], keep)
        with Session([(glbs[label], None)], str(video), [("clip", Path(anchors))], msaa=4) as s:
            mask = np.zeros((h, w), bool)
            for res in mask_resources(glbs[label]):
                mask |= s.pass_pixels(res, keep)[..., 0] > 127
        import cv2

        cap = cv2.VideoCapture(str(video))
        frames = []
        while len(frames) <= keep:
            frames.append(np.ascontiguousarray(cap.read()[1][:, ::-1, ::-1]))
        region = np.zeros((h, w), bool)
        changed = np.abs(ref.astype(np.int16) - frames[keep]).max(axis=2) > 8
        ys, xs = np.nonzero(changed)
        region[max(ys.min() - 3, 0) : ys.max() + 4, max(xs.min() - 3, 0) : xs.max() + 4] = True
        for mode, pic, secs in [("EEVEE 16", eevee, eevee_s)] + [
            (name, *_mirror_frame(glbs[label], video, anchors, keep, (w, h), native, *how))
            for name, how in MIRROR_MODES
        ]:
            rows.append(
                {
                    "jewel": label,
                    "held_out": held,
                    "mode": mode,
                    "ms": secs * 1000 if mode == "EEVEE 16" else secs,
                    "stones": metrics(pic, ref, mask),
                    "jewel_region": metrics(pic, ref, region),
                    "pixels": int(mask.sum()),
                }
            )
            print(
                f"{label} {mode}: stones {rows[-1]['stones']['psnr']:.1f} dB, "
                f"jewel {rows[-1]['jewel_region']['psnr']:.1f} dB",
                file=sys.stderr,
                flush=True,
            )
    return rows


# the runtime's modes in the mirror: (row, (stones, supersampling, page options)); supersampled
# n times and filtered down as Cycles filters (mirror.cli.supersampled), the picture's edges are
# Cycles' and what differs is the shading; ms: the frame at the mirror's own size
MIRROR_MODES = [
    ("traced, setting seen from the stone (gemProbe)", ("traced", 1, {"gemProbe": True})),
    ("traced, setting seen from the stone (gemProbe), 3x filtered as Cycles", ("traced", 3, {"gemProbe": True})),
    (
        "traced, setting where the stone's rays meet it (gemProbe, gemProbeSteps 8), 3x filtered as Cycles",
        ("traced", 3, {"gemProbe": True, "gemProbeSteps": 8}),
    ),
    ("traced, 3x filtered as Cycles", ("traced", 3, {})),
    ("one refraction, 3x", ("simple", 3, {})),
    ("three.js transmission, 3x", ("threejs", 3, {})),
]


def _mirror_frame(glb, video, anchors, keep, size, native, stones, n=1, page_options=None):
    """(picture, ms): ``native`` keeps the mirror's own frames of a glb's modes, rendered once."""
    from jewel_mirror.mirror.cli import supersampled

    w, h = size
    key = (stones, json.dumps(page_options or {}, sort_keys=True))
    if key not in native:
        native[key] = bench_runtime.runtime_frames(
            glb, video, anchors, 4, "swiftshader", keep, stones=stones, page_options=page_options or {}
        )
    ms, _passes, pic, *_ = native[key]
    if n > 1:
        _ms, _passes, big, *_ = bench_runtime.runtime_frames(
            glb,
            video,
            anchors,
            4,
            "swiftshader",
            keep,
            stones=stones,
            size=(w * n, h * n),
            page_options=page_options or {},
        )
        pic = supersampled(big, n)
    return pic, ms


def band_table(tmp, args):
    """The 1034-stone band worn: ms per frame of each stone shading, and the error of the level
    of detail against every stone at the full limit (PSNR on the stones' pixels)."""
    from jewel_mirror.mirror.cli import Session

    PAGE.close()  # one playwright at a time
    data = bench_export.configs()["band_1000"]
    glb = bench_runtime.export_all(tmp, [("band", data, False)])["band"]
    rows = []
    keep = 4
    for w, h in ((640, 360), (1280, 720)):
        video, anchors = bench_runtime.make_clip(tmp, w, h, 10)
        with Session([(glb, None)], str(video), [("clip", Path(anchors))], msaa="auto") as s:
            mask = np.zeros((h, w), bool)
            for res in mask_resources(glb):
                mask |= s.pass_pixels(res, keep)[..., 0] > 127
        pics = {}
        for label, mode, opts in (
            ("traced, level of detail", "traced", {}),
            ("traced, 8 bounces everywhere", "traced", {"page_options": {"gemLod": False}}),
            ("single refraction", "simple", {}),
            ("three.js transmission", "threejs", {}),
        ):
            ms, _p, pics[label], *_ = bench_runtime.runtime_frames(
                glb, video, anchors, "auto", "swiftshader", keep, stones=mode, **opts
            )
            rows.append({"size": f"{w}x{h}", "mode": label, "ms": ms})
            print(f"band {w}x{h} {label}: {ms:.1f} ms", file=sys.stderr, flush=True)
        full = pics["traced, 8 bounces everywhere"]
        for r in rows[-4:]:
            r["psnr_vs_full"] = (
                metrics(pics[r["mode"]], full, mask)["psnr"] if r["mode"] != "traced, 8 bounces everywhere" else None
            )
            r["pixels"] = int(mask.sum())
    return rows


LOD_STONES = (
    (("round", "diamond"), "tuning"),
    (("princess", "diamond"), "seen"),
    (("oval", "sapphire"), "seen"),
    (("cushion", "moissanite"), "seen"),
    (("emerald", "emerald"), "held-out"),
    (("pear", "diamond"), "held-out"),
)
"""The level of detail's stones: its least bounce limit was chosen on the round diamond, the
next three were looked at while choosing, the last two never."""
LOD_MIN_BOUNCES = 4
"""runtime/src/gems.js's least bounce limit of the level of detail of a loose stone."""


def lod_bounces(px: float, floor: int = LOD_MIN_BOUNCES, limit: int = 8) -> int:
    """The level of detail's bounce limit of a stone ``px`` pixels across (runtime/src/gems.js)."""
    return min(max(math.ceil(2 * math.log2(max(px, 1))) - 7, min(floor, limit)), limit)


def lod_table(tmp, env, args):
    rows = []
    for (cut, gem), split in LOD_STONES:
        cfg = loose(cut, gem)
        glb = export(tmp, [cfg])[cfg["name"]]
        for px in (4, 8, 16, 32, 64, 128):
            size = (max(px * 2, 32),) * 2
            fx = size[0] / (2 * math.tan(math.radians(VIEW["fov"] / 2)))
            view = dict(VIEW, distanceMm=fx * 6.0 / px)  # the 6 mm girdle px pixels across
            pics, ms = {}, {}
            for mode, options in (
                ("full", {"gemLod": False}),
                ("rule", {"gemLod": True}),
                ("no floor", {"gemLod": True, "gemLodMinBounces": 0}),
            ):
                pics[mode], ms[mode], _ = runtime_studio(
                    glb, env, view, size, supersample=1, repeat=3, msaa=0, bounces=8, page_options=options
                )
            stone = np.zeros(pics["full"].shape[:2], bool)
            c = size[0] // 2
            r = max(px // 2, 1)
            stone[c - r : c + r + 1, c - r : c + r + 1] = True
            rows.append(
                {
                    "stone": f"{cut} {gem}",
                    "split": split,
                    "px": px,
                    "bounces": lod_bounces(px),
                    "bounces_no_floor": lod_bounces(px, 0),
                    "dispersion": px >= 16,
                    "psnr": metrics(pics["rule"], pics["full"], stone)["psnr"],
                    "psnr_no_floor": metrics(pics["no floor"], pics["full"], stone)["psnr"],
                    "ms_full": ms["full"],
                    "ms_lod": ms["rule"],
                    "ms_no_floor": ms["no floor"],
                }
            )
            print(
                f"LOD {cut} {gem} {px} px: {rows[-1]['psnr']:.1f} dB (no floor {rows[-1]['psnr_no_floor']:.1f}) "
                "against the full limit",
                file=sys.stderr,
                flush=True,
            )
    return rows


# ---------------------------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------------------------
def report(cuts, sweep, mirror, band, lod, args, machine: str) -> str:
    def m(r, k):
        v = r.get(k)
        return "" if v is None else f"{v['psnr']:.1f} / {v['ssim']:.3f} / {v['flip']:.3f}"

    lines = [
        f"Machine: {machine}. Command: `.venv/bin/python benchmarks/bench_gems.py"
        f"{' --quick' if args.quick else ''} --ref-samples {args.ref_samples} --size {args.size} "
        f"--sweep-samples {args.sweep_samples}`. "
        "The runtime in headless Chromium on SwiftShader (WebGL 2 on the CPU cores).",
        "",
        f"**Loose stones in the studio** ({args.size}x{args.size}, the view yaw {VIEW['yaw']:g}, pitch "
        f"{VIEW['pitch']:g}; the runtime's studio render supersampled 3x; Cycles {args.ref_samples} samples "
        "per channel at the per-channel IORs is the reference). PSNR dB / SSIM / FLIP on the stone's "
        "pixels; EEVEE 16 samples and the reference's own noise (a second seed) on a subset.",
        "",
        "| cut | gem | held out | traced | three.js transmission | single refraction | EEVEE 16 | "
        "Cycles, 2nd seed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in cuts:
        lines.append(
            f"| {r['cut']} | {r['gem']} | {'yes' if r['held_out'] else ''} | {m(r, 'traced')} | "
            f"{m(r, 'threejs')} | {m(r, 'simple')} | {m(r, 'eevee')} | {m(r, 'ref_noise')} |"
        )
    lines += [
        "",
        "| cases | traced: mean PSNR (min) | three.js | single refraction | EEVEE 16 (subset) | " "cases >= 30 dB |",
        "|---|---|---|---|---|---|",
    ]
    for label, sel in (
        ("tuned cuts", [r for r in cuts if not r["held_out"]]),
        ("held-out cuts", [r for r in cuts if r["held_out"]]),
    ):
        if not sel:
            continue
        mean = lambda k: statistics.fmean(r[k]["psnr"] for r in sel if k in r)  # noqa: E731
        ev = [r for r in sel if "eevee" in r]
        lines.append(
            f"| {label} ({len(sel)}) | {mean('traced'):.1f} ({min(r['traced']['psnr'] for r in sel):.1f}) | "
            f"{mean('threejs'):.1f} | {mean('simple'):.1f} | "
            f"{statistics.fmean(r['eevee']['psnr'] for r in ev):.1f} |"
            if ev
            else " |"
        )
        lines[-1] += f" {sum(r['traced']['psnr'] >= 30 for r in sel)} of {len(sel)} |"
    lines += [
        "",
        "**Bounce limit, dispersion, picture size** (the stone filling the frame; one render, ms per "
        f"frame the page's median of 3; PSNR on the stone's pixels against Cycles {args.sweep_samples} at "
        "640x360, a 1280x720 frame compared downsampled; no level of detail):",
        "",
        "| stone | size | mode | dispersion | bounces | ms per frame | PSNR dB |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sweep:
        lines.append(
            f"| {r['stone']}{' (held out)' if r['held_out'] else ''} | {r['size']} | {r['mode']} | "
            f"{'yes' if r['dispersion'] else 'no'} | {'' if r['bounces'] is None else r['bounces']} | "
            f"{_num(r['ms'], 1)} | {_num(r['psnr'], 2)} |"
        )
    lines += ["", f"Where the curve flattens (the smallest bounce limit within 0.1 dB of {BOUNCES[-1]} bounces):", ""]
    for stone in dict.fromkeys(r["stone"] for r in sweep):
        for size in dict.fromkeys(r["size"] for r in sweep if r["stone"] == stone):
            for disp in (True, False):
                sel = [
                    r
                    for r in sweep
                    if r["stone"] == stone and r["size"] == size and r["mode"] == "traced" and r["dispersion"] == disp
                ]
                if not sel:
                    continue
                top = sel[-1]["psnr"]
                flat = next(r["bounces"] for r in sel if r["psnr"] >= top - 0.1)
                lines.append(
                    f"- {stone}, {size}, dispersion {'on' if disp else 'off'}: {flat} bounces "
                    f"({top:.2f} dB at {BOUNCES[-1]})"
                )
    lines += [
        "",
        "**In the mirror** (640x360, the jewel worn on a generated recording; against the Cycles "
        f"preview at {args.ref_samples} samples, the stones at their per-channel IORs): PSNR dB / SSIM / "
        "FLIP on the stones' pixels (their mask passes) and on the jewel's region; ms per frame (EEVEE: "
        "Blender's render).",
        "",
        "| jewel | mode | stones' pixels | stones | jewel region | ms per frame |",
        "|---|---|---|---|---|---|",
    ]
    for r in mirror:
        lines.append(
            f"| {r['jewel']}{' (held out)' if r['held_out'] else ''} | {r['mode']} | {r['pixels']} | "
            f"{m(r, 'stones')} | {m(r, 'jewel_region')} | {r['ms']:.0f} |"
        )
    best = {}
    for r in mirror:
        jewel = f"{r['jewel']}{' (held out)' if r['held_out'] else ''}"
        if r["mode"] != "EEVEE 16" and r["stones"]["psnr"] > best.get(jewel, (None, -1.0))[1]:
            best[jewel] = (r["mode"], r["stones"]["psnr"])
    if best:
        lines += ["", "The runtime's best mode on each jewel's stones (the brooch's crystal: goal 28 dB):", ""]
        lines += [f"- {jewel}: {psnr:.1f} dB, {mode}" for jewel, (mode, psnr) in best.items()]
    lines += [
        "",
        "**The 1034-stone band in the mirror** (ms per frame, median; PSNR on the stones' pixels "
        "against every stone traced at 8 bounces with dispersion):",
        "",
        "| size | stones | ms per frame | against the single refraction | PSNR dB against 8 bounces |",
        "|---|---|---|---|---|",
    ]
    for r in band:
        base = next(b["ms"] for b in band if b["size"] == r["size"] and b["mode"] == "single refraction")
        lines.append(
            f"| {r['size']} | {r['mode']} | {r['ms']:.1f} | {r['ms'] / base:.2f}x | "
            f"{_num(r.get('psnr_vs_full'), 1)} |"
        )
    if lod and "stone" in lod[0]:
        lines += [
            "",
            f"**Level of detail** (loose stones s pixels across; the rule: bounce limit min(8, "
            f"max({LOD_MIN_BOUNCES}, ceil(2 log2 s) - 7)), dispersion from 16 px; beside it the same rule "
            "without its least limit, none below 12 px, the environment's mean inside): the error of each "
            "against the mirror's full limit (8 bounces) with dispersion, PSNR dB on the stone, and the time "
            "of each frame, ms. The least limit was chosen on the round diamond; *seen*: looked at while "
            "choosing; *held-out*: never.",
            "",
            "| stone | split | s px | bounces (no floor) | dispersion | PSNR rule | PSNR no floor | ms full | "
            "ms rule | ms no floor |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in lod:
            lines.append(
                f"| {r['stone']} | {r['split']} | {r['px']} | {r['bounces']} ({r['bounces_no_floor']}) | "
                f"{'yes' if r['dispersion'] else 'no'} | {r['psnr']:.1f} | {r['psnr_no_floor']:.1f} | "
                f"{r['ms_full']:.1f} | {r['ms_lod']:.1f} | {r['ms_no_floor']:.1f} |"
            )
    else:  # results of the rule before its least limit
        lines += [
            "",
            "**Level of detail** (a round diamond s pixels across; the rule: bounce limit min(8, max(0, "
            "ceil(2 log2 s) - 7)), none: the environment's mean inside; dispersion from 16 px): its error "
            "against the mirror's full limit (8 bounces) with dispersion, and the time of each:",
            "",
            "| s px | bounces | dispersion | PSNR dB against full | pixels changed | ms full | " "ms with the rule |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in lod:
            lines.append(
                f"| {r['px']} | {r['bounces']} | {'yes' if r['dispersion'] else 'no'} | {r['psnr']:.1f} | "
                f"{100 * r['changed']:.0f} % | {r['ms_full']:.1f} | {r['ms_lod']:.1f} |"
            )
    return "\n".join(lines)


def _num(v, digits) -> str:
    return "" if v is None else f"{v:.{digits}f}"


def plot(sweep, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stones = list(dict.fromkeys(r["stone"] for r in sweep))
    fig, axes = plt.subplots(1, len(stones), figsize=(6 * len(stones), 4.5), squeeze=False)
    for ax, stone in zip(axes[0], stones):
        for size, marker in (("640x360", "o"), ("1280x720", "s")):
            for disp, colour in ((True, "C0"), (False, "C1")):
                sel = [
                    r
                    for r in sweep
                    if r["stone"] == stone and r["size"] == size and r["mode"] == "traced" and r["dispersion"] == disp
                ]
                if sel:
                    ax.plot(
                        [r["ms"] for r in sel],
                        [r["psnr"] for r in sel],
                        marker=marker,
                        color=colour,
                        ls="-" if size == "640x360" else "--",
                        label=f"traced {size}, dispersion {'on' if disp else 'off'}",
                    )
                    for r in sel:
                        ax.annotate(
                            str(r["bounces"]),
                            (r["ms"], r["psnr"]),
                            fontsize=7,
                            xytext=(2, 2),
                            textcoords="offset points",
                        )
        for mode, colour in (("threejs", "C2"), ("simple", "C3"), ("EEVEE 16", "C4")):
            sel = [r for r in sweep if r["stone"] == stone and r["mode"] == mode and r["psnr"] is not None]
            if sel:
                ax.scatter(
                    [r["ms"] for r in sel],
                    [r["psnr"] for r in sel],
                    color=colour,
                    marker="x",
                    label={"threejs": "three.js transmission", "simple": "single refraction"}.get(mode, mode),
                )
        ax.set_xscale("log")
        ax.set_xlabel("ms per frame (SwiftShader; EEVEE: Blender's render)")
        ax.set_ylabel("PSNR on the stone's pixels, dB")
        ax.set_title(stone)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def diamond_picture(row, path):
    """The round diamond: the runtime, Cycles, EEVEE, three.js's transmission, side by side."""
    import cv2

    tiles = [
        ("runtime (traced)", row["traced_pic"]),
        (f"Cycles {row.get('ref_samples', '')}", row["cycles_pic"]),
        ("EEVEE 16", row.get("eevee_pic")),
        ("three.js transmission", row["threejs_pic"]),
    ]
    tiles = [(t, p) for t, p in tiles if p is not None]
    scale = max(1, 256 // row["cycles_pic"].shape[0])
    out = []
    for title, pic in tiles:
        big = cv2.resize(pic, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        bar = np.full((24, big.shape[1], 3), 255, np.uint8)
        cv2.putText(bar, title, (6, 17), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        out.append(np.vstack([bar, big]))
    cv2.imwrite(str(path), np.hstack(out)[..., ::-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="three cuts, 640x360, five bounce limits")
    ap.add_argument("--ref-samples", type=int, default=256)
    ap.add_argument("--size", type=int, default=96, help="studio picture size for the cuts (square)")
    ap.add_argument("--sweep-samples", type=int, default=128, help="Cycles samples of the 640x360 sweep reference")
    ap.add_argument(
        "--only",
        choices=["cuts", "sweep", "mirror", "band", "lod"],
        action="append",
        help="run these parts only, keeping the others' last results",
    )
    args = parse_args(ap, argv, SECTION, render_section)
    from jewel_mirror.session import blender_session

    blender_session()
    tmp = Path(tempfile.mkdtemp(prefix="jm-bench-gems-"))
    OUT.mkdir(exist_ok=True)
    env = studio_environment(OUT / "gems_studio.png")
    parts = args.only or ["cuts", "sweep", "mirror", "band", "lod"]
    saved = OUT / "bench_gems.json"
    old = json.loads(saved.read_text()) if saved.exists() and args.only else {}
    results = {k: old.get(k, []) for k in ("cuts", "sweep", "mirror", "band", "lod")}
    try:
        for part in parts:
            print(f"== {part}", file=sys.stderr, flush=True)
            results[part] = (
                {"cuts": cuts_table, "sweep": sweep_table, "lod": lod_table}[part](tmp, env, args)
                if part in ("cuts", "sweep", "lod")
                else {"mirror": mirror_table, "band": band_table}[part](tmp, args)
            )
            if part == "cuts":
                shown = next((r for r in results["cuts"] if (r["cut"], r["gem"]) == ("round", "diamond")), None)
                if shown is not None and "traced_pic" in shown:
                    shown["ref_samples"] = args.ref_samples
                    diamond_picture(shown, OUT / "gems_diamond.png")
                for r in results["cuts"]:
                    for k in [k for k in r if k.endswith("_pic")]:
                        del r[k]
            # each part kept as it ends: a later run with --only redoes only what it names
            saved.write_text(json.dumps({**results, "args": vars(args)}, indent=1, default=float))
    finally:
        PAGE.close()
    if results["sweep"]:
        plot(results["sweep"], OUT / "bench_gems.png")
    print(publish(SECTION, {**results, "args": vars(args)}, render_section))
    return 0


def render_section(results: dict) -> str:
    """The README section of saved results (``readme.publish``)."""
    from types import SimpleNamespace

    text = report(
        results["cuts"],
        results["sweep"],
        results["mirror"],
        results["band"],
        results["lod"],
        SimpleNamespace(**results["args"]),
        results["machine"],
    )
    return text + (
        "\n\n![stone error against frame time](out/bench_gems.png)\n\n"
        "![a round diamond: the runtime, Cycles, EEVEE, three.js](out/gems_diamond.png)"
    )


if __name__ == "__main__":
    sys.exit(main())
