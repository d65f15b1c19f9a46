# SPDX-License-Identifier: GPL-3.0-or-later
"""The mirror camera in Blender and the anchor's pose under it, for the anchors' import
(``jewel.import_anchors``) and the mirror preview. Conventions, each applied in exactly one
place (:func:`anchor_to_camera`):

* **Mirror.** ANCHORS.json holds pixels of the video as recorded (not mirrored). With
  ``mirror`` on (default, a virtual mirror shows the user flipped), the background image is
  shown with ``use_flip_x`` and every anchor is flipped with it: ``x -> (W - 1) - x``, the
  principal point likewise, and rotations are conjugated by the reflection ``diag(-1, 1, 1)``
  (which keeps them proper rotations). Nothing else flips.
* **Axes.** OpenCV camera axes (x right, y down, z forward) become Blender camera axes
  (x right, y up, z backward) by ``diag(1, -1, -1)``. The Empty's rest orientation is the
  camera's: its +Z points back at the camera (the cloth's normal on the first frame).
* **Depth.** A cloth anchor sits on its pixel's ray at ``distance`` metres; a rigid anchor uses
  the tracked ``position_mm``.
* **Lost frames.** The Empty holds the last good pose (keyframed) and is keyframed hidden
  (``hide_viewport`` and ``hide_render`` True). Blender does *not* pass hiding on to children:
  a jewel parented to the Empty stays visible (at the held pose) unless its own objects are
  keyframed hidden as well. The mirror preview does that for every mesh of the jewel
  (:func:`jewel_mirror.preview.setup.build_preview`); a jewel parented by hand must be given
  the same ``hide_viewport``/``hide_render`` keys (e.g. copied from the Empty's).
"""

from __future__ import annotations


def anchor_to_camera(frame: dict, doc: dict, distance: float, mirror: bool):
    """Location (Blender camera axes, metres) and rotation matrix (3x3, Blender camera axes)
    of one ANCHORS.json frame. The mirror flip and axis change happen here and only here."""
    import numpy as np

    W, _H = doc["frame_size"]
    K = np.array(doc["intrinsics"], float)
    x, y = frame["anchor"]
    F = np.diag([-1.0, 1.0, 1.0])
    if mirror:
        x = (W - 1) - x
        K = K.copy()
        K[0, 2] = (W - 1) - K[0, 2]
        K[0, 1] = -K[0, 1]
    if frame.get("position_mm") is not None:
        X = np.array(frame["position_mm"], float) / 1000.0
        if mirror:
            X = F @ X
    else:
        ray = np.linalg.solve(K, [x, y, 1.0])
        X = distance * ray / np.linalg.norm(ray)
    R = np.eye(3) if frame.get("rotation") is None else np.array(frame["rotation"]["matrix"], float)
    if mirror:
        R = F @ R @ F
    C = np.diag([1.0, -1.0, -1.0])
    return C @ X, C @ R @ C


def camera_data(name: str, fx: float, cx: float, cy: float, size):
    """Blender camera data of a pinhole camera with focal length ``fx`` and principal point
    (``cx``, ``cy``) in pixels (OpenCV: pixel centres at integers) for an image ``size`` (W, H)."""
    import bpy

    W, H = (int(v) for v in size)
    data = bpy.data.cameras.new(name)
    data.sensor_fit = "HORIZONTAL" if W >= H else "VERTICAL"
    data.sensor_width = 36.0
    data.sensor_height = 36.0
    side = max(W, H)
    data.lens = float(fx) * 36.0 / side
    # shifts in units of the larger image side; pixel centre convention (0 = first pixel)
    data.shift_x = -((float(cx) + 0.5) - W / 2) / side
    data.shift_y = ((float(cy) + 0.5) - H / 2) / side
    return data


def setup_camera(context, doc: dict, clip, mirror: bool):
    """A camera matching the intrinsics, with the clip as background (flipped if mirrored)."""
    import bpy

    W, H = doc["frame_size"]
    K = doc["intrinsics"]
    fx, cx, cy = K[0][0], K[0][2], K[1][2]
    if mirror:
        cx = (W - 1) - cx
    scene = context.scene
    scene.render.resolution_x, scene.render.resolution_y = int(W), int(H)
    scene.render.resolution_percentage = 100
    scene.render.fps = max(1, int(round(doc["fps"])))
    cam_data = camera_data("JewelMirror Camera", fx, cx, cy, (W, H))
    cam = bpy.data.objects.new("JewelMirror Camera", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    if clip is not None:
        cam_data.show_background_images = True
        bg = cam_data.background_images.new()
        bg.source = "MOVIE_CLIP"
        bg.clip = clip
        bg.use_camera_clip = False
        bg.use_flip_x = bool(mirror)
        bg.frame_method = "FIT"
        bg.alpha = 1.0
    return cam
