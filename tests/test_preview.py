# SPDX-License-Identifier: GPL-3.0-or-later
"""Mirror preview: the pass graph executed by Blender over a tracked mirror video.

Tiny on purpose (64x48 video, a few frames, Cycles at a few samples): one CLI render shared by
the render checks, the rest inspects scenes without rendering."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from clips import make_clip, reconstruct, second_anchors

from jewel_mirror.domain.errors import JewelError

pytestmark = pytest.mark.matrix  # every Blender of the matrix (make test)

ROOT = Path(__file__).resolve().parents[1]
BROOCH = ROOT / "examples" / "crystal_brooch.json"
W, H = 64, 48


def brooch_graph(**opts):
    from jewel_mirror.domain import config
    from jewel_mirror.domain.decomposition import SceneOptions
    from jewel_mirror.preview.setup import passgraph_for

    return passgraph_for(config.load(BROOCH), (W, H), replace(SceneOptions(), **opts))


# --------------------------------------------------------------------------------------------
# Blender-free
# --------------------------------------------------------------------------------------------
def test_environment_black_white_frames_and_live_lookup():
    from jewel_mirror.preview import environment as env

    K = np.array([[80.0, 0, 31.5], [0, 80.0, 23.5], [0, 0, 1]])
    b = env.EquirectBuilder(64, 32, K, (W, H), env.default_shots(32), {"y-": 1.0, "y+": 0.5})
    assert b.has_live
    for value in (0, 255):
        img = b.compose(np.full((H, W, 3), value, np.uint8))
        assert np.all(np.isfinite(img)) and img.min() >= 0 and img.max() <= 1
        assert np.allclose(img[b.live_sel], value / 255)
        assert np.allclose(img[~b.live_sel], b.static[~b.live_sel])
    # the texel looking straight behind the jewel (-Z) reads the principal point
    frame = np.zeros((H, W, 3), np.uint8)
    frame[20:28, 28:36] = 255
    img = b.compose(frame)
    # equirect: -Z is u = 0.25 ... find the texel nearest direction (0, 0, -1)
    assert img[16, :, 0].max() == pytest.approx(1.0)
    static = env.EquirectBuilder(64, 32, K, (W, H), env.default_shots(32), {})
    assert not static.has_live


def test_align_resamples_other_fps_and_lengths():
    from jewel_mirror.preview.media import align

    frames = [{"index": i, "time": i / 15.0, "lost": False, "anchor": [1.0, 2.0]} for i in range(5)]
    recs, notes = align({"fps": 15.0, "frames": frames}, 30.0, 12)
    assert all(r is not None for r in recs[:10]) and recs[10] is None and recs[11] is None
    assert any("resampled" in n for n in notes) and any("count as lost" in n for n in notes)
    recs, notes = align({"fps": 30.0, "frames": frames[:3]}, 30.0, 2)
    assert any("past the video's end" in n for n in notes)
    with pytest.raises(JewelError, match="frame rate"):
        align({"fps": 240.0, "frames": frames}, 30.0, 10)


@pytest.mark.blender  # the graph is built by preview.setup (Blender glue)
def test_plan_follows_graph_and_prunes():
    from jewel_mirror.domain.decomposition import Environment, Material, SceneOptions
    from jewel_mirror.domain.passgraph import build_passgraph, from_json, to_json
    from jewel_mirror.preview import passes

    g = brooch_graph()
    p = passes.plan(g, engine="cycles")
    assert [lp.id for lp in p.layers] == ["JM colour:crystal_brooch/plate", "JM colour:crystal_brooch/crystal"]
    assert p.environment == "live" and p.live_faces == {"y+": 0.5, "y-": 1.0}
    assert len(p.shadows) == 2 and p.blurs["crystal_brooch/plate"] == 3.0
    # EEVEE has no indirect-only: the crystal (which sees the plate) gets its own mask layer
    pe = passes.plan(g, engine="eevee")
    assert "JM mask:crystal_brooch/crystal" in [lp.id for lp in pe.layers]
    # a JSON round trip executes the same; an edited graph changes the plan
    assert passes.plan(from_json(to_json(g)), engine="cycles").layers == p.layers
    off = passes.plan(brooch_graph(shadows=False), engine="cycles")
    assert off.shadows == [] and any("left out: shadow" in line for line in off.log)
    assert not any("left out: shadow" in line for line in p.log)
    # nothing reflects: no environment at all
    from jewel_mirror.domain import build, config
    from jewel_mirror.domain.decomposition import scene_from_built

    built = build.build(config.load(BROOCH))
    flat = build_passgraph(scene_from_built(built, lambda bp: Material("diffuse"), SceneOptions(screen_size=(W, H))))
    pf = passes.plan(flat)
    assert pf.environment == "none" and any("nothing reflects" in line for line in pf.log)
    # reflecting but no live face: the world is built once
    static = brooch_graph(environment=Environment(live=()))
    ps = passes.plan(static)
    assert ps.environment == "static" and any("per-frame environment" in l for l in ps.log)
    # units hidden in every frame: no passes for them
    ph = passes.plan(g, hidden_units=["crystal_brooch/crystal"])
    assert [lp.unit for lp in ph.layers] == ["crystal_brooch/plate"]
    assert any("hidden in every rendered frame" in line for line in ph.log)
    assert not any("hidden" in line for line in p.log)


def test_combine_channels():
    from jewel_mirror.preview.reference import combine_channels

    r = [np.full((2, 2, 3), v, np.uint8) for v in (10, 20, 30)]
    out = combine_channels(r)
    assert out[0, 0].tolist() == [10, 20, 30]
    with pytest.raises(ValueError):
        combine_channels(r[:2])


def _main(argv):
    from jewel_mirror.cli import main

    return main(argv)


def test_bad_input_clear_message_exit_2_no_output(tmp_path, capsys):
    video, anchors = make_clip(tmp_path, n=2)
    out = tmp_path / "p.mp4"
    cases = [
        [str(BROOCH), str(tmp_path / "missing.avi"), anchors, "--out", str(out)],
        [str(BROOCH), str(tmp_path / "garbage.avi"), anchors, "--out", str(out)],
    ]
    (tmp_path / "garbage.avi").write_bytes(b"not a video")
    other_v, other_a = make_clip(tmp_path, n=2, w=80, h=60, name="other")
    cases.append([str(BROOCH), video, other_a, "--out", str(out)])
    bad = tmp_path / "bad.json"
    data = json.loads(BROOCH.read_text())
    data["parts"][1]["stone"]["width"] = -4
    bad.write_text(json.dumps(data))
    cases.append([str(bad), video, anchors, "--out", str(out)])
    expected = ["existing video file", "decode", "frame size", "parts"]
    for argv, what in zip(cases, expected):
        assert _main(["preview", *argv]) == 2
        err = capsys.readouterr().err
        assert "error:" in err and what in err and "Traceback" not in err, err
        assert not out.exists()
        assert not [f for f in os.listdir(tmp_path) if "partial" in f]


# --------------------------------------------------------------------------------------------
# Blender: scenes (no render)
# --------------------------------------------------------------------------------------------
def compositor(scene):
    """The scene's compositor tree on this Blender (its node group from 5.0)."""
    from jewel_mirror.addon.compat import compositor_tree

    return compositor_tree(scene)


def _build(bpy, tmp_path, **kw):
    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, setup

    clip = kw.pop("clip", None) or make_clip(tmp_path, n=kw.pop("n", 4), lost=kw.pop("lost", ()))
    inputs, frames = media.load_inputs(*clip)
    return setup.build_preview(config.load(kw.pop("jewel", BROOCH)), inputs, frames=frames, **kw)


def test_preview_scene_structure_and_graph_changes(bpy_empty, tmp_path):
    bpy = bpy_empty
    scene, state = _build(bpy, tmp_path, engine="cycles", samples=2)
    assert scene.name.startswith("Mirror Preview") and scene.camera is not None
    cam = scene.camera
    assert cam.data.background_images and cam.data.background_images[0].use_flip_x
    empty = next(o for o in scene.objects if o.name.startswith("Anchor"))
    root = next(o for o in scene.objects if o.jewel.is_jewel)
    assert empty.parent is cam and root.parent is empty
    assert empty.animation_data and empty.animation_data.action
    assert [vl.name for vl in scene.view_layers] == [
        "JM viewport",
        "JM colour:crystal_brooch/plate",
        "JM colour:crystal_brooch/crystal",
    ]
    assert [vl.use for vl in scene.view_layers] == [False, True, True]
    crystal_layer = scene.view_layers["JM colour:crystal_brooch/crystal"]
    units = {lc.name: lc for lc in crystal_layer.layer_collection.children["JM Units"].children}
    assert units["JM crystal_brooch/plate"].indirect_only and not units["JM crystal_brooch/crystal"].exclude
    tags = {n.get("jm_pass") for n in compositor(scene).nodes}
    assert {
        "video.mirror",
        "mask:crystal_brooch/plate",
        "blur:crystal_brooch/crystal",
        "shadow:crystal_brooch/plate",
        "layer:crystal_brooch/crystal",
        "composite",
    } <= tags
    env = scene.world.node_tree.nodes
    assert any(n.bl_idname == "ShaderNodeTexEnvironment" for n in env)
    assert bpy.data.images["JM Environment"].size[0] == 256
    # the graph changes the preview: blur radius, shadows off
    from jewel_mirror.preview import setup

    g = brooch_graph(blur_radius=6.0, shadows=False)
    s2, _ = _build(bpy, tmp_path, engine="cycles", graph=g)
    blur = [n for n in compositor(s2).nodes if n.bl_idname == "CompositorNodeBlur"]
    assert blur and all(n["jm_radius_px"] == pytest.approx(6.0) for n in blur)
    assert not [n for n in compositor(s2).nodes if n.bl_idname == "CompositorNodeTransform"]
    assert any("left out: shadow" in line for line in s2["jm_log"])
    # optional cloth passes are passes of the same tree
    s3, st3 = _build(bpy, tmp_path, engine="cycles", extras=[{"kind": "cloth_recolour"}, {"kind": "texture_overlay"}])
    tags3 = {n.get("jm_pass") for n in compositor(s3).nodes}
    assert {"cloth_recolour", "texture_overlay"} <= tags3
    mask = np.array(bpy.data.images["JM Cloth Mask"].pixels[:]).reshape(H, W, 4)
    assert mask[..., 0].max() > 0.9 and mask[..., 0].min() == 0.0
    for s in (s2, s3):
        setup.remove_preview(s)


def test_lost_stretch_hides_and_all_lost_prunes(bpy_empty, tmp_path):
    bpy = bpy_empty
    scene, state = _build(bpy, tmp_path, n=5, lost=(2, 3), engine="cycles")
    plate = next(o for o in scene.objects if o.name.endswith(":plate"))
    from jewel_mirror.addon.compat import action_fcurves

    fc = next(f for f in action_fcurves(plate.animation_data.action) if f.data_path == "hide_render")
    hidden = [bool(fc.evaluate(scene.frame_start + i)) for i in range(5)]
    assert hidden == [False, False, True, True, False]
    assert len([vl for vl in scene.view_layers if vl.use]) == 2
    # lost in every frame: no passes for the jewel, the log says so
    all_lost, _ = _build(bpy, tmp_path, n=3, lost=(0, 1, 2), engine="cycles")
    assert [vl.name for vl in all_lost.view_layers if vl.use] == ["JM video"]
    assert any("hidden in every rendered frame" in line for line in all_lost["jm_log"])
    # far off the frame's edge in every frame: pruned as well; at the edge: kept
    for shift, kept in (((W * 3.0, 0.0), False), ((W * 0.3, 0.0), True)):
        clip = make_clip(tmp_path, n=2, anchor_shift=shift, name=f"edge{int(shift[0])}")
        s, _ = _build(bpy, tmp_path, clip=clip, engine="cycles")
        assert (len([vl for vl in s.view_layers if vl.name.startswith("JM colour")]) > 0) == kept


# --------------------------------------------------------------------------------------------
# Blender: one shared CLI render (Cycles, 4 samples, 64x48, 3 frames)
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rendered(tmp_path_factory, bpy_session):
    folder = tmp_path_factory.mktemp("preview")

    def black_white(frames):  # an all-black and an all-white frame as environment
        frames = list(frames)
        frames[1] = np.zeros_like(frames[1])
        frames[2] = np.full_like(frames[2], 255)
        return frames

    video, anchors = make_clip(folder, n=4, lost=(3,), frames_override=black_white, anchor_shift=(W * 0.25, 0))
    out = folder / "preview.mp4"
    import subprocess
    import sys

    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "jewel_mirror",
            "preview",
            str(BROOCH),
            video,
            anchors,
            "--out",
            str(out),
            "--frames",
            "0:4",
            "--engine",
            "cycles",
            "--samples",
            "4",
            "--recolour",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=str(ROOT),
    )
    return proc, out, video


def test_cli_render_writes_video_with_progress(rendered):
    proc, out, _video = rendered
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.startswith("frame ")]
    assert len(lines) == 4 and "anchor lost" in lines[3]
    assert "extra pass cloth_recolour" in proc.stderr and "unused_resources" in proc.stderr
    import imageio.v3 as iio

    frames = iio.imread(out, index=None)
    assert frames.shape == (4, H, W, 3) and np.all(np.isfinite(frames))
    assert not [f for f in os.listdir(out.parent) if "partial" in f]
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's private 0600
    # black and white frames went through (the environment too) without breaking the picture
    assert frames[1].mean() < 60 and frames[2].mean() > 150


def test_dispersive_reference_grazing_moissanite(bpy_empty, tmp_path):
    """IOR 2.65, strong dispersion (moissanite), seen at grazing angle: no NaN, the per-channel
    reference differs from a single-IOR render, no fireflies beyond the reference's."""
    bpy = bpy_empty
    from math import radians

    from jewel_mirror.preview import reference, render

    data = json.loads(BROOCH.read_text())
    data["parts"][1]["stone"]["gem"] = "moissanite"
    jewel = tmp_path / "moissanite_brooch.json"
    jewel.write_text(json.dumps(data))
    scene, state = _build(
        bpy, tmp_path, jewel=jewel, engine="cycles", samples=8, mode="direct", scene=bpy.context.scene, n=2
    )
    root = next(o for o in scene.objects if o.jewel.is_jewel)
    root.rotation_euler = (radians(75), 0, 0)
    mats = reference.stone_materials(scene)
    (iors,) = mats.values()
    assert iors[2] > iors[1] > iors[0] > 2.6
    png = str(tmp_path / "f.png")
    ref = reference.render_dispersive(scene, 1, png, 8)
    single = render.render_frame(scene, 1, png)
    # the preview's optional dispersion pass: the same per-channel renders, engine as set
    stones, log = reference.dispersive_stones(scene, 0.02)
    assert list(stones) == list(mats) and "moissanite" in log[0]
    state.dispersive = stones
    scene.cycles.samples = 8
    assert np.array_equal(render.render_state_frame(scene, state, 1, png), ref)
    assert np.all(np.isfinite(ref)) and ref.shape == (H, W, 3)
    assert np.abs(ref.astype(int) - single.astype(int)).max() > 0
    assert (single.max(-1) >= 255).sum() <= (ref.max(-1) >= 255).sum() + 4


def test_operator_builds_preview_and_handler(bpy_empty, tmp_path):
    bpy = bpy_empty
    from jewel_mirror.addon.scene import create_jewel
    from jewel_mirror.domain import config
    from jewel_mirror.preview import setup

    video, anchors = make_clip(tmp_path, n=2)
    assert not bpy.ops.jewel.mirror_preview.poll()  # no active jewel
    root = create_jewel(config.load(BROOCH))
    orig = bpy.context.scene
    bpy.context.view_layer.objects.active = root
    assert setup.frame_change in bpy.app.handlers.frame_change_pre
    assert bpy.ops.jewel.mirror_preview(video=video, anchors=anchors, engine="cycles", samples=2) == {"FINISHED"}
    preview = next(s for s in bpy.data.scenes if s.get("jewel_mirror_preview"))
    assert len([vl for vl in preview.view_layers if vl.use]) == 2
    # several anchors: the active jewel on a named one; unknown names cancel
    a2 = second_anchors(anchors, (6.0, 0.0), "right")
    assert bpy.context.scene == preview  # the operator shows the preview it built
    bpy.context.window.scene = orig
    bpy.context.view_layer.objects.active = root
    assert bpy.ops.jewel.mirror_preview(
        video=video, anchors=f"{anchors};{a2}", anchor="right", engine="cycles", recolour=True, cloth_anchor="right"
    ) == {"FINISHED"}
    recoloured = [s for s in bpy.data.scenes if s.get("jewel_mirror_preview")][-1]
    assert any(n.get("jm_pass") == "cloth_recolour" for n in compositor(recoloured).nodes)
    assert "extra pass cloth_recolour on anchor right" in list(recoloured["jm_log"])
    bpy.context.window.scene = orig
    bpy.context.view_layer.objects.active = root
    with pytest.raises(RuntimeError, match="one of the anchors given: clip, right"):
        bpy.ops.jewel.mirror_preview(video=video, anchors=f"{anchors};{a2}", anchor="left")
    latest = [s for s in bpy.data.scenes if s.get("jewel_mirror_preview")][-1]
    assert latest != preview
    assert [o["jewel_mirror_anchor"] for o in latest.objects if "jewel_mirror_anchor" in o] == ["right"]
    bpy.context.window.scene = orig
    bpy.context.view_layer.objects.active = root
    # scrubbing: the handler refreshes the mirrored video image for the new frame
    st = setup.state_of(preview)
    preview.frame_set(preview.frame_start + 1)
    setup.frame_change(preview)
    assert st.last_frame == preview.frame_start + 1
    # bad input: reported, cancelled
    with (
        bpy.context.temp_override(scene=orig, view_layer=orig.view_layers[0], active_object=root),
        pytest.raises(RuntimeError, match="existing video file"),
    ):
        bpy.ops.jewel.mirror_preview(video=str(tmp_path / "nope.avi"), anchors=anchors)


# --------------------------------------------------------------------------------------------
# Several anchors, scrubbing, per-pixel depth, EEVEE thickness, dispersion pass
# --------------------------------------------------------------------------------------------
def _pixel_of(scene, empty, inputs):
    """Pixel (mirrored picture) the anchor Empty projects to, from its animated location."""
    from jewel_mirror.preview.setup import _mirrored_K

    K = _mirrored_K(inputs.doc)
    x, y, z = empty.location
    return np.array([K[0, 0] * x / -z + K[0, 2], -K[1, 1] * y / -z + K[1, 2]])


def test_several_jewels_on_several_anchors(bpy_empty, tmp_path, capsys):
    bpy = bpy_empty
    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, setup

    video, a1 = make_clip(tmp_path, n=3)
    a2 = second_anchors(a1, (12.0, -4.0), "right")
    anchors, frames = media.load_anchor_set(video, [a1, a2])
    assert list(anchors) == ["clip", "right"]
    named, _ = media.load_anchor_set(video, [f"left={a1}", a2])
    assert list(named) == ["left", "right"]
    with pytest.raises(JewelError, match="distinct anchor names"):
        media.load_anchor_set(video, [a1, a1])
    cfg = config.load(BROOCH)
    with pytest.raises(JewelError, match="one of the anchors given: clip, right"):
        setup.build_preview([(cfg, "nope")], anchors, engine="cycles")
    scene, state = setup.build_preview(
        [(cfg, "clip"), (cfg, "right")], anchors, engine="cycles", frames=frames, scene=bpy.context.scene
    )
    empties = {o["jewel_mirror_anchor"]: o for o in scene.objects if "jewel_mirror_anchor" in o}
    assert set(empties) == {"clip", "right"}
    roots = sorted(o.name for o in scene.objects if o.jewel.is_jewel)
    assert roots == ["crystal_brooch_clip", "crystal_brooch_right"]
    assert {o.parent.name for o in scene.objects if o.jewel.is_jewel} == {e.name for e in empties.values()}
    for k in range(3):
        scene.frame_set(scene.frame_start + k)
        for name, e in empties.items():
            rec = anchors[name].records[k]
            want = np.array([(W - 1) - rec["anchor"][0], rec["anchor"][1]])
            assert np.abs(_pixel_of(scene, e, anchors[name]) - want).max() < 0.05
    # both jewels' layers, composed per pixel by depth
    colour = [vl for vl in scene.view_layers if vl.name.startswith("JM colour")]
    assert len(colour) == 4 and all(vl.use_pass_z for vl in colour)
    assert {c["zscope"] for c in state.plan.composite} == {"jewels"}
    assert any(str(n.get("jm_pass", "")).startswith("depth:") for n in compositor(scene).nodes)
    assert any("several jewels" in line for line in scene["jm_log"])
    graph_lines = [line for line in scene["jm_log"] if line.startswith("graph: ")]
    assert len(graph_lines) == len(set(graph_lines))  # two jewels, each decision said once
    # rendered: a jewel at each anchor, over the video
    from jewel_mirror.preview import render

    setup._set_engine(scene, "cycles", 2)
    img = render.render_frame(scene, scene.frame_start, str(tmp_path / "two.png")).astype(int)
    video_img = np.array(bpy.data.images["JM Video"].pixels[:]).reshape(H, W, 4)[::-1, :, :3]
    changed = np.abs(img - video_img * 255).max(-1) > 40
    for name in anchors:
        x, y = (W - 1) - anchors[name].records[0]["anchor"][0], anchors[name].records[0]["anchor"][1]
        assert changed[int(round(y)), int(round(x))], name
    # CLI: unknown anchor names are refused before Blender, exit 2, no output
    out = tmp_path / "p.mp4"
    assert _main(["preview", f"{BROOCH}@nope", video, a1, a2, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "one of the anchors given: clip, right" in err and not out.exists()
    assert _main(["preview", str(BROOCH), video, a1, "--jewel", f"{BROOCH}@left", "--out", str(out)]) == 2
    assert "one of the anchors given: clip" in capsys.readouterr().err


def test_cloth_passes_follow_the_named_anchor(bpy_empty, tmp_path, capsys):
    bpy = bpy_empty
    import cv2

    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, setup
    from jewel_mirror.tracking.anchors import read_anchors, write_anchors

    video, a1 = make_clip(tmp_path, n=2)
    a2 = second_anchors(a1, (14.0, 0.0), "right")
    doc = read_anchors(a2)
    doc["region"] = [doc["region"][0] + 14, doc["region"][1], doc["region"][2] + 14, doc["region"][3]]
    write_anchors(a2, doc)
    anchors, frames = media.load_anchor_set(video, [a1, a2])
    cfg = config.load(BROOCH)

    def mask_centre(anchor):
        scene, _ = setup.build_preview(
            cfg, anchors, engine="cycles", frames=frames, extras=[{"kind": "cloth_recolour", "anchor": anchor}]
        )
        mask = np.array(bpy.data.images["JM Cloth Mask"].pixels[:]).reshape(H, W, 4)[::-1, :, 0]
        log = list(scene["jm_log"])
        setup.remove_preview(scene)
        ys, xs = np.nonzero(mask > 0.5)
        return xs.mean(), log

    x_first, log_first = mask_centre(None)
    x_right, log_right = mask_centre("right")
    assert x_right == pytest.approx(x_first - 14.0, abs=1.0)  # mirrored: 14 px to the left
    assert "extra pass cloth_recolour on the first anchor" in log_first
    assert "extra pass cloth_recolour on anchor right" in log_right
    with pytest.raises(JewelError, match="cloth_recolour.anchor.*one of the anchors given: clip, right"):
        setup.build_preview(cfg, anchors, extras=[{"kind": "cloth_recolour", "anchor": "left"}])
    # the overlay: a grey 16-bit image is laid on as grey; a missing or unreadable one is refused
    grey = tmp_path / "grey.png"
    cv2.imwrite(str(grey), np.full((8, 8), 30000, np.uint16))
    scene, _ = setup.build_preview(
        cfg, anchors, engine="cycles", frames=frames, extras=[{"kind": "texture_overlay", "texture": str(grey)}]
    )
    over = np.array(bpy.data.images["JM Cloth Overlay"].pixels[:]).reshape(H, W, 4)
    inside = over[..., 3] > 0.99
    assert inside.any() and np.allclose(over[inside, :3], 30000 / 65535, atol=0.01)
    setup.remove_preview(scene)
    (tmp_path / "bad.png").write_text("not an image")
    for path, expected in (
        (tmp_path / "none.png", "an existing image file"),
        (tmp_path / "bad.png", "an image file OpenCV reads"),
    ):
        with pytest.raises(JewelError, match=f"texture_overlay.texture.*{expected}"):
            setup.build_preview(cfg, anchors, frames=frames, extras=[{"kind": "texture_overlay", "texture": str(path)}])
    # CLI: an unknown cloth anchor or a missing overlay is refused before Blender, exit 2
    out = tmp_path / "p.mp4"
    assert (
        _main(["preview", str(BROOCH), video, a1, a2, "--recolour", "--cloth-anchor", "left", "--out", str(out)]) == 2
    )
    assert "--cloth-anchor: got 'left', expected one of the anchors given: clip, right" in capsys.readouterr().err
    assert _main(["preview", str(BROOCH), video, a1, "--overlay", str(tmp_path / "none.png"), "--out", str(out)]) == 2
    assert "--overlay" in capsys.readouterr().err and not out.exists()


def test_scrubbing_moves_jewel_rebuilds_environment_hides_lost(bpy_empty, tmp_path):
    """frame_set (what scrubbing does) runs the frame_change handler: the jewel is at the
    tracked pose of that frame, the world image is rebuilt from that video frame, the jewel's
    objects are hidden (viewport and render) where the anchor is lost."""
    bpy = bpy_empty
    from jewel_mirror.preview import media, setup

    setup.register_handler()
    assert setup.frame_change in bpy.app.handlers.frame_change_pre
    clip = make_clip(tmp_path, n=5, lost=(2,))
    inputs, _ = media.load_inputs(*clip)
    scene, state = _build(bpy, tmp_path, clip=clip, engine="cycles", scene=bpy.context.scene)
    assert state.plan.environment == "live"
    empty = next(o for o in scene.objects if o.name.startswith("Anchor"))
    meshes = [o for o in scene.objects if o.type == "MESH" and o.name.startswith("crystal_brooch")]
    env_img = bpy.data.images["JM Environment"]
    seen_env = {}
    for k in (4, 0, 3, 2, 1):  # out of order, as a user scrubs
        scene.frame_set(scene.frame_start + k)
        assert state.last_frame == scene.frame_start + k  # the handler ran, for this frame
        rec = inputs.records[k]
        held = rec or inputs.records[1]  # lost frame 2 holds frame 1's pose
        want = np.array([(W - 1) - held["anchor"][0], held["anchor"][1]])
        assert np.abs(_pixel_of(scene, empty, inputs) - want).max() < 0.05
        lost = rec is None
        for o in [empty, *meshes]:
            assert o.hide_viewport == lost and o.hide_render == lost, (k, o.name)
        layer = bpy.context.view_layer  # what the viewport shows: every part, not rendered
        assert layer.name == setup.VIEWPORT_LAYER and not layer.use
        assert all(o.name in layer.objects for o in meshes)
        assert all(o.visible_get(view_layer=layer) != lost for o in meshes)
        frame = media.read_frame_rgb(inputs.video, k)
        want_env = state.env.compose(np.ascontiguousarray(frame[:, ::-1]))
        got = np.array(env_img.pixels[:], np.float32).reshape(*want_env.shape[:2], 4)[..., :3]
        assert np.abs(got - want_env)[state.env.live_sel[::1]].max() < 2.5 / 255
        seen_env[k] = got
        vid = np.array(bpy.data.images["JM Video"].pixels[:]).reshape(H, W, 4)[::-1, :, :3]
        assert np.abs(vid * 255 - frame[:, ::-1]).max() < 1.5
    assert np.abs(seen_env[4] - seen_env[0]).max() > 0.05  # the live faces follow the video


def _depth_graph(reverse: bool, group: bool):
    g = brooch_graph()
    comp = g.pass_by_id("composite")
    layers = comp.params["layers"]
    if reverse:
        layers.reverse()
    for layer in layers:
        if group:
            layer["depth_group"] = 0
    return g


def test_depth_group_composed_per_pixel(bpy_empty, tmp_path):
    """Plate and crystal in one depth group, listed front to back (the wrong order for a
    back-to-front composition): with the Z passes the crystal stays in front of the plate."""
    bpy = bpy_empty
    from jewel_mirror.preview import render, setup

    clip = make_clip(tmp_path, n=2)
    png = str(tmp_path / "d.png")
    out = {}
    for key, (rev, grp) in {"graph": (False, False), "z": (True, True), "wrong": (True, False)}.items():
        scene, state = _build(
            bpy, tmp_path, clip=clip, engine="cycles", samples=4, graph=_depth_graph(rev, grp), scene=bpy.context.scene
        )
        if grp:
            assert all(c["zscope"] == "depth group 0" for c in state.plan.composite)
            assert all(vl.use_pass_z for vl in scene.view_layers if vl.name.startswith("JM colour"))
            assert any("composed per pixel by depth" in line for line in scene["jm_log"])
        out[key] = render.render_frame(scene, scene.frame_start, png).astype(float)
        setup._STATES.pop(scene.name, None)
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    # the crystal's pixels: where the correct render differs from the plate-on-top render
    where = np.abs(out["graph"] - out["wrong"]).max(-1) > 30
    assert where.sum() > 20
    err_z = np.abs(out["z"] - out["graph"])[where].mean()
    err_wrong = np.abs(out["wrong"] - out["graph"])[where].mean()
    assert err_z < 0.25 * err_wrong, (err_z, err_wrong)


def test_eevee_thickness_linked_and_dispersion_pass(bpy_empty, tmp_path):
    bpy = bpy_empty
    from jewel_mirror.preview import setup

    shared = bpy.data.materials.get("JM Gem topaz")
    before = (
        None if shared is None else (len(shared.node_tree.nodes), shared.thickness_mode, shared.use_raytrace_refraction)
    )
    scene, state = _build(bpy, tmp_path, n=2, engine="eevee", samples=1, dispersion=0.02)
    crystal = next(o for o in scene.objects if o.name.endswith(":crystal"))
    mat = crystal.active_material
    # the preview's own copy: the designer's shared catalogue material is left as it was
    assert mat[setup.PREVIEW_OF] == "JM Gem topaz" and mat.name != "JM Gem topaz"
    shared = bpy.data.materials["JM Gem topaz"]
    assert shared.node_tree.nodes.get(setup.THICKNESS_NODE) is None
    if before is not None:
        assert (len(shared.node_tree.nodes), shared.thickness_mode, shared.use_raytrace_refraction) == before
    out = mat.node_tree.get_output_node("EEVEE")
    # EEVEE ignores an unlinked Thickness socket: the stone's depth is linked to it
    link = out.inputs["Thickness"].links[0]
    assert link.from_node.name == setup.THICKNESS_NODE
    assert link.from_socket.default_value == pytest.approx(min(crystal.dimensions), abs=1e-6)
    assert mat.use_raytrace_refraction and mat.thickness_mode == "SLAB"
    assert scene.eevee.use_raytracing
    # topaz (B-G 0.014) is below the threshold: no per-channel renders, logged
    assert state.dispersive == {}
    assert any(line.startswith("left out: dispersion of topaz") for line in scene["jm_log"])
    s2, st2 = _build(bpy, tmp_path, n=2, engine="eevee", samples=1, dispersion=0.01)
    [(m2, iors)] = st2.dispersive.items()
    assert m2[setup.PREVIEW_OF] == "JM Gem topaz" and len(set(iors)) == 3
    assert any(line.startswith("dispersion: topaz") for line in s2["jm_log"])
    setup.remove_preview(s2)
    setup.remove_preview(scene)
    # removing the previews removes the materials made for them, not the shared one
    assert not [m.name for m in bpy.data.materials if setup.PREVIEW_OF in m]
    assert "JM Gem topaz" in bpy.data.materials


def test_several_jewels_ordered_per_pixel_by_depth(bpy_empty, tmp_path):
    """Two overlapping jewels: the one nearer the camera is in front wherever they overlap,
    whichever comes first in the composition."""
    bpy = bpy_empty
    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, render, setup

    video, a1 = make_clip(tmp_path, n=2)
    a2 = second_anchors(a1, (5.0, 0.0), "near")
    cfg = config.load(BROOCH)
    png = str(tmp_path / "z.png")
    out = {}
    for key, pairs, push in (
        ("alone", [(cfg, "clip")], None),
        ("behind", [(cfg, "clip"), (cfg, "near")], 0.03),
        ("front", [(cfg, "clip"), (cfg, "near")], -0.03),
    ):
        anchors, _ = media.load_anchor_set(video, [a1, a2])
        scene, state = setup.build_preview(pairs, anchors, engine="cycles", samples=2, scene=bpy.context.scene)
        if push is not None:  # the second jewel farther from (behind) or nearer the camera
            root = next(o for o in scene.objects if o.name == "crystal_brooch_near")
            root.location.z = -push
        out[key] = render.render_frame(scene, scene.frame_start, png).astype(float)
        setup._STATES.pop(scene.name, None)
        bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    video_img = media.read_frame_rgb(video, 0)[:, ::-1].astype(float)
    first = np.abs(out["alone"] - video_img).max(-1) > 40  # where the first jewel is seen
    assert first.sum() > 30
    err_behind = np.abs(out["behind"] - out["alone"])[first].mean()
    err_front = np.abs(out["front"] - out["alone"])[first].mean()
    assert err_behind < 0.5 * err_front, (err_behind, err_front)


# --------------------------------------------------------------------------------------------
# Image-based jewels (a turntable reconstruction) in the preview
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reconstruction(tmp_path_factory):
    """A turntable reconstruction of the synthetic gem (23 views at 8 deg, 64 px), made by the
    command line in a child process (pymeshlab and Blender's libraries clash in one)."""

    from jewel_mirror.turntable import synthetic

    d = tmp_path_factory.mktemp("turntable")
    v, f = synthetic.gem_mesh()
    synthetic.write_capture(d / "capture", v, f, np.arange(-88, 89, 8.0), 64)
    r = reconstruct(d / "capture", d / "gem", "--no-blender", timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return d / "gem"


def test_image_based_jewel_is_checked_and_planned(reconstruction, tmp_path, capsys):
    from jewel_mirror.cli import main
    from jewel_mirror.preview import passes
    from jewel_mirror.turntable.export import is_reconstruction, load_reconstruction, passgraph_of

    assert is_reconstruction(reconstruction) and is_reconstruction(reconstruction / "model.json")
    assert not is_reconstruction(BROOCH) and not is_reconstruction(tmp_path)
    jewel = load_reconstruction(reconstruction / "model.json", name="my gem!")
    assert jewel.name == "my_gem" and jewel.folder == reconstruction.resolve()
    # its pass graph, executed: one colour layer with the captures' lighting, nothing else
    p = passes.plan(passgraph_of(jewel.node, "my_gem/capture", (W, H)))
    assert [(lp.id, lp.kind, lp.draws) for lp in p.layers] == [
        ("JM colour:my_gem/capture", "colour", ("my_gem/capture",))
    ]
    assert p.environment == "none" and p.masks == {} and p.shadows == []
    assert p.composite == [
        {
            "unit": "my_gem/capture",
            "colour": "JM colour:my_gem/capture",
            "mask": None,
            "zscope": None,
            "zkey": "my_gem/capture",
        }
    ]
    # a broken reconstruction: the field and the file named, before Blender starts
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(reconstruction, broken)
    (broken / "strip.png").unlink()
    with pytest.raises(JewelError) as e:
        load_reconstruction(broken)
    assert e.value.field == "model.json.strip" and "strip.png" in str(e.value)
    doc = json.loads((broken / "model.json").read_text())
    (broken / "model.json").write_text(json.dumps(dict(doc, format="something else")))
    with pytest.raises(JewelError) as e:
        load_reconstruction(broken)
    assert e.value.field == "model.json.format"
    video, anchors = make_clip(tmp_path, n=2)
    out = tmp_path / "p.mp4"
    assert main(["preview", str(broken), video, anchors, "--out", str(out)]) == 2
    assert "model.json.format" in capsys.readouterr().err and not out.exists()


def test_image_based_jewel_in_the_preview_follows_the_anchors_turn(bpy_empty, reconstruction, tmp_path):
    """A reconstruction beside a modelled jewel: its capture object under its anchor, drawn by
    its own colour layer, the brooch's environment kept; the angle its material blends at (the
    camera's direction in the object's frame, nodes/ibr.py) is 0 at the anchor's rest pose and
    turns with the anchor; rendered, both jewels show; remove_preview leaves nothing of it."""
    import math

    import mathutils

    bpy = bpy_empty
    from jewel_mirror.domain import config
    from jewel_mirror.preview import media, render, setup
    from jewel_mirror.turntable.export import load_reconstruction

    video, a1 = make_clip(tmp_path, n=2)
    a2 = second_anchors(a1, (14.0, -6.0), "right")
    anchors, frames = media.load_anchor_set(video, [a1, a2])
    gem = load_reconstruction(reconstruction)
    scene, state = setup.build_preview(
        [(gem, "clip"), (config.load(BROOCH), "right")],
        anchors,
        engine="cycles",
        frames=frames,
        scene=bpy.context.scene,
    )
    obj = bpy.data.objects["gem:capture"]
    empty = obj.parent.parent
    assert obj.parent.name == "gem" and empty["jewel_mirror_anchor"] == "clip"
    assert obj.active_material.node_tree.nodes.get("JM Image-Based") is not None
    assert "JM colour:gem/capture" in [vl.name for vl in scene.view_layers]
    assert state.plan.environment == "live"  # the brooch reflects: its cube map is kept
    assert [c.name for c in obj.users_collection] == ["JM gem/capture"]
    depth = -empty.location.z
    assert scene.camera.data.clip_start < 0.5 * depth  # a small jewel near the camera is drawn

    def angle():
        bpy.context.view_layer.update()
        p = obj.matrix_world.inverted() @ scene.camera.matrix_world.translation
        return math.degrees(math.atan2(-p.x, -p.y))

    scene.frame_set(scene.frame_start)
    empty.animation_data_clear()  # turn the anchor by hand (its tracked rotation is ~0)
    empty.rotation_quaternion = (1, 0, 0, 0)
    rest = angle()
    assert abs(rest) < 6.0  # only the parallax of an anchor off the optical axis
    empty.rotation_quaternion = mathutils.Quaternion((0, 1, 0), math.radians(30.0))
    assert abs(abs(angle() - rest) - 30.0) < 1.0
    empty.rotation_quaternion = (1, 0, 0, 0)
    setup._set_engine(scene, "cycles", 2)
    img = render.render_frame(scene, scene.frame_start, str(tmp_path / "f.png")).astype(int)
    video_img = np.array(bpy.data.images["JM Video"].pixels[:]).reshape(H, W, 4)[::-1, :, :3]
    changed = np.abs(img - video_img * 255).max(-1) > 40
    for name, e in (("clip", empty), ("right", bpy.data.objects["Anchor crystal_brooch"])):
        x, y = np.round(_pixel_of(scene, e, anchors[name])).astype(int)
        assert changed[max(0, y - 3) : y + 4, max(0, x - 3) : x + 4].any(), name
    bpy.data.scenes.new("designer's scene")  # Blender keeps at least one scene
    setup.remove_preview(scene)
    assert not [
        d for coll in (bpy.data.materials, bpy.data.node_groups, bpy.data.images) for d in coll if setup.PREVIEW_OF in d
    ]
