# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m jewel_mirror mirror``: the runtime mirror rendered in a real browser.

::

    python -m jewel_mirror mirror JEWEL[@ANCHOR]... --video VIDEO --anchors [NAME=]ANCHORS.json... \\
        --out OUT.mp4|DIR [--frames A:B] [--size WxH] [--msaa N] [--recolour [HUE]] \\
        [--overlay [PNG]] [--cloth-anchor NAME] [--gl swiftshader|hardware] [--serve]

A JEWEL is an export's ``NAME.glb`` (its pass graph beside it), a turntable reconstruction
folder (its ``jewel.glb``), or a jewel file (``.json``/``.toml``), exported first into a
temporary folder through Blender's exporter. Anchors are named as ``preview`` names them
(``left.ANCHORS.json`` -> ``left``, or ``NAME=PATH``); a jewel without ``@ANCHOR`` goes on the
first.

The command serves ``runtime/`` on 127.0.0.1 (a free port, stopped at the end) with a frame
server for the video (OpenCV decodes it, frame-exact), drives headless Chromium (Debian's
``chromium``; WebGL 2 on SwiftShader, the CPU, unless ``--gl hardware``), renders every frame
in the page, reads it back and writes PNGs (``DIR/frame_00000.png``...) or a video (``.mp4``,
``.mkv``, ``.mov``, ``.avi``), atomically: a failed run leaves no output that looks complete. A
progress line per frame gives the page's own milliseconds and passes. Bad input gets the page's
own message and exit code 2. ``--serve`` prints the page's URL for a person instead (and opens
it in the system's browser when there is one), until interrupted.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..domain.errors import JewelError
from .page import SETTING_STEPS, see_setting

VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")
CONFIG_SUFFIXES = (".json", ".toml")


class PageError(Exception):
    """The page stopped: ``input`` True for a mistake in what it was given (its message names
    the file and the field), False for a failure of the page itself."""

    def __init__(self, message: str, input: bool):
        super().__init__(message)
        self.input = input


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "jewels",
        nargs="+",
        metavar="JEWEL[@ANCHOR]",
        help="NAME.glb of an export (pass graph beside it), a turntable reconstruction "
        "folder, or a jewel file (exported first)",
    )
    p.add_argument("--video", help="the recorded mirror video")
    p.add_argument(
        "--anchors",
        action="append",
        metavar="[NAME=]ANCHORS.json",
        help="ANCHORS.json of the video, one per anchor (repeatable)",
    )
    p.add_argument("--out", help="output video (.mp4, .mkv, .mov, .avi) or folder of PNGs " "(required unless --serve)")
    p.add_argument("--frames", metavar="A:B", help="video frames A (inclusive) to B (exclusive)")
    p.add_argument("--size", metavar="WxH", help="picture size (default: the video's)")
    p.add_argument(
        "--msaa",
        default="auto",
        metavar="N|auto",
        help="samples of the multisampled colour passes (default auto: 4 on a GPU, " "none on SwiftShader)",
    )
    p.add_argument(
        "--recolour",
        type=float,
        nargs="?",
        const=0.25,
        metavar="HUE_SHIFT",
        help="optional pass: recolour the tracked cloth (hue shift, default 0.25)",
    )
    p.add_argument(
        "--overlay",
        nargs="?",
        const="",
        metavar="PNG",
        help="optional pass: a texture on the tracked cloth (default: a lattice)",
    )
    p.add_argument("--cloth-anchor", metavar="NAME", help="the anchor the cloth passes follow")
    p.add_argument(
        "--env-shots",
        metavar="DIR",
        help="the mirror's fixed environment shots " "(xp/xm/yp/zp/zm.png; default: the bundled room)",
    )
    p.add_argument(
        "--gl",
        choices=["swiftshader", "hardware"],
        default="swiftshader",
        help="WebGL on SwiftShader (CPU, default) or the machine's GPU",
    )
    p.add_argument("--serve", action="store_true", help="serve the page for a person instead")
    studio = p.add_argument_group(
        "studio render (the jewel alone, no video: --environment instead of " "--video and --anchors; --out IMAGE.png)"
    )
    studio.add_argument(
        "--environment",
        metavar="R,G,B|IMAGE",
        help="a constant environment (linear radiance) or an equirectangular image "
        "(PNG, HDR, EXR; Blender's world mapping)",
    )
    studio.add_argument(
        "--view",
        default="0,90",
        metavar="YAW,PITCH[,DISTANCE_MM]",
        help="where the camera looks from: yaw about the jewel's up axis from its "
        "front, pitch above the horizon (90: from above), degrees; distance "
        "to its centre (default: it fills the view) (default 0,90)",
    )
    studio.add_argument("--fov", type=float, default=30.0, help="horizontal field of view, degrees")
    studio.add_argument(
        "--supersample",
        type=int,
        default=3,
        metavar="N",
        help="render N x N samples a pixel and filter them as Cycles does (default 3)",
    )
    p.add_argument(
        "--stones",
        choices=["traced", "simple", "threejs"],
        help="stone shading: traced inside the facets (default), one refraction, or "
        "three.js's own transmission (for comparisons)",
    )
    p.add_argument(
        "--bounces",
        type=int,
        help="the gems' bounce limit (default 8 in the mirror, with a level of detail by size on "
        "screen; 32 in a studio render, without)",
    )
    p.add_argument("--no-dispersion", action="store_true", help="stones traced at n_D only")
    p.add_argument(
        "--see-setting",
        type=int,
        nargs="?",
        const=SETTING_STEPS,
        metavar="STEPS",
        help="a stone drawn once (a centre stone) sees its setting from where it sits: a probe "
        "drawn every frame, the stone's rays marched STEPS steps to where they meet the setting "
        f"(default {SETTING_STEPS}; 0: looked up along their direction). Off by default: closer to Cycles on a "
        "stone seated on a metal plate (the crystal brooch), further on small studs "
        "(benchmarks/README.md)",
    )
    p.add_argument(
        "--budget",
        metavar="MS|auto",
        help="a frame budget: the traced stones step down to fewer bounces and no dispersion "
        "while frames take longer (auto: the video's frame interval; default: every frame "
        "at full quality here, auto in the page a person opens)",
    )


# ---------------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------------
def split_jewel(text: str) -> tuple[Path, str | None]:
    from ..preview.cli import split_jewel as split

    return split(text)


def resolve_jewels(texts, workdir: Path, step=lambda m: None) -> list[tuple[Path, str | None]]:
    """``[(NAME.glb, anchor)]`` for the JEWEL arguments; jewel files are exported into
    ``workdir`` first (one Blender session for all)."""
    from ..turntable.export import is_reconstruction

    out, configs = [], []
    for text in texts:
        path, anchor = split_jewel(text)
        if is_reconstruction(path):
            folder = path.parent if path.name == "model.json" else path
            glb = folder / "jewel.glb"
            if not glb.is_file():
                raise JewelError(
                    "jewel",
                    str(path),
                    "a turntable reconstruction with its jewel.glb "
                    "(python -m jewel_mirror turntable without --no-blender)",
                )
            out.append([glb, anchor])
        elif path.suffix.lower() in CONFIG_SUFFIXES:
            out.append([None, anchor])
            configs.append((len(out) - 1, path))
        elif path.suffix.lower() == ".glb":
            if not path.is_file():
                raise JewelError("jewel", str(path), "an existing NAME.glb")
            out.append([path, anchor])
        else:
            raise JewelError(
                "jewel",
                str(path),
                "NAME.glb of an export, a turntable reconstruction " "folder, or a jewel file (.json, .toml)",
            )
    if configs:
        from ..domain import config
        from ..export.batch import export_all, prints_on_stderr

        for _k, path in configs:
            config.load(path)  # a bad file fails here, before Blender starts
        step(f"exporting {', '.join(str(p) for _k, p in configs)} (Blender's glTF exporter)")
        with prints_on_stderr():
            outcomes = export_all([str(p) for _k, p in configs], workdir, "glb", 1, None)
        for (k, path), o in zip(configs, outcomes):
            if not o.ok:
                if o.user_error:
                    raise JewelError("jewel", str(path), f"a jewel that exports ({o.error})")
                raise RuntimeError(f"export of {path} failed: {o.error}")
            out[k][0] = next(Path(p) for p in o.paths if p.endswith(".glb"))
    return [(p, a) for p, a in out]


def _anchor_files(texts) -> list[tuple[str, Path]]:
    from ..preview.media import split_named

    out = []
    for text in texts:
        name, path = split_named(text)
        if not os.path.isfile(path):
            raise JewelError("--anchors", path, "an existing ANCHORS.json file")
        out.append((name, Path(path)))
    return out


def parse_msaa(text) -> str | int:
    if str(text) == "auto":
        return "auto"
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= 16:
        raise JewelError("--msaa", text, "auto or a number of samples in [0, 16]")
    return n


def parse_size(text: str | None):
    if not text:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise JewelError("--size", text, "WxH in pixels, e.g. 1280x720") from None
    if not (1 <= w <= 8192 and 1 <= h <= 8192):
        raise JewelError("--size", text, "WxH with each side in [1, 8192] pixels")
    return w, h


# ---------------------------------------------------------------------------------------------
# A session: the server, the browser and the page
# ---------------------------------------------------------------------------------------------
@dataclass
class Session:
    """The page opened in headless Chromium on the inputs; :meth:`render` gives frames."""

    jewels: list
    video: str
    anchors: list
    frames: str | None = None
    size: tuple | None = None
    extras: tuple = ()
    msaa: int | str = "auto"
    gl: str = "swiftshader"
    env_shots: str | None = None
    studio: dict | None = None
    """A studio render instead: ``{"environment": [r, g, b] | image path, "view": {yaw, pitch,
    distanceMm, fov}}`` (no video, no anchors)."""
    stones: str | None = None
    bounces: int | None = None
    dispersion: bool | None = None
    budget: float | str | None = None
    """A frame budget in ms (or ``"auto"``): the page's stones follow it (runtime/src/budget.js)."""
    page_options: dict = field(default_factory=dict)
    """More of the page's ``open()`` options (e.g. ``{"flagNonFinite": True}`` for tests)."""
    log: list = field(default_factory=list)

    def __enter__(self):
        from .chromium import Browser
        from .page import page_config, studio_config
        from .server import MirrorServer, runtime_ready

        if not runtime_ready():
            raise JewelError(
                "runtime",
                "runtime/vendor/three",
                "three.js for the page (make setup copies " "it from the pinned npm package)",
            )
        self.server = MirrorServer().start()
        try:
            self.browser = Browser(gl=self.gl).__enter__()
        except BaseException:
            self.server.close()
            raise
        self.page = self.browser.page
        try:
            self.page.goto(self.server.page_url({"headless": "1"}))
            try:
                self.page.wait_for_function("() => window.jewelMirror !== undefined", timeout=60_000)
            except Exception as e:  # the page's modules did not load: say what the page said
                raise PageError(
                    "the page did not start: " + ("; ".join(self.console_errors()[:5]) or str(e)), False
                ) from None
            if self.studio is not None:
                cfg = studio_config(self.server, self.jewels[0][0], self.studio, self.size, self.msaa)
            else:
                cfg = page_config(
                    self.server,
                    self.jewels,
                    self.video,
                    self.anchors,
                    frames=self.frames,
                    size=self.size,
                    extras=self.extras,
                    msaa=self.msaa,
                    env_shots=self.env_shots,
                )
            cfg.update(
                {
                    k: v
                    for k, v in (
                        ("stones", self.stones),
                        ("bounces", self.bounces),
                        ("dispersion", self.dispersion),
                        ("budget", self.budget),
                    )
                    if v is not None
                }
            )
            cfg.update(self.page_options)
            self.log = self.call("open", cfg)
            self.info = self.page.evaluate("() => window.jewelMirror.info()")
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def reopen(self, glb, studio: dict, size=None, **options) -> list[str]:
        """The same page opened again for another studio render (``options``: ``stones``,
        ``bounces``, ``dispersion``, more of the page's options): its log."""
        from .page import studio_config

        if size is not None:
            self.size = tuple(size)
        cfg = studio_config(self.server, Path(glb), studio, self.size, self.msaa)
        cfg.update({k: v for k, v in options.items() if v is not None})
        self.log = self.call("open", cfg)
        self.info = self.page.evaluate("() => window.jewelMirror.info()")
        return self.log

    def call(self, name: str, *args):
        """``window.jewelMirror[name](...args)`` in the page; a failure is a :class:`PageError`."""
        res = self.page.evaluate(
            """async ([name, args]) => {
                try { return {value: await window.jewelMirror[name](...args)}; }
                catch (e) {
                  const input = !!e && e.name === 'MirrorInputError';
                  return {error: String(e && e.message || e) + (input || !e?.stack ? '' : `\n${e.stack}`), input};
                }
            }""",
            [name, list(args)],
        )
        if "error" in res:
            raise PageError(res["error"], res["input"])
        return res.get("value")

    def render(self, index: int) -> tuple[np.ndarray, dict]:
        """Frame ``index``: its picture (H, W, 3 uint8, RGB) and the page's stats."""
        stats = self.call("renderFrame", index)
        self.call("postPixels", self.server.sink_url(index))
        _k, body = self.server.take()
        W, H = self.info["size"]
        return np.frombuffer(body, np.uint8).reshape(H, W, 4)[..., :3].copy(), stats

    def pass_pixels(self, resource: str, index: int) -> np.ndarray:
        """The output of the pass writing ``resource`` on frame ``index`` (H, W, 3 uint8,
        sRGB-encoded; a mask as grey), after the frame is rendered."""
        self.call("renderFrame", index)
        self.call("showPass", resource)
        self.call("postPixels", self.server.sink_url(index))
        _k, body = self.server.take()
        W, H = self.info["size"]
        return np.frombuffer(body, np.uint8).reshape(H, W, 4)[..., :3].copy()

    def set_size(self, w: int, h: int) -> None:
        self.call("setSize", w, h)
        self.info = self.page.evaluate("() => window.jewelMirror.info()")

    @property
    def range(self) -> range:
        a, b = self.info["range"]
        return range(a, b)

    def console_errors(self) -> list[str]:
        return self.browser.console_errors()

    def __exit__(self, *exc):
        try:
            self.browser.__exit__(None, None, None)
        finally:
            self.server.close()
        return False


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------
class FrameWriter:
    """PNGs into a folder or a video file, published only when every frame is written."""

    def __init__(self, out: str, width: int, height: int, fps: float):
        self.out = out
        self.video = Path(out).suffix.lower() in VIDEO_SUFFIXES
        if self.video:
            from ..preview.render import VideoOut

            self._v = VideoOut(out, width, height, fps)
        else:
            folder = Path(out)
            if folder.exists() and not folder.is_dir():
                raise JewelError(
                    "--out", out, "a folder for the PNG frames, or a video file " f"({', '.join(VIDEO_SUFFIXES)})"
                )
            if not folder.parent.is_dir():
                raise JewelError("--out", out, "a folder in an existing folder")
            folder.mkdir(exist_ok=True)
            self._tmp = Path(tempfile.mkdtemp(prefix=".frames.", suffix=".partial", dir=folder))
            self.names = []

    def write(self, index: int, rgb: np.ndarray) -> None:
        if self.video:
            self._v.write(rgb)
            return
        import cv2

        name = f"frame_{index:05d}.png"
        if not cv2.imwrite(str(self._tmp / name), np.ascontiguousarray(rgb[..., ::-1])):
            raise JewelError("--out", self.out, "a writable folder")
        self.names.append(name)

    def close(self) -> str:
        if self.video:
            return self._v.close()
        if not self.names:
            self.abort()
            raise JewelError("--out", self.out, "at least one rendered frame")
        for name in self.names:
            os.replace(self._tmp / name, Path(self.out) / name)
        shutil.rmtree(self._tmp, ignore_errors=True)
        return self.out

    def abort(self) -> None:
        if self.video:
            self._v.abort()
        else:
            shutil.rmtree(self._tmp, ignore_errors=True)


def _extras(args) -> list[dict]:
    extras = []
    if args.recolour is not None:
        extras.append({"kind": "cloth_recolour", "hue_shift": args.recolour, "anchor": args.cloth_anchor})
    if args.overlay is not None:
        if args.overlay and not os.path.isfile(args.overlay):
            raise JewelError("--overlay", args.overlay, "an existing image file")
        extras.append({"kind": "texture_overlay", "texture": args.overlay or None, "anchor": args.cloth_anchor})
    return extras


def parse_view(text: str) -> dict:
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(np.isfinite(values)) or (len(values) == 3 and values[2] <= 0):
        raise JewelError("--view", text, "YAW,PITCH[,DISTANCE_MM] in degrees and millimetres (> 0)")
    view = {"yaw": values[0], "pitch": values[1]}
    if len(values) == 3:
        view["distanceMm"] = values[2]
    return view


def parse_environment(text: str):
    """``R,G,B`` (linear radiance) -> [r, g, b]; else an existing image file."""
    parts = str(text).split(",")
    if len(parts) == 3:
        try:
            colour = [float(p) for p in parts]
        except ValueError:
            colour = None
        if colour is None or not all(np.isfinite(colour)) or min(colour) < 0:
            raise JewelError("--environment", text, "R,G,B: three finite radiances >= 0, or an image file")
        return colour
    if not os.path.isfile(text):
        raise JewelError("--environment", text, "R,G,B or an existing equirectangular image (.png, .hdr, .exr)")
    if Path(text).suffix.lower() not in (".png", ".jpg", ".jpeg", ".hdr", ".exr"):
        raise JewelError("--environment", text, "an image the page reads: .png, .jpg, .hdr or .exr")
    return text


BLACKMAN_HARRIS_PX = 3.0
"""The width of the pixel filter of a studio render: Cycles' default Blackman-Harris filter of
1.5 px (Cycles doubles a window function's width: 3 px across, standard deviation 0.42 px)."""


def pixel_filter(n: int, width: float = BLACKMAN_HARRIS_PX) -> tuple[np.ndarray, np.ndarray]:
    """The weights of a Blackman-Harris window ``width`` output pixels across on a grid ``n``
    times finer: ``(offsets, weights)``, offsets of fine samples from ``n * i`` for output pixel
    ``i`` (whose centre is fine coordinate ``n * i + (n - 1) / 2``), weights summing to 1."""
    m = np.arange(-int(np.ceil(width * n)), int(np.ceil(width * n)) + 1)
    x = (m + 0.5) / n - 0.5  # the fine sample's centre from the output pixel's centre, px
    t = x / width + 0.5
    a0, a1, a2, a3 = 0.35875, 0.48829, 0.14128, 0.01168
    w = np.where(
        np.abs(x) < width / 2,
        a0 - a1 * np.cos(2 * np.pi * t) + a2 * np.cos(4 * np.pi * t) - a3 * np.cos(6 * np.pi * t),
        0.0,
    )
    keep = w > 0
    return m[keep], w[keep] / w[keep].sum()


def supersampled(rgb: np.ndarray, n: int) -> np.ndarray:
    """A picture rendered at ``n`` times the size, filtered down in linear light as Cycles
    filters its samples (:func:`pixel_filter`, separable; the border extended): RGB uint8,
    sRGB-encoded."""
    if n <= 1:
        return rgb
    x = rgb.astype(np.float64) / 255.0
    lin = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
    offsets, weights = pixel_filter(n)
    h, w = rgb.shape[0] // n, rgb.shape[1] // n
    pad = int(np.abs(offsets).max())
    p = np.pad(lin[: h * n, : w * n], ((pad, pad), (pad, pad), (0, 0)), mode="edge")
    rows = sum(wk * p[pad + mk : pad + mk + h * n : n] for mk, wk in zip(offsets, weights))
    small = sum(wk * rows[:, pad + mk : pad + mk + w * n : n] for mk, wk in zip(offsets, weights))
    enc = np.where(small <= 0.0031308, 12.92 * small, 1.055 * np.clip(small, 0, None) ** (1 / 2.4) - 0.055)
    return np.clip(enc * 255 + 0.5, 0, 255).astype(np.uint8)


def studio_picture(glb, studio: dict, size, supersample: int = 3, **session):
    """A studio render of ``glb``: ``(rgb, stats, log, console errors)``; ``studio`` as for
    :class:`Session`, rendered at ``supersample`` times ``size`` and filtered down
    (:func:`supersampled`)."""
    W, H = size
    n = max(int(supersample), 1)
    with Session([(Path(glb), None)], "", [], size=(W * n, H * n), studio=studio, **session) as s:
        rgb, stats = s.render(0)
        return supersampled(rgb, n), stats, s.log, s.console_errors()


def run_studio(args, size, step) -> int:
    """One studio picture (``--environment``): the jewel alone, PNG, sRGB-encoded."""
    if args.video or args.anchors:
        raise JewelError("--environment", args.environment, "a studio render without --video and --anchors")
    if not args.out or Path(args.out).suffix.lower() != ".png":
        raise JewelError("--out", args.out, "IMAGE.png for a studio render")
    if len(args.jewels) != 1:
        raise JewelError("jewels", args.jewels, "one jewel for a studio render")
    studio = {"environment": parse_environment(args.environment), "view": parse_view(args.view)}
    studio["view"]["fov"] = args.fov
    if not 1 <= args.fov <= 170:
        raise JewelError("--fov", args.fov, "a field of view in [1, 170] degrees")
    if not 1 <= args.supersample <= 8:
        raise JewelError("--supersample", args.supersample, "1 to 8 samples a side")
    with tempfile.TemporaryDirectory(prefix="jewel-mirror-") as work:
        ((glb, _anchor),) = resolve_jewels(args.jewels, Path(work), step)
        step(
            "starting headless Chromium (WebGL 2 on SwiftShader)"
            if args.gl == "swiftshader"
            else "starting headless Chromium"
        )
        try:
            rgb, stats, log, errors = studio_picture(
                glb,
                studio,
                size or (512, 512),
                args.supersample,
                msaa=args.msaa,
                gl=args.gl,
                stones=args.stones,
                bounces=args.bounces,
                dispersion=False if args.no_dispersion else None,
                page_options=see_setting(args.see_setting),
            )
        except PageError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2 if e.input else 1
    for line in log:
        step(f"  {line}")
    if errors:
        print("error: the page reported errors: " + "; ".join(errors[:5]), file=sys.stderr)
        return 1
    import cv2

    from ..domain.config import publish

    fd, tmp = tempfile.mkstemp(prefix=".studio.", suffix=".png", dir=str(Path(args.out).resolve().parent))
    os.close(fd)
    if not cv2.imwrite(tmp, np.ascontiguousarray(rgb[..., ::-1])):
        os.unlink(tmp)
        raise JewelError("--out", args.out, "a writable PNG file")
    publish(tmp, args.out)
    step(f"wrote {args.out}: {rgb.shape[1]}x{rgb.shape[0]}, {stats['ms']:.1f} ms in the page")
    print(args.out)
    return 0


def parse_budget(text):
    """``--budget``: ms (> 0) or ``auto``; None when not given."""
    if text is None or text == "auto":
        return text
    try:
        ms = float(text)
    except ValueError:
        ms = float("nan")
    if not 0 < ms < 1e6:
        raise JewelError("--budget", text, "a frame budget in ms (> 0) or 'auto' (the video's frame interval)")
    return ms


def run(args) -> int:
    from ..session import step

    if args.bounces is not None and not 0 <= args.bounces <= 64:
        raise JewelError("--bounces", args.bounces, "a bounce limit in [0, 64]")
    if args.see_setting is not None and not 0 <= args.see_setting <= 64:
        raise JewelError("--see-setting", args.see_setting, "the steps of the march, in [0, 64]")
    args.budget = parse_budget(args.budget)
    if args.environment is not None:
        if args.budget is not None:
            raise JewelError("--budget", args.budget, "no frame budget for a studio render (a still)")
        args.msaa = parse_msaa(args.msaa)
        return run_studio(args, parse_size(args.size), step)
    if not args.video or not args.anchors:
        raise JewelError(
            "--video" if not args.video else "--anchors",
            None,
            "a mirror video and its ANCHORS.json (or --environment for a studio render)",
        )
    if args.out is None and not args.serve:
        raise JewelError("--out", None, "an output video or folder (or --serve)")
    if args.out is not None and not args.serve:
        parent = Path(args.out).resolve().parent
        if not parent.is_dir():
            raise JewelError("--out", args.out, "a file or folder in an existing folder")
    args.msaa = parse_msaa(args.msaa)
    size = parse_size(args.size)
    if not os.path.isfile(args.video):
        raise JewelError("--video", args.video, "an existing video file")
    anchors = _anchor_files(args.anchors)
    extras = _extras(args)
    if args.env_shots and not os.path.isdir(args.env_shots):
        raise JewelError(
            "--env-shots", args.env_shots, "a folder of fixed shots (xp.png, xm.png, yp.png, zp.png, zm.png)"
        )
    with tempfile.TemporaryDirectory(prefix="jewel-mirror-") as work:
        jewels = resolve_jewels(args.jewels, Path(work), step)
        if args.serve:
            return _serve(jewels, args, anchors, size, extras, step)
        try:
            return _render(jewels, args, anchors, size, extras, step)
        except PageError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2 if e.input else 1


def _page_arguments(args, size, extras) -> dict:
    """What a rendered and a served mirror page are both given from the command line."""
    return dict(frames=args.frames, size=size, extras=extras, msaa=args.msaa, env_shots=args.env_shots)


def _render(jewels, args, anchors, size, extras, step) -> int:
    step(
        "starting headless Chromium (WebGL 2 on "
        + (
            "SwiftShader, Chromium's CPU renderer: timings are the CPU's"
            if args.gl == "swiftshader"
            else "this machine's GPU"
        )
        + ")"
    )
    t0 = time.perf_counter()
    with Session(
        jewels,
        args.video,
        anchors,
        **_page_arguments(args, size, extras),
        gl=args.gl,
        stones=args.stones,
        bounces=args.bounces,
        dispersion=False if args.no_dispersion else None,
        budget=args.budget,
        page_options=see_setting(args.see_setting),
    ) as s:
        for line in s.log:
            step(f"  {line}")
        frames = s.range
        W, H = s.info["size"]
        writer = FrameWriter(args.out, W, H, s.info["fps"])
        ms = []
        try:
            for k, i in enumerate(frames):
                rgb, stats = s.render(i)
                writer.write(i, rgb)
                ms.append(stats["ms"])
                hidden = f", hidden: {', '.join(stats['hidden'])}" if stats["hidden"] else ""
                quality = f", stones: {stats['quality']['stones']}" if stats.get("quality") else ""
                step(
                    f"frame {i} ({k + 1}/{len(frames)}): {stats['ms']:.1f} ms in the page, "
                    f"{stats['executed']} of {stats['total']} passes{hidden}{quality}"
                )
            errors = s.console_errors()
            if errors:
                raise PageError("the page reported errors: " + "; ".join(errors[:5]), False)
            path = writer.close()
        except BaseException:
            writer.abort()
            raise
    step(
        f"wrote {path}: {len(ms)} frames at {W}x{H} in {time.perf_counter() - t0:.1f} s; "
        f"median {statistics.median(ms):.1f} ms per frame in the page ({args.gl})"
    )
    print(path)
    return 0


def _serve(jewels, args, anchors, size, extras, step) -> int:
    import webbrowser

    from .page import page_config, page_url
    from .server import MirrorServer

    with MirrorServer() as server:
        cfg = page_config(
            server,
            jewels,
            args.video,
            anchors,
            **_page_arguments(args, size, extras),
            setting_steps=args.see_setting,
        )
        url = page_url(server, cfg)
        step("serving the mirror on 127.0.0.1 (Ctrl-C stops it):")
        print(url, flush=True)
        if os.environ.get("DISPLAY") or sys.platform in ("darwin", "win32"):
            webbrowser.open(url)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            step("stopped")
    return 0
