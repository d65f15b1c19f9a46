# SPDX-License-Identifier: GPL-3.0-or-later
"""Tracking operators on the bpy module: track a clip, import ANCHORS.json, bad input."""

import math

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.blender

from jewel_mirror.tracking.synthetic import make_sequence, write_video  # noqa: E402


@pytest.fixture
def scene():
    """A factory-empty scene with the tracking operators registered (on their own, so these
    tests do not depend on the rest of the extension)."""
    from jewel_mirror.operators import tracking as ops

    bpy.ops.wm.read_factory_settings(use_empty=True)
    mine = [c for c in ops.CLASSES if not getattr(c, "is_registered", False)]
    for cls in mine:
        bpy.utils.register_class(cls)
    yield bpy
    for cls in reversed(mine):
        bpy.utils.unregister_class(cls)


@pytest.fixture(scope="module")
def clip_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("clip")
    s = make_sequence(160, 120, 8, occluder=(4, 5, True))
    return s, write_video(s.frames, str(d / "mirror.avi"))


@pytest.mark.matrix  # every Blender of the matrix (make test)
def test_track_then_import(scene, clip_file, tmp_path):
    s, path = clip_file
    clip = bpy.data.movieclips.load(path)
    out = tmp_path / "ANCHORS.json"
    assert bpy.ops.jewel.track_clip(clip=clip.name, region=s.region, anchor=s.anchor, filepath=str(out)) == {"FINISHED"}
    assert out.exists()
    assert bpy.ops.jewel.import_anchors(filepath=str(out), mirror=True) == {"FINISHED"}
    empty = bpy.context.view_layer.objects.active
    cam = bpy.context.scene.camera
    assert empty.parent == cam and cam.data.background_images[0].use_flip_x
    assert cam.data.background_images[0].clip is not None
    from jewel_mirror.addon.compat import action_fcurves

    fc = {(c.data_path, c.array_index): c for c in action_fcurves(empty.animation_data.action)}
    assert ("rotation_quaternion", 0) in fc and ("hide_render", 0) in fc
    assert fc[("hide_render", 0)].evaluate(5 + 1) == 1.0  # frame 5 lost (frame_start 1)
    assert fc[("hide_render", 0)].evaluate(1) == 0.0
    # frame 0: anchor on its (mirrored) pixel ray at the distance, in front of the camera
    loc = [fc[("location", i)].evaluate(1) for i in range(3)]
    assert abs(math.dist(loc, (0, 0, 0)) - 0.5) < 1e-4 and loc[2] < 0
    # the anchor is right of centre in the video, so left of centre once mirrored
    assert s.anchor[0] > 80 and loc[0] < 0
    # projecting with the Blender camera gives the mirrored pixel
    from bpy_extras.object_utils import world_to_camera_view

    bpy.context.scene.frame_set(1)
    co = world_to_camera_view(bpy.context.scene, cam, empty.matrix_world.translation)
    px = co.x * 160 - 0.5
    assert abs(px - (159 - s.anchor[0])) < 0.05


@pytest.mark.matrix  # every Blender of the matrix (make test)
def test_bad_input_is_reported(scene, clip_file, tmp_path):
    s, path = clip_file
    clip = bpy.data.movieclips.load(path)
    out = tmp_path / "A.json"
    with pytest.raises(RuntimeError, match="anchor"):
        bpy.ops.jewel.track_clip(clip=clip.name, region=s.region, anchor=(1, 1), filepath=str(out))
    assert not out.exists()
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(RuntimeError, match="JSON"):
        bpy.ops.jewel.import_anchors(filepath=str(tmp_path / "bad.json"))


@pytest.mark.slow
def test_blender_rendered_cloth_ground_truth(tmp_path):
    """A cloth rendered by Cycles (1 sample, 160x120, 6 frames), ground truth from the mesh
    vertex projected by Blender's own camera: rigidly tilting (orientation checked), then
    also waving out of plane (anchor checked; the plane's rotation is no longer the surface's)."""
    from jewel_mirror.tracking.blender_sequence import render_sequence
    from jewel_mirror.tracking.cloth import track_frames
    from jewel_mirror.tracking.homography import rotation_angle_deg

    for wave in (0.0, 0.04):
        seq = render_sequence(str(tmp_path / f"w{wave}"), width=160, height=120, n_frames=6, samples=1, wave=wave)
        assert len(seq.frames) == 6 and seq.frames[0].shape == (120, 160, 3)
        res = track_frames(seq.frames, seq.region, seq.anchor, seq.K)
        err = [np.linalg.norm(r.anchor - a) for r, a in zip(res, seq.anchors) if not r.lost]
        assert len(err) == 6 and max(err) < 0.5
        if wave == 0.0:
            ang = [rotation_angle_deg(r.rotation, R) for r, R in zip(res, seq.rotations)]
            assert max(ang) < 1.5
