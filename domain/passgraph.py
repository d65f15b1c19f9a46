# SPDX-License-Identifier: GPL-3.0-or-later
"""The pass graph: elementary rendering passes and the resources that link them.

Paper, section 3.2: a pass renders zero or more 3D elements and a background quad whose
compositing shader combines textures, video images or the outputs (FBOs) of earlier passes; its
output is an offscreen target, or the screen for the last pass. The passes and their FBO
dependencies form a graph, built here from a :class:`~.decomposition.Decomposition`:

1. ``environment`` (kind ``environment_cubemap``): the cube map of Fig. 3, centred on the
   mirror; fixed floor, ceiling and side shots, the mirrored live video on ``y-`` and on part of
   ``y+``. Only the faces that some part needs are composed.
2. per unit (a part, or the parts of a merged cycle), back to front:
   ``colour:<unit>`` renders the unit's glTF nodes with the cube map (reflective) and, when it
   refracts, the colour outputs of the units behind it (transparency over the ``y-`` video);
   ``mask:<unit>`` takes its coverage (alpha) into a mask;
3. ``blur:<unit>`` blurs each mask (anti-aliasing, blending with the video; shadows);
4. ``composite`` (to the screen): over the mirror video, the shadows (blurred masks scaled and
   offset about the jewel's anchor), then each unit's colour through its blurred mask, back to
   front.

For the paper's brooch (Fig. 4/5) this is the 8 steps: 1 environment, 2-3-6 the metal (colour,
mask, blur), 4-5-7 the crystal (colour reading the metal's colour, mask, blur), 8 composite.

Serialisation: :func:`to_json` / :func:`from_json` (schema ``schemas/passgraph.schema.json``),
byte-identical output for the same graph, checked by :func:`validate`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .decomposition import (
    CUBE_FACES,
    REFLECTION_FACES,
    TRANSMISSION_FACES,
    Decomposition,
    LogEntry,
    Scene,
    decompose,
)
from .errors import JewelError

FORMAT = "jewel_mirror.passgraph"
VERSION = "1.1.1"
"""1.1.0 added the ``image_based`` pass kind and shading; 1.1.1 its optional capture cameras
(inputs ``captures``, ``capture_depth``, params ``camera``, ``capture_layout``: what a 1.1 reader
may ignore and draw the view strip instead); a reader takes any 1.x up to its own."""
SCHEMA_PATH = Path(__file__).resolve().parent.parent / "schemas" / "passgraph.schema.json"
PASS_KINDS = ("environment_cubemap", "colour", "mask", "blur", "shadow", "composite", "image_based")
"""``shadow`` is reserved (a separate shadow-accumulation pass); 1.x never writes one: as in
the paper's step 8, shadows are layers of the composition (blurred masks, scaled and offset)."""
IMAGE_BASED_BLENDS = ("nearest", "linear", "bezier")
"""``image_based`` passes: a jewel rendered from turntable captures (paper, section 2), its hull
drawn with the two captures nearest the view angle blended; params ``capture_angles`` (deg,
strictly increasing), ``blend`` (one of these), ``steepness``, ``axis``, ``layout`` (built by
:func:`jewel_mirror.turntable.export.passgraph_of`)."""
RESOURCE_KINDS = ("video", "texture", "cubemap", "target", "cubemap_target")
RENDERED = ("target", "cubemap_target")
SHARED = "shared"
"""Branch of the passes every jewel shares (the cube map, the final composition)."""
SCREEN = "screen"
FRAME = {
    "units": "mm",
    "up": [0.0, 0.0, 1.0],
    "view_axis": [0.0, -1.0, 0.0],
    "screen_right": [1.0, 0.0, 0.0],
    "note": "the mirror camera looks along view_axis; view directions d(yaw, pitch) = "
    "Rz(yaw) Rx(pitch) view_axis; depth = p . d",
}


# --------------------------------------------------------------------------------------------
# Data model
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Resource:
    id: str
    kind: str
    """``video`` (live mirror camera), ``texture`` (static image), ``cubemap`` (static cube),
    ``target`` (offscreen 2D render target), ``cubemap_target`` (rendered cube map)."""
    format: str
    size: tuple[int, int]
    """Width, height in pixels (a cube map: one face)."""
    source: str
    """``live``, ``static`` or ``rendered``."""
    uri: str = ""
    """For static textures: the file, relative to the export."""
    faces: tuple[str, ...] = ()
    """For cube maps: the faces present (unused faces are not written)."""
    history: bool = False
    """A rendered target also kept from the previous frame (read as an impostor)."""


@dataclass(frozen=True)
class PassInput:
    resource: str
    role: str
    frame: str = "current"
    """``current``, or ``previous`` for the previous frame's content (needs ``history``)."""


@dataclass
class Pass:
    id: str
    kind: str
    branch: str
    inputs: tuple[PassInput, ...]
    draws: tuple[str, ...]
    """Stable ids of the glTF nodes it draws (the part ids; the glTF node names)."""
    shader: str
    """Compositing shader of the pass's background quad (or the part shader, for colour)."""
    params: dict[str, Any]
    output: str
    """A rendered resource id, or ``screen`` for the last pass."""
    depth: str = ""
    """A depth target it also writes (units in a depth group), or empty."""


@dataclass(frozen=True)
class Node:
    id: str
    jewel: str
    role: str
    shading: str


@dataclass(frozen=True)
class Branch:
    id: str
    jewels: tuple[str, ...]


@dataclass
class PassGraph:
    passes: list[Pass]
    resources: list[Resource]
    nodes: list[Node]
    branches: list[Branch]
    log: list[LogEntry]
    screen: tuple[int, int]
    frame: dict[str, Any] = field(default_factory=lambda: dict(FRAME))
    version: str = VERSION

    def pass_by_id(self, pass_id: str) -> Pass:
        for p in self.passes:
            if p.id == pass_id:
                return p
        raise KeyError(pass_id)

    def resource_by_id(self, resource_id: str) -> Resource:
        for r in self.resources:
            if r.id == resource_id:
                return r
        raise KeyError(resource_id)

    def writer(self) -> dict[str, int]:
        """Resource id -> index of the pass that writes it."""
        out = {p.output: i for i, p in enumerate(self.passes) if p.output != SCREEN}
        out.update({p.depth: i for i, p in enumerate(self.passes) if p.depth})
        return out

    def predecessors(self, pass_id: str) -> list[str]:
        """Passes whose current-frame output this pass reads."""
        writer = self.writer()
        p = self.pass_by_id(pass_id)
        return [self.passes[writer[i.resource]].id for i in p.inputs if i.frame == "current" and i.resource in writer]


def _q(x: float) -> float:
    """Fixed float formatting: 6 significant digits, so output does not depend on noise."""
    return float(f"{float(x):.6g}")


# --------------------------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------------------------
def build_passgraph(scene_or_decomposition: Scene | Decomposition) -> PassGraph:
    """Decompose (if given a scene) and build the pruned pass graph."""
    dec = scene_or_decomposition
    if isinstance(dec, Scene):
        dec = decompose(dec)
    opts = dec.options
    env_opts = opts.environment
    w, h = opts.screen_size
    screen = (int(w), int(h))
    log = list(dec.log)
    resources: dict[str, Resource] = {}
    passes: list[Pass] = []
    units = dec.units

    def add(res: Resource) -> str:
        resources.setdefault(res.id, res)
        return res.id

    video = Resource("video.mirror", "video", opts.video_format, screen, "live")

    # Environment cube map (Fig. 3): only the faces some part needs.
    shadings = {u.shading for u in units}
    faces = set()
    if shadings & {"reflective", "refractive"}:
        faces.update(REFLECTION_FACES)
    if "refractive" in shadings:
        faces.update(TRANSMISSION_FACES)
    elif units and "reflective" in shadings:
        log.append(
            LogEntry(
                "no_transmission",
                tuple(u.id for u in units),
                "no part transmits light: no background inputs, no refraction "
                "shader, cube face y- (the video behind the jewel) not composed",
            )
        )
    faces_sorted = tuple(f for f in CUBE_FACES if f in faces)
    env_id = None
    if not faces:
        if units:
            log.append(
                LogEntry(
                    "environment_unused", (), "nothing reflects or refracts: " "no environment cube map, no live update"
                )
            )
    else:
        live = {f: env_opts.live_fraction(f) for f in faces_sorted if env_opts.live_fraction(f) > 0}
        shots = {
            f: Resource(
                f"env.shot.{f}",
                "texture",
                env_opts.format,
                (env_opts.face_size, env_opts.face_size),
                "static",
                uri=env_opts.shots.format(face=f),
            )
            for f in faces_sorted
            if env_opts.live_fraction(f) < 1.0
        }
        dropped = sorted(f"env.shot.{f}" for f in CUBE_FACES if f not in shots)
        if dropped:
            log.append(
                LogEntry(
                    "unused_resources",
                    tuple(dropped),
                    "fixed shots of faces no part needs or that the live video " "covers entirely are not written",
                )
            )
        size = (env_opts.face_size, env_opts.face_size)
        if not live:
            env_id = add(
                Resource("env.cube", "cubemap", env_opts.format, size, "static", uri=env_opts.shots, faces=faces_sorted)
            )
            log.append(
                LogEntry(
                    "static_environment",
                    ("environment",),
                    "no face the parts need is live: the cube map is a static " "texture, no per-frame update pass",
                )
            )
        else:
            env_id = add(Resource("env.cube", "cubemap_target", env_opts.format, size, "rendered", faces=faces_sorted))
            inputs = [PassInput(add(shots[f]), f"shot:{f}") for f in faces_sorted if f in shots]
            inputs.append(PassInput(add(video), "video"))
            face_params = {
                f: {"live_fraction": _q(live.get(f, 0.0)), "shot": shots[f].id if f in shots else None}
                for f in faces_sorted
            }
            passes.append(
                Pass(
                    "environment",
                    "environment_cubemap",
                    SHARED,
                    tuple(inputs),
                    (),
                    "jm_cubemap_compose",
                    {"faces": face_params, "mirror_video": True},
                    env_id,
                )
            )

    # Per-unit chains.
    colour_rt = {u.id: f"rt.colour:{u.id}" for u in units}
    previous_read = {r for u in units for r in u.reads_previous}
    shadow_units = [u for u in units if opts.shadows and u.casts_shadow]
    if not opts.shadows and units:
        log.append(
            LogEntry("shadows_off", (), "shadows disabled: no shadow layers, no blurred " "masks kept for shadows")
        )
    elif units:
        noshadow = tuple(u.id for u in units if not u.casts_shadow)
        if noshadow:
            log.append(LogEntry("no_shadow_caster", noshadow, "casts no shadow: no shadow layer"))
    blur_on = opts.blur_radius > 0
    if units and not blur_on:
        log.append(LogEntry("blur_radius_zero", (), "blur radius 0: masks used unblurred"))
    masked: list = []
    pruned_masks = []
    for u in units:
        inputs = []
        if u.shading != "opaque":
            inputs.append(PassInput(env_id, "environment"))
        params: dict[str, Any] = {"parts": len(u.parts)}
        if u.shading != "opaque":
            params["env_faces"] = [f for f in faces_sorted if f in REFLECTION_FACES]
        if u.shading == "refractive":
            params["transmission_face"] = TRANSMISSION_FACES[0]
            params["dispersion"] = u.dispersive
            params["background"] = [colour_rt[r] for r in _ordered(u.reads, units)] + [
                colour_rt[r] for r in _ordered(u.reads_previous, units)
            ]
            inputs += [PassInput(colour_rt[r], "background") for r in _ordered(u.reads, units)]
            inputs += [PassInput(colour_rt[r], "background", "previous") for r in _ordered(u.reads_previous, units)]
        shader = f"jm_colour_{u.shading}" + ("_dispersive" if u.shading == "refractive" and u.dispersive else "")
        out = add(
            Resource(colour_rt[u.id], "target", opts.colour_format, screen, "rendered", history=u.id in previous_read)
        )
        depth_rt = ""
        if u.depth_group is not None:
            depth_rt = add(Resource(f"rt.depth:{u.id}", "target", "D32F", screen, "rendered"))
        passes.append(Pass(f"colour:{u.id}", "colour", u.branch, tuple(inputs), u.parts, shader, params, out, depth_rt))
        needs_mask = u.video_edge or (opts.shadows and u.casts_shadow)
        if not needs_mask:
            pruned_masks.append(u.id)
            continue
        mask = add(Resource(f"rt.mask:{u.id}", "target", opts.mask_format, screen, "rendered"))
        passes.append(
            Pass(
                f"mask:{u.id}",
                "mask",
                u.branch,
                (PassInput(out, "coverage"),),
                (),
                "jm_mask_from_alpha",
                {"threshold": 0.0},
                mask,
            )
        )
        masked.append((u, mask))
    if pruned_masks:
        log.append(
            LogEntry(
                "no_video_edge",
                tuple(pruned_masks),
                "no edge against the video and no shadow: no mask, no blur; the "
                "composition uses the colour's own alpha",
            )
        )
    soft: dict[str, str] = {}
    for u, mask in masked:
        if not blur_on:
            soft[u.id] = mask
            continue
        out = add(Resource(f"rt.blur:{u.id}", "target", opts.mask_format, screen, "rendered"))
        passes.append(
            Pass(
                f"blur:{u.id}",
                "blur",
                u.branch,
                (PassInput(mask, "mask"),),
                (),
                "jm_blur_gaussian",
                {"radius_px": _q(opts.blur_radius), "separable": True},
                out,
            )
        )
        soft[u.id] = out

    # Final composition, back to front over the video.
    if units:
        shadows = [
            {
                "mask": soft[u.id],
                "anchor": u.branch,
                "strength": _q(opts.shadow_strength),
                "scale": _q(opts.shadow_scale),
                "offset": [_q(opts.shadow_offset[0]), _q(opts.shadow_offset[1])],
            }
            for u in shadow_units
        ]
        layers = [
            {"colour": colour_rt[u.id], "mask": soft.get(u.id) if u.video_edge else None, "branch": u.branch}
            for u in units
        ]
        for layer, u in zip(layers, units):
            if u.depth_group is not None:
                layer["depth"] = f"rt.depth:{u.id}"
                layer["depth_group"] = u.depth_group
        inputs = [PassInput(add(video), "video")]
        seen = set()
        for entry in shadows:
            if entry["mask"] not in seen:
                seen.add(entry["mask"])
                inputs.append(PassInput(entry["mask"], "mask"))
        for layer in layers:
            inputs.append(PassInput(layer["colour"], "colour"))
            if layer.get("depth"):
                inputs.append(PassInput(layer["depth"], "depth"))
            if layer["mask"] and layer["mask"] not in seen:
                seen.add(layer["mask"])
                inputs.append(PassInput(layer["mask"], "mask"))
        params = {"layers": layers, "shadows": shadows, "premultiplied": True}
        passes.append(
            Pass("composite", "composite", SHARED, tuple(inputs), (), "jm_composite_back_to_front", params, SCREEN)
        )

    # Unused resources are not written: keep only what some pass reads or writes.
    used = (
        {i.resource for p in passes for i in p.inputs}
        | {p.output for p in passes}
        | {p.depth for p in passes if p.depth}
    )
    unused = sorted(set(resources) - used)
    if unused:  # pragma: no cover - resources are only added where referenced
        log.append(LogEntry("unused_resources", tuple(unused), "referenced by no pass"))
    nodes = sorted(
        (Node(pid, _jewel_of(pid, dec), _role_of(pid, dec), dec.shading[pid]) for u in units for pid in u.parts),
        key=lambda n: n.id,
    )
    graph = PassGraph(
        passes=passes,
        resources=sorted((r for r in resources.values() if r.id in used), key=lambda r: r.id),
        nodes=nodes,
        branches=[Branch(b, js) for b, js in sorted(dec.branches.items())],
        log=log,
        screen=screen,
    )
    validate(graph)
    return graph


def _ordered(unit_ids, units) -> list[str]:
    wanted = set(unit_ids)
    return [u.id for u in units if u.id in wanted]


def _jewel_of(pid: str, dec: Decomposition) -> str:
    return dec.jewel_of[pid]


def _role_of(pid: str, dec: Decomposition) -> str:
    return dec.role_of[pid]


def export_log(graph: PassGraph) -> list[str]:
    """The decisions, one line each: ``rule: subjects: detail``."""
    lines = []
    for e in graph.log:
        subjects = (
            ", ".join(e.subjects)
            if len(e.subjects) <= 8
            else ", ".join(e.subjects[:8]) + f", ... ({len(e.subjects)} in all)"
        )
        lines.append(f"{e.rule}: {subjects}: {e.detail}" if subjects else f"{e.rule}: {e.detail}")
    return lines


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------
def readable_version(version) -> bool:
    """True for a semantic version this reader understands: same major, minor not newer."""
    try:
        major, minor, _patch = (int(x) for x in str(version).split("."))
    except ValueError:
        return False
    ours = tuple(int(x) for x in VERSION.split(".")[:2])
    return major == ours[0] and minor <= ours[1]


def validate(graph: PassGraph) -> None:
    """Raise :class:`JewelError` on a malformed graph: duplicate id, dangling input, cycle,
    passes out of topological order, unknown node, unused or unwritten resource."""
    if not readable_version(graph.version):
        raise JewelError("version", graph.version, f"a pass graph version 1.x no newer than {VERSION}")
    for what, items in (
        ("nodes", graph.nodes),
        ("resources", graph.resources),
        ("passes", graph.passes),
        ("branches", graph.branches),
    ):
        seen: set[str] = set()
        for i, item in enumerate(items):
            if item.id in seen:
                raise JewelError(f"{what}[{i}].id", item.id, f"an id used by no other {what[:-1]}")
            seen.add(item.id)
    res = {r.id: r for r in graph.resources}
    nodes = {n.id for n in graph.nodes}
    branches = {b.id for b in graph.branches} | {SHARED}
    for r in graph.resources:
        if r.kind not in RESOURCE_KINDS:
            raise JewelError(f"resources[{r.id}].kind", r.kind, f"one of {RESOURCE_KINDS}")
    writer: dict[str, int] = {}
    screens = []
    for i, p in enumerate(graph.passes):
        where = f"passes[{i}]"
        if p.kind not in PASS_KINDS:
            raise JewelError(f"{where}.kind", p.kind, f"one of {PASS_KINDS}")
        if p.branch not in branches:
            raise JewelError(f"{where}.branch", p.branch, "a listed branch or 'shared'")
        if p.output == SCREEN:
            screens.append(i)
        elif p.output not in res:
            raise JewelError(f"{where}.output", p.output, "a listed resource or 'screen'")
        elif res[p.output].kind not in RENDERED:
            raise JewelError(f"{where}.output", p.output, "a render target (not a texture/video)")
        elif p.output in writer:
            raise JewelError(
                f"{where}.output", p.output, f"a target no other pass writes (also {graph.passes[writer[p.output]].id})"
            )
        else:
            writer[p.output] = i
        if p.depth:
            if p.depth not in res or res[p.depth].kind != "target":
                raise JewelError(f"{where}.depth", p.depth, "a listed render target")
            if p.depth in writer:
                raise JewelError(f"{where}.depth", p.depth, "a target no other pass writes")
            writer[p.depth] = i
        for j, node in enumerate(p.draws):
            if node not in nodes:
                raise JewelError(f"{where}.draws[{j}]", node, "the id of a listed glTF node")
        if p.kind == "image_based":
            angles = p.params.get("capture_angles")
            if not isinstance(angles, list) or not angles or any(b <= a for a, b in zip(angles, angles[1:])):
                raise JewelError(
                    f"{where}.params.capture_angles", angles, "a non-empty list of strictly increasing angles (degrees)"
                )
            if p.params.get("blend") not in IMAGE_BASED_BLENDS:
                raise JewelError(f"{where}.params.blend", p.params.get("blend"), f"one of {IMAGE_BASED_BLENDS}")
    if graph.passes and screens != [len(graph.passes) - 1]:
        raise JewelError(
            "passes", [graph.passes[i].id for i in screens], "exactly one pass drawing to the screen, the last one"
        )
    # Inputs: exist, are written, read after they are written (or from the previous frame).
    edges: dict[int, set[int]] = {i: set() for i in range(len(graph.passes))}
    order_error = None
    for i, p in enumerate(graph.passes):
        for j, inp in enumerate(p.inputs):
            where = f"passes[{i}].inputs[{j}]"
            if inp.resource not in res:
                raise JewelError(where, inp.resource, "a listed resource (dangling input)")
            r = res[inp.resource]
            if inp.frame not in ("current", "previous"):
                raise JewelError(f"{where}.frame", inp.frame, "'current' or 'previous'")
            if r.kind in RENDERED:
                if inp.resource not in writer:
                    raise JewelError(where, inp.resource, "a target written by some pass " "(dangling input)")
                if inp.frame == "previous":
                    if not r.history:
                        raise JewelError(
                            where, inp.resource, "a target with history=true " "to read its previous frame"
                        )
                    continue
                w = writer[inp.resource]
                edges[w].add(i)
                if w >= i and order_error is None:
                    order_error = JewelError(
                        where,
                        inp.resource,
                        f"a target written by an " f"earlier pass (topological order), not by " f"{graph.passes[w].id}",
                    )
            elif inp.frame == "previous":
                raise JewelError(f"{where}.frame", inp.frame, "'current' for a texture or video")
    cycle = _find_cycle(edges)
    if cycle:
        raise JewelError("passes", [graph.passes[i].id for i in cycle], "an acyclic pass graph")
    if order_error:
        raise order_error
    used = {i.resource for p in graph.passes for i in p.inputs} | set(writer)
    for r in graph.resources:
        if r.id not in used:
            raise JewelError(f"resources[{r.id}]", r.id, "a resource some pass reads or writes")
    for i, p in enumerate(graph.passes):
        if p.kind == "composite":
            names = {x.resource for x in p.inputs}
            for k, layer in enumerate(p.params.get("layers", [])):
                for key in ("colour", "mask", "depth"):
                    if layer.get(key) is not None and layer[key] not in names:
                        raise JewelError(
                            f"passes[{i}].params.layers[{k}].{key}", layer[key], "one of the pass's inputs"
                        )


def _find_cycle(edges: dict[int, set[int]]) -> list[int]:
    """A cycle of the directed graph (as a list of vertices), or []."""
    colour = {v: 0 for v in edges}
    parent: dict[int, int] = {}
    for root in sorted(edges):
        if colour[root]:
            continue
        stack = [(root, iter(sorted(edges[root])))]
        colour[root] = 1
        while stack:
            v, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                colour[v] = 2
                stack.pop()
            elif colour[nxt] == 0:
                colour[nxt] = 1
                parent[nxt] = v
                stack.append((nxt, iter(sorted(edges[nxt]))))
            elif colour[nxt] == 1:
                cycle = [v]
                while cycle[-1] != nxt:
                    cycle.append(parent[cycle[-1]])
                return cycle[::-1]
    return []


# --------------------------------------------------------------------------------------------
# JSON
# --------------------------------------------------------------------------------------------
def to_dict(graph: PassGraph) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": graph.version,
        "frame": graph.frame,
        "screen": list(graph.screen),
        "branches": [{"id": b.id, "jewels": list(b.jewels)} for b in graph.branches],
        "nodes": [{"id": n.id, "jewel": n.jewel, "role": n.role, "shading": n.shading} for n in graph.nodes],
        "resources": [
            {
                "id": r.id,
                "kind": r.kind,
                "format": r.format,
                "size": list(r.size),
                "source": r.source,
                "uri": r.uri,
                "faces": list(r.faces),
                "history": r.history,
            }
            for r in graph.resources
        ],
        "passes": [
            {
                "id": p.id,
                "kind": p.kind,
                "branch": p.branch,
                "inputs": [{"resource": i.resource, "role": i.role, "frame": i.frame} for i in p.inputs],
                "draws": list(p.draws),
                "shader": p.shader,
                "params": p.params,
                "output": p.output,
                "depth": p.depth,
            }
            for p in graph.passes
        ],
        "log": [{"rule": e.rule, "subjects": list(e.subjects), "detail": e.detail} for e in graph.log],
    }


def _check_floats(value, path="") -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise JewelError(path or "graph", value, "a finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_floats(v, f"{path}.{k}" if path else k)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_floats(v, f"{path}[{i}]")


def to_json(graph: PassGraph, validated: bool = False) -> str:
    """Deterministic JSON: sorted keys, passes in topological order, resources and nodes by id,
    no timestamps, floats as built (6 significant digits), LF line ends.

    Laid out one entry per line (:func:`_lines`): each top-level key on its line, and each
    element of a top-level list (a pass, a resource, a node, a log entry) on its own.

    The graph is checked (:func:`validate`) first unless the caller says it just was
    (``validated=True``: e.g. the export, for the graph :func:`build_passgraph` returned
    unchanged). A non-finite number is a :class:`JewelError` naming its path."""
    if not validated:
        validate(graph)
    data = to_dict(graph)
    try:
        return _lines(data)
    except ValueError:  # NaN or infinity somewhere (allow_nan=False): say where
        _check_floats(data)
        raise


_ENCODER = json.JSONEncoder(sort_keys=True, ensure_ascii=True, allow_nan=False, separators=(", ", ": "))


def _lines(data: dict) -> str:
    """``data`` (a JSON object) as JSON text, one entry per line: ``json.dumps`` with an indent
    runs Python's pure encoder (a 1000-stone graph: 7 ms); this encodes each line with the C
    encoder (about 2x faster) and keeps a file one can read and diff pass by pass."""
    encode = _ENCODER.encode
    out = []
    for key in sorted(data):
        value = data[key]
        if isinstance(value, list) and value:
            items = ",\n  ".join(map(encode, value))
            out.append(f" {encode(key)}: [\n  {items}\n ]")
        else:
            out.append(f" {encode(key)}: {encode(value)}")
    return "{\n" + ",\n".join(out) + "\n}\n"


_SCHEMA = None


def schema() -> dict[str, Any]:
    global _SCHEMA
    if _SCHEMA is None:
        _SCHEMA = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    return _SCHEMA


def check_schema(data: Any) -> None:
    """Raise :class:`JewelError` for the first schema violation (deepest path first)."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema())
    errors = sorted(validator.iter_errors(data), key=lambda e: (list(e.absolute_path), e.message))
    if errors:
        e = errors[0]
        path = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e.absolute_path)
        raise JewelError(
            path.lstrip(".") or "graph",
            e.instance if not isinstance(e.instance, (dict, list)) else type(e.instance).__name__,
            f"valid per passgraph schema {VERSION}: {e.message}",
        )


def from_dict(data: Any) -> PassGraph:
    check_schema(data)
    graph = PassGraph(
        passes=[
            Pass(
                p["id"],
                p["kind"],
                p["branch"],
                tuple(PassInput(i["resource"], i["role"], i["frame"]) for i in p["inputs"]),
                tuple(p["draws"]),
                p["shader"],
                p["params"],
                p["output"],
                p["depth"],
            )
            for p in data["passes"]
        ],
        resources=[
            Resource(
                r["id"],
                r["kind"],
                r["format"],
                tuple(r["size"]),
                r["source"],
                r["uri"],
                tuple(r["faces"]),
                r["history"],
            )
            for r in data["resources"]
        ],
        nodes=[Node(n["id"], n["jewel"], n["role"], n["shading"]) for n in data["nodes"]],
        branches=[Branch(b["id"], tuple(b["jewels"])) for b in data["branches"]],
        log=[LogEntry(e["rule"], tuple(e["subjects"]), e["detail"]) for e in data["log"]],
        screen=tuple(data["screen"]),
        frame=data["frame"],
        version=data["version"],
    )
    validate(graph)
    return graph


def from_json(text: str) -> PassGraph:
    """Parse, check against the schema, validate; ``from_json(to_json(g)) == g``."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise JewelError("graph", f"line {exc.lineno} column {exc.colno}", f"JSON text ({exc.msg})") from None
    return from_dict(data)
