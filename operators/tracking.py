# SPDX-License-Identifier: GPL-3.0-or-later
"""Tracking operators: run the tracker on a Movie Clip, import ANCHORS.json as an animated Empty.

``jewel.track_clip`` runs :mod:`jewel_mirror.tracking` (cloth mesh, or the rigid cylinder) on a
Movie Clip's file and writes ANCHORS.json. Invoked from the UI with a region set it is modal: a
timer processes frames in slices of about 1/20 s, the window manager's progress bar and the
area header follow, ESC cancels (no file is written). Invoked without a region it first opens
its properties dialog (region and anchor in pixels of the first frame) and then runs in one
call with the progress cursor, as it does when executed from scripts and tests.

``jewel.import_anchors`` builds, under a camera matching the intrinsics, an Empty keyframed per
video frame (``location`` and ``rotation_quaternion``), with the video as the camera's
background image; the conventions (mirror, axes, depth, lost frames) are
:mod:`jewel_mirror.addon.camera`'s.
"""

from __future__ import annotations

import os
import time

import bpy
from bpy.props import BoolProperty, FloatProperty, FloatVectorProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..addon.camera import anchor_to_camera, setup_camera
from ..domain.errors import JewelError


def _clip_path(clip) -> str:
    return bpy.path.abspath(clip.filepath, library=clip.library)


class _TrackJob:
    """One tracking run, advanced in slices (modal) or to the end (execute)."""

    def __init__(self, video, region, anchor, out, rigid=False, radius=30.0, max_frames=0):
        from ..tracking.cli import parse_anchor, parse_region
        from ..tracking.homography import default_intrinsics
        from ..tracking.video import VideoReader

        self.reader = VideoReader(video)
        w, h = self.reader.width, self.reader.height
        self.region = parse_region(",".join(repr(float(v)) for v in region), w, h)
        self.anchor = parse_anchor(",".join(repr(float(v)) for v in anchor), self.region)
        self.K = default_intrinsics(w, h)
        self.out, self.video, self.rigid, self.radius = out, video, rigid, radius
        self.total = self.reader.frame_count or 1
        if max_frames > 0:
            self.total = min(self.total, max_frames)
        self.max_frames = max_frames
        self.frames = iter(self.reader)
        first = next(self.frames)
        if rigid:
            from ..tracking.rigid import CylinderTracker

            self.tracker = CylinderTracker(first, self.region, self.anchor, self.K, radius, fps=self.reader.fps)
        else:
            from ..tracking.cloth import ClothTracker

            self.tracker = ClothTracker(first, self.region, self.anchor, self.K, fps=self.reader.fps)
        self.results = [self.tracker.first]
        self.t0 = time.perf_counter()
        self.done = False

    def advance(self, budget_s: float) -> bool:
        """Track frames for about ``budget_s`` seconds; True when the video is finished."""
        from ..tracking.cloth import FrameResult

        t_end = time.perf_counter() + budget_s
        while not self.done and time.perf_counter() < t_end:
            if self.max_frames and len(self.results) >= self.max_frames:
                self.done = True
                break
            frame = next(self.frames, None)
            if frame is None:
                self.done = True
                break
            try:
                self.results.append(self.tracker.step(frame))
            except Exception as e:  # noqa: BLE001 - a lost frame, not a crash
                self.tracker.lost = True
                i = len(self.results)
                self.results.append(FrameResult(i, i / self.reader.fps, True, 0.0, note=f"internal error: {e}"))
        return self.done

    def finish(self) -> str:
        from ..tracking.anchors import build_document, write_anchors

        self.reader.close()
        doc = build_document(
            self.results,
            tracker="rigid-cylinder" if self.rigid else "cloth",
            video=self.video,
            frame_size=(self.reader.width, self.reader.height),
            fps=self.reader.fps,
            K=self.K,
            region=self.region,
            anchor=self.anchor,
            intrinsics_source="default: focal = 1.2 * max(width, height) px, centred",
            radius_mm=self.radius if self.rigid else None,
        )
        return write_anchors(self.out, doc)

    def cancel(self):
        self.reader.close()

    @property
    def lost(self) -> int:
        return sum(r.lost for r in self.results)


class JEWEL_OT_track_clip(bpy.types.Operator):
    """Track a jewel anchor through a Movie Clip and write ANCHORS.json (ESC cancels)"""

    bl_idname = "jewel.track_clip"
    bl_label = "Track Jewel Anchor"
    bl_options = {"REGISTER", "UNDO"}

    clip: StringProperty(name="Movie Clip", description="Name of the clip (default: the active one)")
    region: FloatVectorProperty(
        name="Region", size=4, default=(0, 0, 0, 0), description="X0, Y0, X1, Y1 on the first frame, pixels"
    )
    anchor: FloatVectorProperty(name="Anchor", size=2, default=(0, 0), description="Anchor on the first frame, pixels")
    filepath: StringProperty(name="ANCHORS.json", subtype="FILE_PATH", default="//ANCHORS.json")
    rigid: BoolProperty(
        name="Rigid Cylinder", default=False, description="Wrist/neck cylinder model instead of the cloth mesh"
    )
    radius: FloatProperty(name="Radius (mm)", default=30.0, min=1.0, max=500.0)
    max_frames: IntProperty(name="Max Frames", default=0, min=0, description="0: all frames")

    _timer = None
    _job = None

    @classmethod
    def poll(cls, context):
        return len(bpy.data.movieclips) > 0

    def _find_clip(self, context):
        if self.clip:
            clip = bpy.data.movieclips.get(self.clip)
            if clip is None:
                raise JewelError("clip", self.clip, "the name of a Movie Clip in this file")
            return clip
        clip = getattr(context, "edit_movieclip", None) or context.scene.active_clip
        if clip is None:
            clip = bpy.data.movieclips[0] if bpy.data.movieclips else None
        if clip is None:
            raise JewelError("clip", None, "a Movie Clip")
        return clip

    def _start(self, context) -> bool:
        try:
            clip = self._find_clip(context)
            out = bpy.path.abspath(self.filepath)
            if not os.path.isdir(os.path.dirname(os.path.abspath(out))):
                raise JewelError("filepath", self.filepath, "a file in an existing folder")
            self._job = _TrackJob(
                _clip_path(clip), self.region, self.anchor, out, self.rigid, self.radius, self.max_frames
            )
        except JewelError as e:
            self.report({"ERROR"}, str(e))
            return False
        return True

    def _finish(self, context):
        job = self._job
        try:
            path = job.finish()
        except JewelError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Tracked {len(job.results)} frames ({job.lost} lost) -> {path}")
        return {"FINISHED"}

    def execute(self, context):
        """Run to the end in one call (scripts, tests, the dialog's OK), with the progress
        cursor when there is a window manager."""
        if not self._start(context):
            return {"CANCELLED"}
        wm = context.window_manager if context.window else None
        if wm:
            wm.progress_begin(0, max(self._job.total, 1))
        try:
            while not self._job.advance(0.2):
                if wm:
                    wm.progress_update(min(len(self._job.results), self._job.total))
        finally:
            if wm:
                wm.progress_end()
        return self._finish(context)

    def invoke(self, context, event):
        if not any(self.region):  # nothing marked yet: ask, then execute
            return context.window_manager.invoke_props_dialog(self)
        if not self._start(context):
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, max(self._job.total, 1))
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            self._stop(context)
            self._job.cancel()
            self.report({"WARNING"}, "Tracking cancelled; no file written")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        done = self._job.advance(0.05)
        wm.progress_update(min(len(self._job.results), self._job.total))
        if context.area:
            context.area.header_text_set(
                f"Tracking: {len(self._job.results)}/{self._job.total} frames, " f"{self._job.lost} lost (ESC cancels)"
            )
        if done:
            self._stop(context)
            return self._finish(context)
        return {"RUNNING_MODAL"}

    def _stop(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        if context.area:
            context.area.header_text_set(None)


class JEWEL_OT_import_anchors(bpy.types.Operator, ImportHelper):
    """Import ANCHORS.json as an animated Empty under a matching camera, with the video as
    background"""

    bl_idname = "jewel.import_anchors"
    bl_label = "Import Jewel Anchors"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    mirror: BoolProperty(
        name="Mirror",
        default=True,
        description="Show the video flipped horizontally, as a mirror does " "(anchors are flipped with it)",
    )
    distance: FloatProperty(
        name="Distance (m)", default=0.5, min=0.01, max=100.0, description="Depth of a cloth anchor from the camera"
    )
    frame_start: IntProperty(name="Start Frame", default=1, description="Scene frame of the video's first frame")
    video: StringProperty(
        name="Video",
        subtype="FILE_PATH",
        description="Video file (default: a loaded Movie Clip with the file "
        "name recorded in ANCHORS.json, else that file next to "
        "ANCHORS.json)",
    )

    @classmethod
    def poll(cls, context):
        return context.scene is not None and context.mode == "OBJECT"

    def execute(self, context):
        import mathutils

        from ..tracking.anchors import read_anchors

        try:
            doc = read_anchors(bpy.path.abspath(self.filepath))
        except JewelError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        video = (
            bpy.path.abspath(self.video)
            if self.video
            else os.path.join(os.path.dirname(bpy.path.abspath(self.filepath)), doc["video"])
        )
        clip = None
        if not self.video:  # a clip of that name already in the file wins
            for c in bpy.data.movieclips:
                if os.path.basename(bpy.path.abspath(c.filepath)) == doc["video"]:
                    clip = c
                    break
        if clip is not None:
            clip.frame_start = self.frame_start
        elif os.path.isfile(video):
            try:
                clip = bpy.data.movieclips.load(video, check_existing=True)
                clip.frame_start = self.frame_start
            except RuntimeError as e:
                self.report({"WARNING"}, f"Video not loaded as background: {e}")
        else:
            self.report({"WARNING"}, f"Video {video} not found: no background image")
        cam = setup_camera(context, doc, clip, self.mirror)
        empty = bpy.data.objects.new(f"Anchor {doc['video']}", None)
        empty.empty_display_type = "ARROWS"
        empty.empty_display_size = 0.02
        empty.rotation_mode = "QUATERNION"
        empty.parent = cam
        context.scene.collection.objects.link(empty)
        empty["jewel_mirror_anchors"] = bpy.path.abspath(self.filepath)
        empty["jewel_mirror_mirror"] = bool(self.mirror)
        last = None
        n_lost = 0
        for f in doc["frames"]:
            frame = self.frame_start + f["index"]
            if not f["lost"]:
                loc, R = anchor_to_camera(f, doc, self.distance, self.mirror)
                last = (mathutils.Vector(loc), mathutils.Matrix(R.tolist()).to_quaternion())
            else:
                n_lost += 1
            if last is None:
                continue
            empty.location, empty.rotation_quaternion = last
            empty.hide_viewport = empty.hide_render = bool(f["lost"])
            for path in ("location", "rotation_quaternion", "hide_viewport", "hide_render"):
                empty.keyframe_insert(path, frame=frame)
        context.scene.frame_start = self.frame_start
        context.scene.frame_end = self.frame_start + len(doc["frames"]) - 1
        if clip is not None:
            context.scene.active_clip = clip
        for o in context.selected_objects:
            o.select_set(False)
        empty.select_set(True)
        context.view_layer.objects.active = empty
        self.report(
            {"INFO"},
            f"Imported {len(doc['frames'])} frames ({n_lost} lost) " f"{'mirrored' if self.mirror else 'not mirrored'}",
        )
        return {"FINISHED"}


CLASSES = (JEWEL_OT_track_clip, JEWEL_OT_import_anchors)
