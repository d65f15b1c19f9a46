# SPDX-License-Identifier: GPL-3.0-or-later
"""A local HTTP server for the runtime mirror, on 127.0.0.1 and a free port.

Routes (nothing else is served; files only from the folders registered, never above them):

* ``/runtime/...``: the page (``runtime/``); its three.js (``runtime/vendor/three/``, copied by
  the set-up) from the pinned npm package when that copy is missing (a checkout before
  ``make setup``);
* ``/data/preview_env/...``: the bundled fixed environment shots;
* ``/files/K/NAME``: files of a registered folder K (a jewel's export, anchors, an overlay);
* ``/video/K/info`` and ``/video/K/frame/I``: the frame server of a registered video, decoded
  with OpenCV (the frames the Blender preview reads): ``info`` is JSON ``{name, width, height,
  fps, frames}``, a frame is ``width * height`` RGBA bytes, top row first; ``/video/K/mirrored/I``
  is the same frame as the mirror shows it, flipped left to right, bottom row first (the order of
  a WebGL texture's rows: the page uploads it straight into its picture); a video that does not
  decode answers 400 with ``{file, field, got, expected}``;
* ``POST /sink/I``: frame I's pixels from a headless page, handed to :meth:`MirrorServer.take`.
"""

from __future__ import annotations

import json
import mimetypes
import os
import queue
import sys
import threading
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np

from ..domain.errors import JewelError

ROOT = Path(__file__).resolve().parent.parent
RUNTIME = ROOT / "runtime"
SHOTS = ROOT / "data" / "preview_env"
NODE_THREE = ROOT / "node_modules" / "three"
TYPES = {
    ".js": "text/javascript",
    ".mjs": "text/javascript",
    ".json": "application/json",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
    ".bin": "application/octet-stream",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".html": "text/html; charset=utf-8",
    ".css": "text/css",
    ".mp4": "video/mp4",
    ".webm": "video/webm",
    ".svg": "image/svg+xml",
}


VENDOR = {"three.module.js": "build/three.module.js", "addons": "examples/jsm"}
"""The page's copy of three.js (``runtime/vendor/three/``) -> the npm package's own paths."""


def runtime_ready() -> bool:
    """True when the page has three.js to load (its copy, or the npm package beside it)."""
    return (RUNTIME / "vendor" / "three" / "three.module.js").is_file() or (
        NODE_THREE / "build" / "three.module.js"
    ).is_file()


def _npm_three(rel: list[str]) -> Path | None:
    """A file of the page's three.js from the npm package (``rel`` below vendor/three)."""
    if not rel or rel[0] not in VENDOR:
        return None
    return _inside(NODE_THREE, "/".join([VENDOR[rel[0]], *rel[1:]]))


class VideoFrames:
    """One video, decoded by OpenCV on demand (sequential reads reuse the open capture)."""

    def __init__(self, path: str):
        self.path = os.fspath(path)
        self.lock = threading.Lock()
        self.cache: dict = {}
        self._info = None

    def info(self) -> dict:
        from ..preview.media import count_frames

        with self.lock:
            if self._info is None:
                if not os.path.isfile(self.path):
                    raise LookupError(("--video", self.path, "an existing video file"))
                n, fps, w, h = count_frames(self.path)
                if n < 1 or w < 1 or h < 1:
                    raise LookupError(("--video", self.path, "a video OpenCV can decode (no frame decoded)"))
                self._info = {
                    "name": os.path.basename(self.path),
                    "width": int(w),
                    "height": int(h),
                    "fps": float(fps) if fps and fps > 0 else 25.0,
                    "frames": int(n),
                }
            return self._info

    def frame(self, index: int, mirrored: bool = False) -> bytes:
        """Frame ``index`` as RGBA bytes, top row first; ``mirrored``: flipped left to right and
        bottom row first."""
        from ..preview.media import read_frame_rgb

        info = self.info()
        if not 0 <= index < info["frames"]:
            raise IndexError(index)
        with self.lock:
            rgb = read_frame_rgb(self.path, index, self.cache)
        if rgb.shape[:2] != (info["height"], info["width"]):
            import cv2

            rgb = cv2.resize(rgb, (info["width"], info["height"]))
        rgba = np.empty((info["height"], info["width"], 4), np.uint8)
        rgba[..., :3] = rgb[::-1, ::-1] if mirrored else rgb
        rgba[..., 3] = 255
        return rgba.tobytes()


class _Server(ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        """A browser that drops a connection (the page closed, a request given up) is no error
        of the server's; anything else is printed as :mod:`socketserver` prints it."""
        if not isinstance(sys.exc_info()[1], ConnectionError):
            super().handle_error(request, client_address)


class MirrorServer:
    """The server; ``with MirrorServer() as s: s.add_folder(...); url = s.url(...)``."""

    def __init__(self, port: int = 0):
        self.folders: dict[str, Path] = {}
        self.videos: dict[str, VideoFrames] = {}
        self.sink: queue.Queue = queue.Queue()
        handler = _handler(self)
        self.httpd = _Server(("127.0.0.1", port), handler)
        self.httpd.daemon_threads = True
        self.port = self.httpd.server_address[1]
        self.thread = threading.Thread(target=self.httpd.serve_forever, name="jewel-mirror-server", daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def start(self):
        self.thread.start()
        return self

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()

    @property
    def origin(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def add_folder(self, folder) -> str:
        """Serve the files of ``folder``; returns its URL (ending in ``/``)."""
        folder = Path(folder).resolve()
        for key, known in self.folders.items():
            if known == folder:
                return f"{self.origin}/files/{key}/"
        key = str(len(self.folders))
        self.folders[key] = folder
        return f"{self.origin}/files/{key}/"

    def add_file(self, path) -> str:
        """The URL of a file (its folder is served)."""
        path = Path(path).resolve()
        return self.add_folder(path.parent) + urllib.parse.quote(path.name)

    def add_video(self, path) -> str:
        """The frame server's base URL of a video."""
        key = str(len(self.videos))
        self.videos[key] = VideoFrames(path)
        return f"{self.origin}/video/{key}"

    def page_url(self, query: dict | list | None = None) -> str:
        q = urllib.parse.urlencode(query or [], doseq=True, safe="/:=@")
        return f"{self.origin}/runtime/index.html" + (f"?{q}" if q else "")

    def sink_url(self, index: int) -> str:
        return f"{self.origin}/sink/{index}"

    def take(self, timeout: float = 120.0) -> tuple[int, bytes]:
        """The next frame a page posted: ``(index, RGBA bytes)``."""
        return self.sink.get(timeout=timeout)


def _inside(base: Path, rel: str) -> Path | None:
    target = (base / rel).resolve()
    try:
        target.relative_to(base.resolve())
    except ValueError:
        return None
    return target if target.is_file() else None


def _handler(server: MirrorServer):
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, *args):  # quiet: the command prints its own progress
            pass

        def _send(self, code: int, body: bytes, ctype: str = "application/octet-stream"):
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)

        def _json(self, code: int, data):
            self._send(code, json.dumps(data).encode(), "application/json")

        def _file(self, path: Path | None):
            if path is None:
                self._json(404, {"error": "not found"})
                return
            ctype = TYPES.get(path.suffix.lower()) or mimetypes.guess_type(path.name)[0] or "application/octet-stream"
            self._send(200, path.read_bytes(), ctype)

        def do_HEAD(self):  # noqa: N802 - http.server's name
            self.do_GET()

        def do_GET(self):  # noqa: N802
            parts = [urllib.parse.unquote(p) for p in urllib.parse.urlparse(self.path).path.split("/") if p]
            try:
                if parts[:1] == ["runtime"]:
                    rel = "/".join(parts[1:]) or "index.html"
                    hit = _inside(RUNTIME, rel)
                    if hit is None and parts[1:3] == ["vendor", "three"]:
                        hit = _npm_three(parts[3:])
                    self._file(hit)
                elif parts[:2] == ["data", "preview_env"]:
                    self._file(_inside(SHOTS, "/".join(parts[2:])))
                elif parts[:1] == ["files"] and len(parts) >= 3 and parts[1] in server.folders:
                    self._file(_inside(server.folders[parts[1]], "/".join(parts[2:])))
                elif parts[:1] == ["video"] and len(parts) >= 3 and parts[1] in server.videos:
                    self._video(server.videos[parts[1]], parts[2:])
                else:
                    self._json(404, {"error": "not found"})
            except (BrokenPipeError, ConnectionResetError):
                pass

        def _video(self, video: VideoFrames, rest):
            try:
                if rest == ["info"]:
                    self._json(200, video.info())
                elif len(rest) == 2 and rest[0] in ("frame", "mirrored") and rest[1].isdigit():
                    self._send(200, video.frame(int(rest[1]), mirrored=rest[0] == "mirrored"))
                else:
                    self._json(404, {"error": "not found"})
            except LookupError as e:
                field, got, expected = e.args[0]
                self._json(400, {"file": got, "field": field, "got": got, "expected": expected})
            except JewelError as e:  # the video does not decode
                self._json(
                    400,
                    {
                        "file": e.file or os.path.basename(str(e.value)),
                        "field": e.field,
                        "got": str(e.value),
                        "expected": e.expected,
                    },
                )
            except IndexError:
                self._json(404, {"error": "no such frame"})

        def do_POST(self):  # noqa: N802
            parts = [p for p in urllib.parse.urlparse(self.path).path.split("/") if p]
            length = int(self.headers.get("Content-Length") or 0)
            body = self.rfile.read(length) if length else b""
            if len(parts) == 2 and parts[0] == "sink" and parts[1].isdigit():
                server.sink.put((int(parts[1]), body))
                self._json(200, {"ok": True})
            else:
                self._json(404, {"error": "not found"})

    return Handler
