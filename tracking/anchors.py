# SPDX-License-Identifier: GPL-3.0-or-later
"""ANCHORS.json: build, validate, write atomically, read.

The format is documented by ``schemas/anchors.schema.json`` (JSON Schema 2020-12). Pixel
coordinates are those of the video *as stored* (not mirrored); the Blender importer applies the
mirror flip, once. Writing goes to a temporary file in the target folder, then ``os.replace``,
so a failed run never leaves a partial file.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from ..domain.config import write_atomic
from ..domain.errors import JewelError

SCHEMA_PATH = Path(__file__).resolve().parent.parent / "schemas" / "anchors.schema.json"


def _r(v, nd=6):
    return float(round(float(v), nd))


def frame_record(res) -> dict:
    """JSON record of one tracked frame (a ``FrameResult`` or the rigid equivalent)."""
    lost = bool(res.lost) or res.anchor is None
    rec = {
        "index": int(res.index),
        "time": _r(res.time),
        "lost": lost,
        "confidence": 0.0 if lost else _r(min(max(res.confidence, 0.0), 1.0), 4),
        "anchor": None,
        "homography": None,
        "rotation": None,
    }
    if not lost:
        rec["anchor"] = [_r(res.anchor[0], 4), _r(res.anchor[1], 4)]
        if res.homography is not None and np.all(np.isfinite(res.homography)):
            rec["homography"] = [[_r(v, 9) for v in row] for row in np.asarray(res.homography)]
        if res.rotation is not None and np.all(np.isfinite(res.rotation)):
            from .homography import quaternion_from_matrix

            R = np.asarray(res.rotation, float)
            rec["rotation"] = {
                "quaternion": [_r(v, 8) for v in quaternion_from_matrix(R)],
                "matrix": [[_r(v, 8) for v in row] for row in R],
            }
        pos = getattr(res, "position", None)
        if pos is not None:
            rec["position_mm"] = [_r(v, 4) for v in pos]
    cond = getattr(res, "condition", None)
    rec["condition"] = None if lost or cond is None or not math.isfinite(cond) else _r(cond, 3)
    if getattr(res, "note", ""):
        rec["note"] = str(res.note)
    return rec


def build_document(
    results,
    *,
    tracker: str,
    video: str,
    frame_size,
    fps: float,
    K,
    region,
    anchor,
    intrinsics_source: str = "",
    options: dict | None = None,
    seconds: float | None = None,
    radius_mm: float | None = None,
) -> dict:
    frames = [frame_record(r) for r in results]
    good = [f["confidence"] for f in frames if not f["lost"]]
    doc = {
        "format": "jewel_mirror.anchors",
        "version": 1,
        "tracker": tracker,
        "video": os.path.basename(str(video)),
        "frame_size": [int(frame_size[0]), int(frame_size[1])],
        "fps": _r(fps),
        "frame_count": len(frames),
        "intrinsics": [[_r(v, 6) for v in row] for row in np.asarray(K, float)],
        "intrinsics_source": intrinsics_source,
        "region": [_r(v, 3) for v in region],
        "anchor": [_r(v, 3) for v in anchor],
        "options": options or {},
        "summary": {
            "lost_frames": sum(f["lost"] for f in frames),
            "mean_confidence": _r(np.mean(good), 4) if good else 0.0,
        },
        "frames": frames,
    }
    if seconds is not None:
        doc["summary"]["seconds"] = _r(seconds, 3)
    if radius_mm is not None:
        doc["radius_mm"] = _r(radius_mm, 4)
    return doc


def validate(doc: dict, file: str | None = None) -> dict:
    """Check ``doc`` against the schema (jsonschema when installed) plus the numeric rules the
    schema cannot say: finite numbers, unit quaternions, orthonormal matrices."""
    try:
        import jsonschema
    except ImportError:  # e.g. inside Blender: the numeric checks below still run
        jsonschema = None
    if jsonschema is not None:
        errors = sorted(_validator(jsonschema).iter_errors(doc), key=lambda e: list(e.path))
        if errors:
            e = errors[0]
            path = ".".join(str(p) for p in e.path) or "(document)"
            raise JewelError(
                path,
                e.instance if not isinstance(e.instance, (dict, list)) else "...",
                f"valid ANCHORS.json ({e.message[:160]})",
                file,
            )
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
        raise JewelError("frames", None, "a list of frame records", file)
    for i, f in enumerate(doc["frames"]):
        where = f"frames[{i}]"
        if f.get("lost"):
            if f.get("anchor") is not None or f.get("rotation") is not None:
                raise JewelError(where, "lost frame with a pose", "null anchor/rotation", file)
            continue
        a = f.get("anchor")
        if not (isinstance(a, list) and len(a) == 2 and all(_finite(v) for v in a)):
            raise JewelError(f"{where}.anchor", a, "two finite pixel coordinates", file)
        rot = f.get("rotation")
        if rot is not None:
            q = np.asarray(rot["quaternion"], float)
            R = np.asarray(rot["matrix"], float)
            if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1) > 1e-4:
                raise JewelError(
                    f"{where}.rotation.quaternion", rot["quaternion"], "a unit quaternion [w, x, y, z]", file
                )
            if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-4):
                raise JewelError(f"{where}.rotation.matrix", "...", "an orthonormal 3x3 matrix", file)
    return doc


_VALIDATOR = None


def _validator(jsonschema):
    """The schema's validator, made once, with its local references (``#/$defs/...``) written
    out in place: the same checks and messages, without resolving a reference at every frame
    (the references are not recursive)."""
    global _VALIDATOR
    if _VALIDATOR is None:
        schema = json.loads(SCHEMA_PATH.read_text())
        defs = schema.get("$defs", {})

        def inline(node, depth=0):
            if depth > 20:
                raise ValueError("recursive schema references")
            if isinstance(node, list):
                return [inline(v, depth) for v in node]
            if not isinstance(node, dict):
                return node
            node = {k: inline(v, depth) for k, v in node.items()}
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/") and ref[8:] in defs:
                target = inline(defs[ref[8:]], depth + 1)
                del node["$ref"]
                if set(node) - {"description"} or not isinstance(target, dict):
                    node["allOf"] = [target]  # other keywords beside the reference: both apply
                else:
                    node = {**target, **node}
            return node

        try:
            flat = inline(schema)
        except ValueError:
            flat = schema
        _VALIDATOR = jsonschema.Draft202012Validator(flat)
    return _VALIDATOR


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def write_anchors(path, doc: dict) -> str:
    """Validate and write ``doc`` atomically (temporary file + ``os.replace``)."""
    validate(doc)
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise JewelError("--out", path, "a file in an existing folder")
    text = json.dumps(doc, indent=1, sort_keys=True, allow_nan=False) + "\n"
    try:
        write_atomic(path, text)
    except OSError as e:
        raise JewelError("--out", path, f"a writable file ({e.strerror})") from None
    return path


def read_anchors(path) -> dict:
    """Read and validate an ANCHORS.json; :class:`JewelError` on any problem."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except FileNotFoundError:
        raise JewelError("anchors", path, "an existing ANCHORS.json file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise JewelError("anchors", path, f"a readable JSON file ({e})") from None
    return validate(doc, path)
