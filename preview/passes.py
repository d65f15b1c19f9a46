# SPDX-License-Identifier: GPL-3.0-or-later
"""The pass graph, read as what Blender must do (Blender-free).

Mapping of the pass graph (``domain/passgraph.py``) onto Blender's machinery:

=====================  ============================================================================
pass kind              Blender
=====================  ============================================================================
``environment``        the World: an equirectangular image composed from the fixed shots and the
                       mirrored live frame (:mod:`.environment`), rebuilt per frame in a
                       ``frame_change_pre`` handler when a live face is needed; built once when
                       the graph's cube map is static; no world image when the graph has none.
``colour:<unit>``      a view layer ``JM colour:<unit>``: the unit's collection renders, the units
                       it reads (``params.background``, behind it) are in the layer as well
                       (Cycles: *indirect only*, seen only through the stone; EEVEE: visible, their
                       pixels are cut by the mask), every other unit's collection is excluded.
                       Film transparent.
``image_based:<unit>`` a colour view layer as above drawing the reconstructed jewel, whose
                       "JM Image-Based" material blends the two captures nearest the view angle
                       (its lighting is the captures': no environment, mask or shadow).
``mask:<unit>``        the colour layer's *Alpha* output when that layer holds only the unit
                       (or Cycles with indirect-only backgrounds); otherwise a view layer
                       ``JM mask:<unit>`` with a flat emission override and few samples.
``blur:<unit>``        a compositor *Blur* node (Gaussian, ``radius_px`` scaled from the graph's
                       screen size to the video's).
``composite``          compositor nodes: the mirrored video image, shadow layers (blurred mask ->
                       *Transform* (scale about the jewel's anchor, offset; set per frame) ->
                       darkens the video by ``strength``), then each layer back to front: its
                       colour (un-premultiplied) mixed in through its blurred mask (or its own
                       alpha when the graph gave it no mask), into the Composite node.
                       Layers of a depth group (and, with several jewels, every layer) form a
                       *z-scope* composed per pixel by depth, see below.
=====================  ============================================================================

Depth (per-pixel order). The graph orders units back to front, except units occluding each
other mutually (a ``depth_group``: interpenetrating parts), which the runtime orders per pixel
with their ``rt.depth`` targets. The preview does the same with Blender's Z passes. A *z-scope*
is a run of composite layers ordered per pixel: a depth group's layers (each layer its own
*z-key*), and, with several jewels (independent branches whose order on screen changes with
their anchors), all layers, the z-key of a layer then being its jewel (its unit inside a depth
group). The scope's colour view layers render ``use_pass_z``, and each layer ``L`` (straight
colour ``S``, blurred mask ``m``, depth ``z``, z-key ``k``) is mixed into the picture with

    front = z < Z_o ;  t = m * (front ? 1 : 1 - C_o) ;  picture = mix(picture, S, t)

where ``C_o`` (union ``1 - prod(1 - C)``) and ``Z_o`` (minimum) are the coverage and nearest
depth accumulated so far by the scope's layers of *other* z-keys: a layer in front is drawn
over them, a layer behind shows only where they do not cover; layers of one z-key (one jewel's
own parts) keep the graph's order. Exact for opaque coverage; at soft edges a layer behind
mixes with the picture rather than with what lies behind alone. Outside z-scopes the order is
the graph's.

Extra passes of the preview (not in the domain graph 1.x, added here with the same shape):
``cloth_recolour`` (hue/saturation on the video through the tracked region's mask) and
``texture_overlay`` (an RGBA texture warped onto the tracked region by the anchors'
homography), both read the video and feed the composite's background.

Left out, each with a log line: the per-frame environment rebuild when nothing reflects; the
shadow layers when shadows are off; the colour/mask/blur passes of units hidden in every
rendered frame (anchor lost or outside the picture).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from ..domain.passgraph import PassGraph


@dataclass
class LayerPlan:
    id: str
    """View layer name, ``JM colour:<unit>`` / ``JM mask:<unit>``."""
    unit: str
    kind: str
    draws: tuple[str, ...]
    sees: tuple[str, ...] = ()
    """Units whose parts are also in the layer (behind, read through refraction)."""


@dataclass
class PreviewPlan:
    screen: tuple[int, int]
    environment: str
    """``live`` (rebuilt per frame), ``static`` (built once) or ``none``."""
    live_faces: dict[str, float]
    env_faces: tuple[str, ...]
    layers: list[LayerPlan]
    masks: dict[str, str]
    """unit -> ``alpha:<colour layer>`` or the mask layer id."""
    blurs: dict[str, float]
    """unit -> blur radius in pixels of the graph's screen."""
    composite: list[dict[str, Any]]
    """Back to front: ``{"unit", "colour": layer id, "mask": unit with a (blurred) mask or
    None}``."""
    shadows: list[dict[str, Any]]
    extras: list[dict[str, Any]] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    units: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """unit -> part (glTF node) ids it draws."""


COLOUR_KINDS = ("colour", "image_based")
"""Pass kinds that draw a unit into its colour target: each is a colour view layer."""


def unit_of(pass_id: str) -> str:
    return pass_id.split(":", 1)[1]


def plan(
    graph: PassGraph, *, engine: str = "eevee", hidden_units=(), extras=(), separate_masks: bool | None = None
) -> PreviewPlan:
    """What to build for ``graph``. ``hidden_units``: units hidden in every rendered frame
    (left out). ``extras``: optional preview passes (``{"kind": "cloth_recolour", ...}``).
    ``separate_masks``: force (True) or forbid (False) mask view layers; None: as the engine
    needs (see the module doc)."""
    hidden = set(hidden_units)
    log = [f"graph: {line}" for line in _graph_log(graph)]
    env_pass = next((p for p in graph.passes if p.kind == "environment_cubemap"), None)
    cube = next((r for r in graph.resources if r.kind in ("cubemap", "cubemap_target")), None)
    live = {}
    if env_pass is not None:
        live = {
            f: float(v["live_fraction"]) for f, v in env_pass.params["faces"].items() if float(v["live_fraction"]) > 0
        }
    if env_pass is not None and live:
        environment = "live"
    elif cube is not None:
        environment = "static"
        log.append("left out: per-frame environment rebuild (no live face needed: " "the world image is built once)")
    else:
        environment = "none"
        log.append(
            "left out: environment cube map and its per-frame rebuild (nothing reflects "
            "or refracts): plain grey world"
        )
    env_faces = tuple(cube.faces) if cube is not None else ()
    layers: list[LayerPlan] = []
    masks: dict[str, str] = {}
    blurs: dict[str, float] = {}
    units: dict[str, tuple[str, ...]] = {}
    skipped = []
    colour_of = {}
    for p in graph.passes:
        if p.kind not in COLOUR_KINDS:
            continue
        u = unit_of(p.id)
        units[u] = tuple(p.draws)
        if u in hidden:
            skipped.append(u)
            continue
        sees = tuple(unit_of_rt(r) for r in p.params.get("background", []))
        sees = tuple(s for s in sees if s not in hidden)
        layers.append(LayerPlan(f"JM colour:{u}", u, "colour", tuple(p.draws), sees))
        colour_of[u] = (f"JM colour:{u}", sees)
    if skipped:
        log.append(
            f"left out: colour, mask and blur passes of {', '.join(skipped)} " "(hidden in every rendered frame)"
        )
    for p in graph.passes:
        u = unit_of(p.id) if ":" in p.id else ""
        if p.kind == "mask" and u in colour_of:
            layer, sees = colour_of[u]
            sep = separate_masks if separate_masks is not None else (bool(sees) and engine != "cycles")
            if sep:
                masks[u] = f"JM mask:{u}"
                layers.append(LayerPlan(f"JM mask:{u}", u, "mask", units[u]))
            else:
                masks[u] = f"alpha:{layer}"
        elif p.kind == "blur" and u in colour_of:
            blurs[u] = float(p.params.get("radius_px", 0.0))
    comp = next((p for p in graph.passes if p.kind == "composite"), None)
    composite, shadows = [], []
    if comp is not None:
        for layer in comp.params["layers"]:
            u = unit_of_rt(layer["colour"])
            if u in hidden or u not in colour_of:
                continue
            group = layer.get("depth_group")
            if group is None and layer.get("depth"):
                group = layer["depth"]
            composite.append(
                {
                    "unit": u,
                    "colour": colour_of[u][0],
                    "mask": u if layer.get("mask") and u in masks else None,
                    "zscope": None if group is None else f"depth group {group}",
                    "zkey": u,
                }
            )
        for s in comp.params["shadows"]:
            u = unit_of_rt(s["mask"])
            if u in hidden or u not in masks:
                continue
            shadows.append(
                {
                    "unit": u,
                    "strength": float(s["strength"]),
                    "scale": float(s["scale"]),
                    "offset": list(map(float, s["offset"])),
                }
            )
    _close_zscopes(composite, log)
    if comp is None or not comp.params["shadows"]:
        log.append("left out: shadow layers (shadows off or no part casts one)")
    extra_list = []
    for e in extras:
        kind = e.get("kind")
        if kind not in ("cloth_recolour", "texture_overlay"):
            raise ValueError(f"unknown preview pass {kind!r}")
        extra_list.append(dict(e, id=f"{kind}", inputs=["video.mirror", "anchors.region"]))
    if not extra_list:
        log.append("left out: cloth recolouring and texture overlay (not asked for)")
    return PreviewPlan(
        tuple(graph.screen),
        environment,
        live,
        env_faces,
        layers,
        masks,
        blurs,
        composite,
        shadows,
        extra_list,
        log,
        units,
    )


def _close_zscopes(composite, log) -> None:
    """A z-scope is a run of consecutive composite layers: a layer between two members of one
    depth group joins the group's scope (it is ordered per pixel with them)."""
    scopes = [c["zscope"] for c in composite]
    for scope in {s for s in scopes if s is not None}:
        idx = [i for i, s in enumerate(scopes) if s == scope]
        for i in range(idx[0], idx[-1] + 1):
            composite[i]["zscope"] = scope
    for scope in sorted({c["zscope"] for c in composite if c["zscope"] is not None}):
        members = [c["unit"] for c in composite if c["zscope"] == scope]
        log.append(f"{scope} ({', '.join(members)}): composed per pixel by depth (Z passes)")


def zscope_all(p: PreviewPlan, name: str = "jewels") -> None:
    """Several jewels: every layer composed per pixel by depth (one z-scope), since the
    independent jewels' order on screen changes with their anchors."""
    if len(p.composite) > 1:
        for c in p.composite:
            if c.get("zscope") is None:  # a jewel's own parts keep the graph's order
                c["zkey"] = c["unit"].split("/", 1)[0]
            c["zscope"] = name
        p.log.append(
            f"several jewels: their {len(p.composite)} layers composed per pixel by "
            "depth against the other jewels' (Z passes); inside a jewel the graph's "
            "order"
        )


def unit_of_rt(resource_id: str) -> str:
    """``rt.colour:<unit>`` / ``rt.blur:<unit>`` / ``rt.mask:<unit>`` -> unit."""
    return resource_id.split(":", 1)[1]


def _graph_log(graph: PassGraph) -> list[str]:
    from ..domain.passgraph import export_log

    return export_log(graph)


def describe(p: PreviewPlan) -> list[str]:
    """Human-readable lines: what is built, then what was left out."""
    lines = [f"environment: {p.environment}" + (f" (live faces {p.live_faces})" if p.live_faces else "")]
    for layer in p.layers:
        lines.append(
            f"view layer {layer.id}: draws {', '.join(layer.draws)}"
            + (f"; sees {', '.join(layer.sees)}" if layer.sees else "")
        )
    for u, m in p.masks.items():
        lines.append(f"mask:{u} <- {m}" + (f", blur {p.blurs[u]:g} px" if u in p.blurs else ""))
    lines.append("composite back to front: " + ", ".join(c["unit"] for c in p.composite))
    for s in p.shadows:
        lines.append(
            f"shadow of {s['unit']}: strength {s['strength']:g}, scale {s['scale']:g}, " f"offset {s['offset']}"
        )
    for e in p.extras:
        lines.append(
            f"extra pass {e['id']}" + (f" on anchor {e['anchor']}" if e.get("anchor") else " on the first anchor")
        )
    return lines + p.log
