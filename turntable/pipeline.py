# SPDX-License-Identifier: GPL-3.0-or-later
"""The turntable pipeline, stage by stage, with a progress callback ``progress(stage, message)``.

Stages: ``load`` -> ``intrinsics`` -> ``silhouettes`` -> ``refine`` -> ``hull`` -> ``atlas`` ->
``textures``; :func:`write_model_files` then writes ``hull.obj`` (with atlas uv), ``strip.png``
(per-view atlas tiles), ``captures.png`` and ``capture_depth.png`` (the captures and the hull's
depth, a tile per view), ``silhouettes.png``, ``model.json`` (angles, intrinsics, rig,
layout, blend mode, the image-based pass node) and ``jewel.passgraph.json`` (the domain pass
graph with that node as an ``image_based`` pass drawing the glTF node ``jewel``), all or
nothing. The capture's tilted views (a second rotation axis, :mod:`.capture`) carve the hull
with its ring; everything else uses the ring.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..domain.errors import JewelError
from . import calibration as jcal
from . import capture as jcap
from . import hull as jhull
from . import silhouettes as jsil
from . import textures as jtex


@dataclass
class Options:
    resolution: int = 64
    triangles: int = 5000
    atlas_size: int = 256
    refine: bool = True
    blend: str = "bezier"
    steepness: float = 4.0
    segment: jsil.SegmentParams = field(default_factory=jsil.SegmentParams)
    textures: bool = True
    carving: str = "subpixel"  # or "footprint", "centre" (hull.CARVINGS; centre: not covering)
    guard_px: float = 0.0  # subpixel carving: surface this far outside the outline (px)
    see_through: bool = True  # one backdrop: fill holes that look like a transparent stone


@dataclass
class Model:
    angles: np.ndarray
    K: np.ndarray
    camera: dict
    Ps: np.ndarray
    images: list
    background: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    strip: jtex.Strip | None
    silhouettes: list
    bad_views: dict
    notes: list
    coverage: np.ndarray
    timings: dict
    options: Options
    volume: dict
    captures: jtex.CaptureStrip | None = None

    def pass_node(self, textures: dict | None = None) -> dict:
        from .export import pass_node

        return pass_node(self, textures)


def _noop(stage, message):
    pass


def reconstruct(cap: jcap.Capture | str | Path, options: Options | None = None, progress=_noop) -> Model:
    o = options or Options()
    timings = {}
    t0 = time.perf_counter()
    if not isinstance(cap, jcap.Capture):
        progress("load", f"reading {cap}")
        cap = jcap.load(cap)
    progress(
        "load", f"{len(cap.angles)} views {cap.angles[0]:g}..{cap.angles[-1]:g} deg, " f"{cap.size[0]}x{cap.size[1]} px"
    )
    K, how = jcal.intrinsics(cap)
    progress("intrinsics", f"fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} cx {K[0, 2]:.1f} cy {K[1, 2]:.1f} ({how})")
    timings["intrinsics"] = time.perf_counter() - t0
    t = time.perf_counter()
    sils, seg_notes = _silhouettes(cap, o)
    for n in seg_notes:
        progress("silhouettes", n)
    flags = jsil.check_views(sils)
    bad = {i: r for i, r in enumerate(flags) if r}
    for i, r in bad.items():
        progress("silhouettes", f"view {cap.files[i]} ({cap.angles[i]:g} deg) left out of the carving: {r}")
    good = [i for i in range(len(sils)) if i not in bad]
    if len(good) < 2:
        raise JewelError(
            "views",
            f"{len(good)} usable silhouettes",
            "at least 2 views that segment " "against the background",
            str(cap.folder / jcap.MANIFEST),
        )
    border = [cap.files[i] for i in good if jsil.touches_border(sils[i])]
    progress(
        "silhouettes",
        f"{len(good)} usable, mean area {np.mean([sils[i].sum() for i in good]):.0f} px"
        + (f"; {len(border)} touch the border (kept: outside the image is unknown)" if border else ""),
    )
    timings["silhouettes"] = time.perf_counter() - t
    camera = dict(cap.camera)
    angles_g = cap.angles[good]
    sils_g = [sils[i] for i in good]
    t = time.perf_counter()
    volume = cap.volume or jhull.auto_volume(sils_g, K, camera, angles_g)
    if o.refine and len(good) >= 3:
        camera, before, after = jcal.refine_camera(sils_g, K, camera, angles_g, volume)
        progress(
            "refine",
            f"silhouette mismatch {before:.4f} -> {after:.4f} (elevation "
            f"{camera['elevation']:.2f} deg, offset {camera.get('offset', [0, 0])[0]:.3f},"
            f"{camera.get('offset', [0, 0])[1]:.3f} mm, roll {camera.get('roll', 0):.2f} deg)",
        )
        if cap.volume is None:
            volume = jhull.auto_volume(sils_g, K, camera, angles_g)
    else:
        progress("refine", "skipped")
    timings["refine"] = time.perf_counter() - t
    t = time.perf_counter()
    Ps = jcal.projections(K, camera, cap.angles)
    carve_sils, carve_Ps = sils_g, list(Ps[good])
    if cap.tilted:  # the second axis: more silhouettes for the hull, nothing else
        t_sils = jsil.segment_all([img for _, _, img, _ in cap.tilted], cap.background, o.segment)
        t_flags = jsil.check_views(t_sils)
        for (a, tilt, _, name), r in zip(cap.tilted, t_flags):
            if r:
                progress(
                    "silhouettes", f"tilted view {name} ({a:g} deg, tilt {tilt:g}) left out " f"of the carving: {r}"
                )
        use = [k for k, r in enumerate(t_flags) if not r]
        carve_sils = sils_g + [t_sils[k] for k in use]
        carve_Ps += list(jcal.projections(K, camera, [cap.tilted[k][0] for k in use], [cap.tilted[k][1] for k in use]))
        progress(
            "hull",
            f"{len(use)} tilted views carve too (tilts "
            f"{', '.join(f'{x:g}' for x in sorted({cap.tilted[k][1] for k in use}))} deg)",
        )
    res = jhull.reconstruct(
        carve_sils, np.asarray(carve_Ps), volume, o.resolution, o.triangles, carving=o.carving, guard_px=o.guard_px
    )
    for n in res.notes:
        progress("hull", n)
    progress(
        "hull",
        f"{len(res.vertices)} vertices, {len(res.faces)} triangles, silhouette coverage "
        f"min {100 * res.coverage.min():.1f}%",
    )
    timings["hull"] = time.perf_counter() - t
    uv = strip = captures = None
    v, f = res.vertices, res.faces
    if o.textures:
        t = time.perf_counter()
        v, f, uv = jhull.atlas(res.vertices, res.faces, o.atlas_size)
        progress("atlas", f"xatlas: {len(v)} vertices, {o.atlas_size}x{o.atlas_size} texels per view")
        timings["atlas"] = time.perf_counter() - t
        t = time.perf_counter()
        # the silhouettes as the strip's alpha (a view left out of the carving stays opaque)
        alpha = [np.ones_like(s) if i in bad else s for i, s in enumerate(sils)]
        strip = jtex.project_views(v, f, uv, cap.images, Ps, o.atlas_size, alpha)
        progress("textures", f"strip {strip.cols}x{strip.rows} tiles of {strip.tile} px")
        captures = jtex.capture_strip(cap.images, alpha, Ps, v, f, cap.background)
        tw, th = captures.tile
        progress("textures", f"captures {captures.cols}x{captures.rows} tiles of {tw}x{th} px (the runtime's lookups)")
        timings["textures"] = time.perf_counter() - t
    return Model(
        cap.angles,
        K,
        camera,
        Ps,
        cap.images,
        cap.background,
        v,
        f,
        uv,
        strip,
        sils,
        bad,
        seg_notes + res.notes,
        res.coverage,
        timings,
        o,
        volume,
        captures,
    )


def _silhouettes(cap: jcap.Capture, o: Options) -> tuple[list, list[str]]:
    """The views' silhouettes and what to say about them: with a second backdrop by
    triangulation matting; with one, holes through transparent stones filled
    (:func:`~.silhouettes.fill_see_through`), naming the views where that was uncertain."""
    if cap.second is not None:
        bg2, images2 = cap.second
        sils = [jsil.segment_matted(a, cap.background, b, bg2, o.segment) for a, b in zip(cap.images, images2)]
        return sils, ["two backdrops: silhouettes from each pixel's opacity (triangulation matting)"]
    sils = jsil.segment_all(cap.images, cap.background, o.segment)
    if not o.see_through:
        return sils, []
    filled, uncertain = [], []
    for k, img in enumerate(cap.images):
        sils[k], n, unsure = jsil.fill_see_through(sils[k], img, cap.background, o.segment)
        if n:
            filled.append(n)
        if unsure:
            uncertain.append(f"{cap.files[k]} ({cap.angles[k]:g} deg)")
    notes = []
    if filled:
        notes.append(
            f"{len(filled)} views: silhouettes kept where the backdrop may show through a stone (holes "
            f"and faint differences inside the outline: {int(np.sum(filled))} px in all)"
        )
    if uncertain:
        notes.append(
            "uncertain silhouettes (a hole inside the outline that may be a clear stone or the open "
            f"backdrop; left open: a second backdrop tells) in {len(uncertain)} views: " + ", ".join(uncertain)
        )
    return sils, notes


def obj_text(vertices, faces, uv=None) -> str:
    lines = ["# jewel_mirror turntable visual hull, millimetres"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    if uv is not None:
        lines += [f"vt {u:.6f} {w:.6f}" for u, w in uv]
        lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in faces]
    else:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def model_json(m: Model) -> dict:
    from .export import MODEL_FORMAT

    return {
        "format": MODEL_FORMAT,
        "version": 1,
        "units": "mm",
        "angles": [float(a) for a in m.angles],
        "intrinsics": {"fx": m.K[0, 0], "fy": m.K[1, 1], "cx": m.K[0, 2], "cy": m.K[1, 2]},
        "image_size": [int(m.background.shape[1]), int(m.background.shape[0])],
        "camera": m.camera,
        "mesh": "hull.obj",
        "strip": "strip.png",
        "layout": m.strip.layout() if m.strip else None,
        "blend": m.options.blend,
        "steepness": m.options.steepness,
        "resolution": m.options.resolution,
        "volume": m.volume,
        "bad_views": {str(k): v for k, v in m.bad_views.items()},
        "coverage_min": float(m.coverage.min()),
        "notes": m.notes,
        "pass_node": m.pass_node(_texture_files(m)),
    }


def _texture_files(m: Model) -> dict:
    files = {"strip": "strip.png", "mesh": "hull.obj"}
    if m.captures is not None:
        files["captures"] = "captures.png"
        if m.captures.depth is not None:
            files["capture_depth"] = "capture_depth.png"
    return files


class Staging:
    """Files written into a hidden temporary folder beside ``out`` and moved into ``out`` only
    by :meth:`commit`; on failure nothing of them is left."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.dir = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.", dir=self.out.parent))

    def path(self, name: str) -> Path:
        return self.dir / name

    def commit(self) -> list[Path]:
        self.out.mkdir(parents=True, exist_ok=True)
        done = []
        for p in sorted(self.dir.iterdir()):
            os.replace(p, self.out / p.name)
            done.append(self.out / p.name)
        self.discard()
        return done

    def discard(self):
        shutil.rmtree(self.dir, ignore_errors=True)


def write_model_files(m: Model, st: Staging) -> None:
    from .capture import write_image

    st.path("hull.obj").write_text(obj_text(m.vertices, m.faces, m.uv), encoding="utf-8")
    if m.strip is not None:
        write_image(st.path("strip.png"), m.strip.image)
    if m.captures is not None:
        write_image(st.path("captures.png"), m.captures.image)
        if m.captures.depth is not None:
            write_image(st.path("capture_depth.png"), np.repeat(m.captures.depth[:, :, None], 3, axis=2))
    sil = np.concatenate([s.astype(np.uint8) * 255 for s in m.silhouettes], axis=1)
    write_image(st.path("silhouettes.png"), np.repeat(sil[:, :, None], 3, axis=2))
    st.path("model.json").write_text(json.dumps(model_json(m), indent=1, default=float), encoding="utf-8")
    from ..domain.passgraph import to_json
    from .export import passgraph_of

    st.path("jewel.passgraph.json").write_text(
        to_json(passgraph_of(model_json(m)["pass_node"], "jewel")), encoding="utf-8"
    )


def export_preview(st: Staging) -> None:
    """The staged model's Blender scene and jewel.glb, built by Blender in a child process (bpy
    and pymeshlab bundle clashing native libraries); RuntimeError with Blender's output if not."""
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "jewel_mirror.turntable.blender.preview", str(st.dir)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0 or not st.path("jewel.glb").is_file():
        raise RuntimeError("preview export failed:\n" + r.stderr[-2000:])
