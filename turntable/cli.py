# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror turntable CAPTURE_DIR --out DIR``: reconstruct an image-based jewel.

Writes into DIR: ``hull.obj`` (visual hull, mm, atlas uv), ``strip.png`` (each view projected
into the atlas, tiles in angle order), ``captures.png`` and ``capture_depth.png`` (the captures
cropped, one tile per view, and the hull's depth in them: the runtime's projective lookups),
``silhouettes.png``, ``model.json`` (angles, intrinsics,
refined rig, strip layout, blend mode, the ``image_based`` pass node), ``jewel.passgraph.json``
(the pass graph drawing the glTF node ``jewel`` with an ``image_based`` pass) and, unless
``--no-blender``, ``jewel.glb`` and ``jewel.blend`` with the "JM Image-Based" material ready to
preview. One line per stage on stderr. Outputs are staged in a hidden folder beside DIR and
moved in only when everything succeeded: on a bad capture (message naming the file, exit 2)
nothing is written. See :mod:`jewel_mirror.turntable.capture` for the folder layout.
"""

from __future__ import annotations

import argparse
import sys
import time

from ..domain.errors import JewelError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("capture", help="capture folder with manifest.json")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--resolution", type=int, default=64, help="voxels along the longest side (default 64)")
    parser.add_argument(
        "--carving",
        choices=["subpixel", "footprint", "centre"],
        default="subpixel",
        help="subpixel: signed-distance field, surface on the outline (default); footprint: "
        "voxel bounding spheres (looser); centre: centre test (not covering)",
    )
    parser.add_argument("--triangles", type=int, default=5000, help="triangle budget (default 5000)")
    parser.add_argument("--atlas", type=int, default=256, help="atlas texels per view tile (default 256)")
    parser.add_argument("--blend", choices=["nearest", "linear", "bezier"], default="bezier")
    parser.add_argument("--steepness", type=float, default=4.0, help="Bezier steepness per grey level")
    parser.add_argument(
        "--no-refine", action="store_true", help="keep the rig of the manifest (no silhouette-mismatch refinement)"
    )
    parser.add_argument("--no-blender", action="store_true", help="skip jewel.glb / jewel.blend")
    parser.add_argument("--threshold", type=float, default=0.08, help="segmentation threshold (0..1)")


def run(args) -> int:
    from . import pipeline
    from .silhouettes import SegmentParams

    for name, low in (("resolution", 8), ("triangles", 12), ("atlas", 16)):
        if getattr(args, name) < low:
            raise JewelError(f"--{name}", getattr(args, name), f"at least {low}")
    t0 = time.perf_counter()

    def progress(stage, message):
        print(f"[{time.perf_counter() - t0:6.1f}s] {stage}: {message}", file=sys.stderr, flush=True)

    opts = pipeline.Options(
        resolution=args.resolution,
        triangles=args.triangles,
        atlas_size=args.atlas,
        refine=not args.no_refine,
        blend=args.blend,
        steepness=args.steepness,
        carving=args.carving,
        segment=SegmentParams(threshold=args.threshold),
    )
    model = pipeline.reconstruct(args.capture, opts, progress)
    st = pipeline.Staging(args.out)
    try:
        pipeline.write_model_files(model, st)
        if not args.no_blender:
            progress("blender", "building the preview scene")
            pipeline.export_preview(st)
        done = st.commit()
    except BaseException:
        st.discard()
        raise
    for p in done:
        progress("write", str(p))
    print(f"{args.out}: {len(model.faces)} triangles, {len(model.angles)} views")
    return 0
