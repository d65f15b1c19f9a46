# SPDX-License-Identifier: GPL-3.0-or-later
"""Export-ready data of an image-based jewel: the pass-graph node dict and its pass graph (the
.glb of the imported Blender object is :func:`jewel_mirror.turntable.blender.model.export_glb`).

The pass node (``kind: "image_based"``) is what the pass graph needs to schedule the jewel as
one pass: its textures (the per-view atlas strip, the hull mesh; with the captures strip and
the hull's depth per capture, ``captures``, ``capture_depth``), the capture angles, the blend
mode and steepness, the strip layout and, for the runtime's projective lookups, the capture
camera (:func:`capture_camera`) and the captures strip's layout (``capture_layout``). :func:`passgraph_of` puts it
into the domain pass graph (:mod:`jewel_mirror.domain.passgraph`, schema
``schemas/passgraph.schema.json``): one ``image_based`` pass drawing the jewel's glTF node with
the strip texture into a colour target, and the composition over the mirror video - no
environment cube map, masks or shadows, the captures hold the lighting. The export writes it
as ``jewel.passgraph.json``. glTF carries the mesh with its atlas uv and, as preview material,
the tile nearest to 0 degrees; the same node dict rides along in the object's ``extras``
(``jm_image_based``, with the pass-graph file) so a runtime can find the strip, and
``extras.jewel_mirror.id`` names the node as for a modelled jewel (the id its pass draws).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..domain.errors import JewelError

GROW_PX = 1.0
"""How much larger the runtime draws the hull, capture pixels (:func:`capture_camera`)."""

MODEL_FORMAT = "jewel_mirror.turntable_model"
"""``format`` of a reconstruction folder's ``model.json`` (:func:`~.pipeline.model_json`)."""


@dataclass(frozen=True)
class ImageBasedJewel:
    """A jewel reconstructed from turntable photographs, as ``python -m jewel_mirror turntable``
    writes it: ``folder`` holds ``model.json``, the hull mesh and the view strip. ``name``:
    the jewel's name in a scene (its pass-graph node is ``NAME/capture``); ``node``: the
    ``image_based`` pass node (:func:`pass_node`) of ``model.json``."""

    folder: Path
    name: str
    node: dict


def is_reconstruction(path) -> bool:
    """True for a reconstruction folder (one with ``model.json``) or that ``model.json``."""
    p = Path(path)
    return (p.is_dir() and (p / "model.json").is_file()) or (p.name == "model.json" and p.is_file())


def load_reconstruction(path, name: str | None = None) -> ImageBasedJewel:
    """The :class:`ImageBasedJewel` of a reconstruction folder (or its ``model.json``), checked:
    a readable ``model.json`` of this format with capture angles, a strip layout and the
    mesh and strip files it names. ``name`` (default: the folder's) keeps letters, digits,
    ``_`` and ``-``. A :class:`JewelError` names the field and the file."""
    p = Path(path)
    folder = p.parent if p.name == "model.json" else p
    mpath = folder / "model.json"
    try:
        m = json.loads(mpath.read_text(encoding="utf-8"))
    except OSError as e:
        raise JewelError(
            "jewel",
            str(path),
            "a jewel file or a turntable reconstruction folder " f"with model.json ({e.strerror})",
            str(mpath),
        ) from None
    except ValueError as e:
        raise JewelError("model.json", str(mpath), f"JSON ({e})", str(mpath)) from None
    if not isinstance(m, dict) or m.get("format") != MODEL_FORMAT:
        raise JewelError("model.json.format", m.get("format") if isinstance(m, dict) else m, MODEL_FORMAT, str(mpath))
    node = m.get("pass_node")
    if not isinstance(node, dict) or not node.get("capture_angles"):
        raise JewelError(
            "model.json.pass_node", node, "the image_based pass node with its " "capture angles", str(mpath)
        )
    if not isinstance(m.get("layout"), dict):
        raise JewelError(
            "model.json.layout",
            m.get("layout"),
            "the view strip's layout (a " "reconstruction with textures)",
            str(mpath),
        )
    for key in ("mesh", "strip"):
        f = folder / str(m.get(key, ""))
        if not m.get(key) or not f.is_file():
            raise JewelError(f"model.json.{key}", m.get(key), "a file in the folder", str(f))
    name = folder.resolve().name if name is None else name
    name = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") or "jewel"  # a pass-graph id
    return ImageBasedJewel(folder.resolve(), name, node)


def capture_camera(model) -> dict:
    """The capture camera of the ``views`` ring, as the runtime's projective lookups use it:
    ``intrinsics`` (3x3, pixels, OpenCV: x right, y down, pixel centres at integers),
    ``image_size`` [W, H], ``rig`` (4x4 row-major, millimetres: the jewel at angle 0 in its own
    frame - Blender's axes, Z up - to the camera's OpenCV axes). The view at capture angle
    ``a`` is ``rig @ Rz(a)`` (:func:`~.camera.view_pose` with no tilt). ``grow``: the hull is
    drawn scaled by ``scale`` about ``centre`` (mm), :data:`GROW_PX` capture pixels larger at
    its widest: a GPU draws a pixel whose centre the hull covers, and the outline's pixels
    of a hull carved to the silhouettes' own outline lie half outside it (the silhouettes'
    alpha trims what the growth adds)."""
    from .camera import rig_pose

    K = np.asarray(model.K, float)
    v = np.asarray(model.vertices, float)
    lo, hi = v.min(0), v.max(0)
    half = max(float((hi - lo).max()) / 2, 1e-6)
    px_mm = float(model.camera["distance"]) / max(float(K[0, 0]), 1e-9)  # a pixel at the axis
    return {
        "intrinsics": [[float(x) for x in row] for row in K],
        "image_size": [int(model.background.shape[1]), int(model.background.shape[0])],
        "rig": [[float(x) for x in row] for row in rig_pose(model.camera)],
        "units": "mm",
        "grow": {"centre": [float(c) for c in (lo + hi) / 2], "scale": 1.0 + GROW_PX * px_mm / half},
    }


def pass_node(model, textures: dict | None = None, node_id: str = "image_based") -> dict:
    node = {
        "id": node_id,
        "kind": "image_based",
        "inputs": [],
        "geometry": (textures or {}).get("mesh", "hull.obj"),
        "textures": {"strip": (textures or {}).get("strip", "strip.png")},
        "capture_angles": [float(a) for a in model.angles],
        "axis": [0.0, 0.0, 1.0],
        "blend": model.options.blend,
        "steepness": float(model.options.steepness),
        "layout": model.strip.layout() if model.strip is not None else None,
        "output": "screen",
    }
    captures = getattr(model, "captures", None)
    if captures is not None and (textures or {}).get("captures"):
        node["textures"]["captures"] = textures["captures"]
        if textures.get("capture_depth"):
            node["textures"]["capture_depth"] = textures["capture_depth"]
        node["capture_layout"] = captures.layout()
        node["camera"] = capture_camera(model)
    return node


def passgraph_of(node: dict, name: str = "jewel", screen=(1280, 720)):
    """The pass graph of one image-based jewel from its pass node (:func:`pass_node`, or
    ``model.json``'s ``pass_node``); ``name`` is the glTF node (object) it draws."""
    from ..domain import passgraph as pg
    from ..domain.decomposition import LogEntry

    screen = (int(screen[0]), int(screen[1]))
    strip = pg.Resource(
        f"tex.strip:{name}", "texture", "RGBA8", _strip_size(node), "static", uri=node["textures"]["strip"]
    )
    video = pg.Resource("video.mirror", "video", "RGB8", screen, "live")
    colour = pg.Resource(f"rt.colour:{name}", "target", "RGBA16F", screen, "rendered")
    params = {
        "capture_angles": [pg._q(a) for a in node["capture_angles"]],
        "blend": node["blend"],
        "steepness": pg._q(node["steepness"]),
        "axis": [pg._q(x) for x in node["axis"]],
        "layout": node.get("layout"),
        "geometry": node.get("geometry", ""),
    }
    inputs = [pg.PassInput(strip.id, "views")]
    resources = [strip, video, colour]
    if node["textures"].get("captures") and node.get("camera") and node.get("capture_layout"):
        lay = node["capture_layout"]
        size = (int(lay["tile"][0] * lay["cols"]), int(lay["tile"][1] * lay["rows"]))
        caps = pg.Resource(f"tex.captures:{name}", "texture", "RGBA8", size, "static", uri=node["textures"]["captures"])
        resources.append(caps)
        inputs.append(pg.PassInput(caps.id, "captures"))
        if node["textures"].get("capture_depth"):
            dep = pg.Resource(
                f"tex.capture_depth:{name}", "texture", "RGBA8", size, "static", uri=node["textures"]["capture_depth"]
            )
            resources.append(dep)
            inputs.append(pg.PassInput(dep.id, "capture_depth"))
        params["capture_layout"] = lay
        params["camera"] = {
            k: ([[pg._q(x) for x in row] for row in v] if k in ("intrinsics", "rig") else v)
            for k, v in node["camera"].items()
        }
    passes = [
        pg.Pass(
            f"image_based:{name}",
            "image_based",
            name,
            tuple(inputs),
            (name,),
            "jm_image_based",
            params,
            colour.id,
        ),
        pg.Pass(
            "composite",
            "composite",
            pg.SHARED,
            (pg.PassInput(video.id, "video"), pg.PassInput(colour.id, "colour")),
            (),
            "jm_composite_back_to_front",
            {"layers": [{"colour": colour.id, "mask": None, "branch": name}], "shadows": [], "premultiplied": True},
            pg.SCREEN,
        ),
    ]
    log = [
        LogEntry(
            "image_based",
            (name,),
            "captured lighting: no environment cube map, no "
            "masks, no shadow layers; the two captures nearest the view angle are blended",
        )
    ]
    graph = pg.PassGraph(
        passes=passes,
        resources=sorted(resources, key=lambda r: r.id),
        nodes=[pg.Node(name, name, "other", "image_based")],
        branches=[pg.Branch(name, (name,))],
        log=log,
        screen=screen,
    )
    pg.validate(graph)
    return graph


def _strip_size(node: dict) -> tuple[int, int]:
    lay = node.get("layout") or {"tile": 1, "cols": 1, "rows": 1}
    return int(lay["tile"] * lay["cols"]), int(lay["tile"] * lay["rows"])
