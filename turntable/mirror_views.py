# SPDX-License-Identifier: GPL-3.0-or-later
"""Views of an image-based jewel as the runtime mirror draws them (headless Chromium, the
``mirror`` command's :class:`~jewel_mirror.mirror.cli.Session`), from the capture camera at any
turntable angle: what the benchmark and the tests compare with the captures.

The runtime is driven through its real inputs: a video (one frame per view) and a rigid
ANCHORS.json whose per-frame pose is the rig's at that angle (:func:`~.camera.view_pose`) and
whose intrinsics are the capture's, both written mirrored so that the mirror's own left-right
flip (docs/anchors.md) gives back the capture's camera exactly. Every view is rendered over a
black and over a white video: the two give the runtime's premultiplied colour and coverage
per pixel (the page composites in linear light), and :func:`over` puts them on any backdrop
(the capture's background for a comparison with a photograph).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from .camera import view_pose

# glTF (metres) -> the jewel's frame (Blender's axes, mm) is 1000 * G^T
_G = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
_F = np.diag([-1.0, 1, 1])
_C = np.diag([1.0, -1, -1])


def srgb_to_linear(x):
    x = np.asarray(x, np.float64) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x):
    x = np.clip(x, 0.0, 1.0)
    y = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.clip(255 * y + 0.5, 0, 255).astype(np.uint8)


def anchor_record(K, camera: dict, angle: float, index: int, size) -> dict:
    """The rigid anchor record that makes the mirror draw the glTF jewel from the capture
    camera at turntable ``angle`` (the mirror flips x: the record is the flipped pose)."""
    from ..tracking.homography import quaternion_from_matrix

    T = view_pose(camera, angle)
    R = _F @ T[:3, :3] @ _G.T @ _C @ _F
    p = _F @ T[:3, 3]
    q = quaternion_from_matrix(R)
    w, h = size
    return {
        "index": index,
        "time": index / 10.0,
        "lost": False,
        "confidence": 1.0,
        "anchor": [float((w - 1) / 2), float((h - 1) / 2)],
        "homography": np.eye(3).tolist(),
        "rotation": {"quaternion": [float(v) for v in q], "matrix": R.tolist()},
        "position_mm": [float(v) for v in p],
        "condition": None,
    }


def write_inputs(folder: Path, K, camera: dict, angles, size, backdrops) -> tuple[Path, Path]:
    """The video (one frame per (backdrop, angle), each backdrop an RGB image of ``size``, stored
    flipped) and its rigid ANCHORS.json; returns their paths."""
    import cv2

    from ..tracking.anchors import write_anchors

    w, h = size
    video = folder / "views.avi"
    vw = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (w, h))
    vw.set(cv2.VIDEOWRITER_PROP_QUALITY, 100)
    frames = []
    for b in backdrops:
        for a in angles:
            vw.write(np.ascontiguousarray(b[:, ::-1, ::-1]))
            frames.append(anchor_record(K, camera, a, len(frames), size))
    vw.release()
    Km = np.array(K, float)
    Km[0, 2] = (w - 1) - Km[0, 2]  # the mirror flips it back
    Km[0, 1] = -Km[0, 1]
    doc = {
        "format": "jewel_mirror.anchors",
        "version": 1,
        "tracker": "rigid-cylinder",
        "video": video.name,
        "frame_size": [w, h],
        "fps": 10.0,
        "frame_count": len(frames),
        "intrinsics": Km.tolist(),
        "intrinsics_source": "the turntable capture's calibration",
        "region": [0.0, 0.0, float(w), float(h)],
        "anchor": [float((w - 1) / 2), float((h - 1) / 2)],
        "radius_mm": 10.0,
        "options": {},
        "summary": {"lost_frames": 0, "mean_confidence": 1.0, "seconds": 0.0},
        "frames": frames,
    }
    anchors = folder / "views.ANCHORS.json"
    write_anchors(anchors, doc)
    return video, anchors


def render(reconstruction, angles, gl: str = "swiftshader", log=None):
    """The runtime's views of a reconstruction folder (with its ``jewel.glb``) from the capture
    camera at ``angles``: ``(colour, alpha)`` per view, premultiplied linear RGB (H, W, 3) and
    coverage (H, W), floats, and the page's ms per frame (median)."""
    import json

    from ..mirror.cli import Session

    folder = Path(reconstruction)
    m = json.loads((folder / "model.json").read_text(encoding="utf-8"))
    K = np.array(
        [
            [m["intrinsics"]["fx"], 0, m["intrinsics"]["cx"]],
            [0, m["intrinsics"]["fy"], m["intrinsics"]["cy"]],
            [0, 0, 1],
        ]
    )
    if "camera" in m.get("pass_node", {}):
        K = np.array(m["pass_node"]["camera"]["intrinsics"], float)
    w, h = m["image_size"]
    black, white = np.zeros((h, w, 3), np.uint8), np.full((h, w, 3), 255, np.uint8)
    n = len(angles)
    with tempfile.TemporaryDirectory(prefix="jm_views_") as tmp:
        video, anchors = write_inputs(Path(tmp), K, m["camera"], list(angles), (w, h), [black, white])
        with Session([(folder / "jewel.glb", "views")], str(video), [("views", anchors)], size=(w, h), gl=gl) as s:
            shots, ms = [], []
            for i in range(2 * n):
                img, stats = s.render(i)
                shots.append(img)
                if isinstance(stats, dict) and isinstance(stats.get("ms"), (int, float)):
                    ms.append(float(stats["ms"]))
            if log is not None:
                log.extend(s.log + [f"console: {e}" for e in s.console_errors()])
    out = []
    for k in range(n):
        b, wh = srgb_to_linear(shots[k]), srgb_to_linear(shots[n + k])
        alpha = np.clip(1.0 - (wh - b).mean(2), 0.0, 1.0)
        out.append((b, alpha))
    return out, (float(np.median(ms)) if ms else float("nan"))


def over(colour, alpha, backdrop) -> np.ndarray:
    """The runtime's view (:func:`render`) on ``backdrop`` (RGB uint8), composited in linear
    light as the page composites it over the video: an sRGB uint8 picture."""
    return linear_to_srgb(colour + (1.0 - alpha)[..., None] * srgb_to_linear(backdrop))


def export(model, out) -> Path:
    """A reconstruction folder as ``python -m jewel_mirror turntable`` writes it (model files,
    then ``jewel.glb`` by the Blender stage in a child process) for a :class:`~.pipeline.Model`
    already made (e.g. of a subset of a capture's views)."""

    from . import pipeline

    st = pipeline.Staging(Path(out))
    try:
        pipeline.write_model_files(model, st)
        pipeline.export_preview(st)
        st.commit()
    except BaseException:
        st.discard()
        raise
    return Path(out)


def set_blend(folder, mode: str) -> None:
    """The reconstruction's pass graph with another blend mode (what the runtime reads)."""
    import json

    p = Path(folder) / "jewel.passgraph.json"
    g = json.loads(p.read_text(encoding="utf-8"))
    for q in g["passes"]:
        if q["kind"] == "image_based":
            q["params"]["blend"] = mode
    p.write_text(json.dumps(g), encoding="utf-8")
