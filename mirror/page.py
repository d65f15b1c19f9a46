# SPDX-License-Identifier: GPL-3.0-or-later
"""What the runtime mirror's page is given: the URLs of the jewels, the video's frame server,
the anchors and the options, as the page's ``open()`` takes them (headless) or as its URL
parameters (a person's browser), both from one description (:func:`page_config`)."""

from __future__ import annotations

import os

SETTING_STEPS = 8
"""The march's steps of a stone that sees its setting when none are given (`--see-setting`,
Open in Mirror's *Stones See Their Setting*; the page's `?see-setting` alike)."""


def see_setting(steps: int | None) -> dict:
    """The page's options for stones that see their setting from where they sit (``steps``: the
    march to where their rays meet it, 0: looked up along their direction; None: off), as
    runtime/src/executor.js takes them (``gemProbe``, ``gemProbeSteps``)."""
    return {} if steps is None else {"gemProbe": True, "gemProbeSteps": int(steps)}


def page_config(
    server,
    jewels,
    video,
    anchors,
    *,
    frames=None,
    size=None,
    extras=(),
    msaa="auto",
    env_shots=None,
    setting_steps=None,
) -> dict:
    """``jewels``: ``[(NAME.glb, anchor or None)]``; ``anchors``: ``[(name, path)]``;
    ``extras``: cloth passes (``{"kind": "cloth_recolour"|"texture_overlay", ...}``);
    ``setting_steps``: see :func:`see_setting`. Every file is registered on ``server`` (a
    :class:`~.server.MirrorServer`)."""
    cfg = {
        "jewels": [server.add_file(glb) + (f"@{a}" if a else "") for glb, a in jewels],
        "video": {"frameServer": server.add_video(video)},
        "anchors": [f"{name}={server.add_file(path)}" for name, path in anchors],
        "frames": frames,
        "size": list(size) if size else None,
        "msaa": msaa,
        "extras": [],
        **see_setting(setting_steps),
    }
    if env_shots:
        cfg["env"] = server.add_folder(env_shots)
    for e in extras:
        e = dict(e)
        if e.get("kind") == "texture_overlay" and e.get("texture"):
            e["textureLabel"] = os.path.basename(e["texture"])
            e["texture"] = server.add_file(e["texture"])
        cfg["extras"].append(e)
    return cfg


def page_url(server, cfg: dict, autoplay: bool = True) -> str:
    """The page's URL for a person: the same inputs as URL parameters (runtime/src/page.js)."""
    query = [("jewel", j) for j in cfg["jewels"]] + [("anchors", a) for a in cfg["anchors"]]
    query.append(("frames-from", cfg["video"]["frameServer"]))
    if cfg.get("frames"):
        query.append(("frames", cfg["frames"]))
    if cfg.get("size"):
        query.append(("size", f"{cfg['size'][0]}x{cfg['size'][1]}"))
    if cfg.get("msaa", "auto") != "auto":
        query.append(("msaa", str(cfg["msaa"])))
    if cfg.get("env"):
        query.append(("env", cfg["env"]))
    if cfg.get("gemProbe"):
        query.append(("see-setting", str(cfg.get("gemProbeSteps", 0))))
    for e in cfg["extras"]:
        if e["kind"] == "cloth_recolour":
            query.append(("recolour", str(e.get("hue_shift", 0.25))))
        else:
            query.append(("overlay", e.get("texture") or ""))
        if e.get("anchor"):
            query.append(("cloth-anchor", e["anchor"]))
    if autoplay:
        query.append(("autoplay", "1"))
    return server.page_url(query)


def studio_config(server, glb, studio: dict, size=None, msaa="auto") -> dict:
    """A studio render's ``open()`` config: ``studio`` is ``{"environment": [r, g, b] or an
    image path, "view": {"yaw", "pitch", "distanceMm", "fov"}}``."""
    env = studio.get("environment", [1.0, 1.0, 1.0])
    environment = (
        {"colour": [float(c) for c in env]}
        if isinstance(env, (list, tuple))
        else {"url": server.add_file(env), "label": os.path.basename(str(env))}
    )
    return {
        "jewels": [server.add_file(glb)],
        "studio": {"environment": environment, "view": studio.get("view", {})},
        "size": list(size) if size else None,
        "msaa": msaa,
    }
