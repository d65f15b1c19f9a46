# SPDX-License-Identifier: GPL-3.0-or-later
"""Ground-truth test sequences: a real photograph warped by known smooth deformations.

The photograph (one that ships inside scikit-image: ``astronaut``, ``chelsea``, ``coffee``,
``rocket``...) is the texture of a plane that fills the first frame fronto-parallel, so a
first-frame pixel ``p`` *is* a texture coordinate. At time ``t`` a point moves as

    p  --bend/stretch B_t-->  u  --plane homography H_t-->  x

with ``H_t = K (R_t K^-1 + (C + T_t - R_t C) e3^T)`` the homography induced by rotating the
plane by ``R_t`` about the 3D point ``C`` under the region centre (plane at depth 1) and
translating it by ``T_t``; ``B_t^-1(u) = u - d_t(u)`` is a travelling sine bend plus a
non-uniform stretch. Frames are rendered backwards (``cv2.remap`` at ``B_t^-1(H_t^-1 x)``) and
ground truth forwards (fixed-point inverse of ``B_t``), so both are exact to float precision.
The bend's wavelength is a parameter (a fraction of the region's width), and local wrinkles
(:class:`Wrinkle`: material pushed across a line, with the shading of the slope) add
deformations far shorter than the region. Textures (:func:`texture`): scikit-image
photographs, fine natural textures (``brick``, ``grass``, ``gravel``), a procedural fine weave
over a faint photograph (``weave:NAME``), a low-contrast photograph (``low:NAME``) and a flat
grey (``flat``, nothing to track). Nuisances on top: camera noise, an exposure (gain/offset)
drift, motion blur (average of sub-frame renders at most a pixel apart), a passing occluder (flat or textured, on
any straight path: :class:`Occluder`), black frames and a cut to another scene.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .homography import default_intrinsics


def rot(ax: float, ay: float, az: float) -> np.ndarray:
    """Rotation R = Rz(az) Ry(ay) Rx(ax), angles in radians."""
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


@dataclass(frozen=True)
class Wrinkle:
    """A local fold: material displaced across a line through ``centre`` (a fraction of the
    region, (0, 0) = its centre, (1, 1) = its bottom-right corner) along the unit normal at
    ``angle`` degrees, by a Gaussian-derivative profile of ``width`` pixels across and
    ``length`` pixels along the line; the amplitude ``amplitude * sin^2(pi t / period)``
    pixels grows and relaxes (``period`` frames). ``amplitude / width`` below 0.6 keeps the
    map one-to-one."""

    centre: tuple = (0.0, 0.0)
    angle: float = 0.0
    width: float = 10.0
    length: float = 40.0
    amplitude: float = 3.0
    period: float = 90.0
    shading: float = 0.15
    """Relative brightness change per unit slope of the fold (light from one side)."""


@dataclass(frozen=True)
class Occluder:
    """A hand-like disc passing in front of the cloth from frame ``first`` to ``last``: its
    centre moves in a straight line from ``start`` to ``end`` (fractions of the region's half
    sides, (0, 0) = the region's centre, (1, 1) = its bottom-right corner), its radius is
    ``radius`` times the region's height; flat skin colour, or (``texture``, an image name
    of :func:`texture`) a texture of its own that moves with it."""

    first: int
    last: int
    start: tuple = (-1.5, 0.6)
    end: tuple = (1.5, 0.6)
    radius: float = 0.35
    texture: str | None = None


@dataclass(frozen=True)
class Pose:
    R: np.ndarray
    T: np.ndarray
    bend: float = 0.0
    """Amplitude in pixels of the travelling sine bend."""
    phase: float = 0.0
    stretch: float = 0.0
    """Relative non-uniform horizontal stretch (0.05 = 5 %)."""


def _sway(w: float, degrees, turns, shifts, rates):
    """Rotation ``Rz Ry Rx`` by ``degrees[k] * sin(turns[k] * w)`` about x, y, z and the
    translation ``shifts[k] * sin(rates[k] * w)`` (plane units at depth 1)."""
    R = rot(*(np.radians(d) * np.sin(f * w) for d, f in zip(degrees, turns)))
    return R, np.array([a * np.sin(f * w) for a, f in zip(shifts, rates)])


def smooth_motion(
    strength: float = 1.0, bend: float = 3.0, stretch: float = 0.04, period: float = 150.0
) -> Callable[[float], Pose]:
    """Slow periodic out-of-plane tilts (up to ~14 deg), in-plane roll, sway, zoom, bending."""

    def motion(t: float) -> Pose:
        w = 2 * np.pi * t / period
        a = strength
        R, T = _sway(w, (14 * a, 12 * a, 8 * a), (1.0, 0.7, 0.5), (0.04 * a, 0.03 * a, 0.08 * a), (0.8, 0.6, 0.4))
        return Pose(R, T, bend * np.sin(0.9 * w) ** 2, 0.3 * t, stretch * np.sin(1.1 * w))

    return motion


def wave_motion(
    amplitude: float = 6.0,
    sway: float = 1.0,
    speed: float = 0.12,
    period: float = 300.0,
    amplitude_period: float = 150.0,
) -> Callable[[float], Pose]:
    """Cloth swaying (roll up to ~6 deg, scale +-8 %, tilts up to ~6 deg) while a travelling
    wave runs along it: phase ``speed`` rad per frame, amplitude ``amplitude * sin^2`` (0 when
    the cloth is flat, ``amplitude`` pixels at the crest)."""

    def motion(t: float) -> Pose:
        w = 2 * np.pi * t / period
        a = sway
        R, T = _sway(w, (6 * a, 5 * a, 6 * a), (1.0, 0.7, 1.3), (0.03 * a, 0.02 * a, 0.08 * a), (1.1, 0.9, 0.6))
        return Pose(R, T, amplitude * np.sin(np.pi * t / amplitude_period) ** 2, speed * t, 0.0)

    return motion


def fast_motion(pixels_per_frame: float = 12.0, width: int = 640, period: float = 40.0) -> Callable[[float], Pose]:
    """Fast sway: translation oscillating with a peak speed of ``pixels_per_frame`` (at a frame
    ``width`` wide), with roll and a mild bend."""

    def motion(t: float) -> Pose:
        w = 2 * np.pi * t / period
        amp = pixels_per_frame * period / (2 * np.pi) / (1.2 * width)  # plane units at depth 1
        R = rot(np.radians(4) * np.sin(0.5 * w), 0.0, np.radians(10) * np.sin(0.5 * w))
        T = np.array([amp * np.sin(w), 0.5 * amp * (np.sin(0.5 * w + 1.0) - np.sin(1.0)), 0.0])
        return Pose(R, T, 2.0 * np.sin(0.25 * w) ** 2, 0.2 * t, 0.03 * np.sin(0.3 * w))

    return motion


def zoom_motion(factor: float = 10.0, frames: int = 60) -> Callable[[float], Pose]:
    """Shrink the plane by ``factor`` (depth 1 -> factor) over ``frames`` frames."""

    def motion(t: float) -> Pose:
        s = min(max(t / frames, 0.0), 1.0)
        z = factor**s  # geometric: constant relative speed
        return Pose(np.eye(3), np.array([0.0, 0.0, z - 1.0]))

    return motion


def roll_motion(degrees: float = 90.0, frames: int = 60) -> Callable[[float], Pose]:
    """In-plane rotation by ``degrees`` over ``frames`` frames."""

    def motion(t: float) -> Pose:
        s = min(max(t / frames, 0.0), 1.0)
        return Pose(rot(0, 0, np.radians(degrees) * s), np.zeros(3))

    return motion


@dataclass
class Sequence:
    frames: list
    """uint8 BGR images (H, W, 3)."""
    anchors: np.ndarray
    """(N, 2) ground-truth anchor pixels."""
    homographies: np.ndarray
    """(N, 3, 3) plane homographies first frame -> frame t (bending not included)."""
    rotations: np.ndarray
    """(N, 3, 3) plane rotation relative to the first frame (OpenCV camera axes)."""
    visible: np.ndarray
    """(N,) False where the anchor is covered by the occluder or the frame is black."""
    K: np.ndarray
    region: tuple
    anchor: tuple
    fps: float = 30.0
    forward: Callable = field(default=None, repr=False)
    """``forward(points (M,2), t) -> (M,2)``: ground-truth position of first-frame points."""

    def write_anchors(
        self, path: str, video: str, *, lost=(), fps: float | None = None, records: int | None = None, shift=(0.0, 0.0)
    ) -> str:
        """ANCHORS.json of the ground truth, what a perfect tracker would write for ``video``:
        ``records`` records (default one per frame) at ``fps`` (default the sequence's; the
        nearest frame's truth), those in ``lost`` lost, every anchor moved by ``shift`` px."""
        import os

        from .anchors import build_document, write_anchors
        from .cloth import FrameResult

        afps = fps or self.fps
        n = len(self.frames)
        res = []
        for i in range(records or n):
            k = min(int(round(i * self.fps / afps)), n - 1)
            gone = i in lost
            res.append(
                FrameResult(
                    i,
                    i / afps,
                    gone,
                    0.9,
                    None if gone else self.anchors[k] + np.asarray(shift, float),
                    None if gone else self.homographies[k],
                    None if gone else self.rotations[k],
                )
            )
        h, w = self.frames[0].shape[:2]
        doc = build_document(
            res,
            tracker="cloth",
            video=os.path.basename(str(video)),
            frame_size=(w, h),
            fps=afps,
            K=self.K,
            region=self.region,
            anchor=self.anchor,
        )
        return write_anchors(path, doc)

    def save(self, video_path: str, npz_path: str | None = None) -> str:
        path = write_video(self.frames, video_path, self.fps)
        if npz_path:
            np.savez(
                npz_path,
                anchors=self.anchors,
                homographies=self.homographies,
                rotations=self.rotations,
                visible=self.visible,
                K=self.K,
                region=np.array(self.region),
                anchor=np.array(self.anchor),
            )
        return path


def texture(name: str, width: int, height: int, margin: float) -> np.ndarray:
    """A BGR uint8 texture covering the frame plus ``margin`` (fraction) on every side.

    ``name``: a scikit-image photograph or texture (``astronaut``, ``coffee``, ``brick``,
    ``gravel``...); ``weave:NAME`` a fine plain weave (threads 4 px apart, uneven) over the
    photograph at 25 % contrast, seen through a lens blur of 0.7 px; ``low:NAME`` the
    photograph at 10 % contrast, softened (sigma 1.5 px); ``flat`` a uniform grey."""
    import cv2
    from skimage import data

    W, H = int(width * (1 + 2 * margin)), int(height * (1 + 2 * margin))
    if name == "flat":
        return np.full((H, W, 3), 128, np.uint8)
    kind, _, base = name.partition(":") if ":" in name else ("photo", "", name)
    img = getattr(data, base)()
    if img.ndim == 2:
        img = np.dstack([img] * 3)
    img = img[..., :3][..., ::-1]
    s = max(W / img.shape[1], H / img.shape[0])
    img = cv2.resize(
        img,
        (int(np.ceil(img.shape[1] * s)), int(np.ceil(img.shape[0] * s))),
        interpolation=cv2.INTER_CUBIC if s > 1 else cv2.INTER_AREA,
    )
    y0, x0 = (img.shape[0] - H) // 2, (img.shape[1] - W) // 2
    img = np.ascontiguousarray(img[y0 : y0 + H, x0 : x0 + W]).astype(np.float32)
    if kind == "weave":
        rng = np.random.default_rng(7)
        ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
        jx = np.cumsum(rng.normal(0, 0.05, W)).astype(np.float32)  # uneven threads
        jy = np.cumsum(rng.normal(0, 0.05, H)).astype(np.float32)
        u = 2 * np.pi * (xs + jx[None, :]) / 4.0
        v = 2 * np.pi * (ys + jy[:, None]) / 4.0
        over = np.sign(np.sin(0.5 * u) * np.sin(0.5 * v))  # plain weave: warp over, weft under
        thread = np.where(over > 0, np.cos(v / 2) ** 2, np.cos(u / 2) ** 2)
        m = img.mean()
        img = m + 0.25 * (img - m) + 40.0 * (thread[..., None] - 0.5)
        img = cv2.GaussianBlur(img, (0, 0), 0.7)
    elif kind == "low":
        m = img.mean()
        img = cv2.GaussianBlur(m + 0.1 * (img - m), (0, 0), 1.5)
    elif kind != "photo":
        raise ValueError(f"unknown texture kind {kind!r}")
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def make_sequence(
    width: int = 640,
    height: int = 480,
    n_frames: int = 60,
    *,
    image: str = "astronaut",
    motion: Callable[[float], Pose] | None = None,
    region: tuple | None = None,
    anchor: tuple | None = None,
    noise: float = 1.0,
    exposure: float = 0.0,
    blur: float = 0.0,
    occluder: tuple | None = None,
    black_frames: tuple = (),
    seed: int = 0,
    fps: float = 30.0,
    wavelength: float = 0.8,
    wrinkles: tuple = (),
    cut: tuple | None = None,
    cut_image: str = "rocket",
) -> Sequence:
    """Render a sequence with exact ground truth.

    ``wavelength``: of the travelling bend, as a fraction of the region's width;
    ``wrinkles``: :class:`Wrinkle` folds added to the bend; ``cut``: ``(first, last)`` frames
    showing another scene (``cut_image``, panning) instead of the cloth.
    ``exposure``: amplitude of the relative gain drift (0.3 -> gain in [0.7, 1.3]) plus a
    proportional offset; ``blur``: exposure time in frames for motion blur (0 = none);
    ``occluder``: ``(first, last, full)`` frames during which a textureless hand-like disc
    crosses the region (``full=True``: covers the whole region), or an :class:`Occluder`;
    ``black_frames``: indices rendered black.
    """
    import cv2

    rng = np.random.default_rng(seed)
    K = default_intrinsics(width, height)
    motion = motion or smooth_motion()
    if region is None:
        rw, rh = int(width * 0.3), int(height * 0.3)
        x0, y0 = (width - rw) // 2, (height - rh) // 2
        region = (x0, y0, x0 + rw, y0 + rh)
    if anchor is None:
        anchor = ((region[0] + region[2]) / 2.0 + 0.25 * (region[2] - region[0]) / 2, (region[1] + region[3]) / 2.0)
    margin = 0.5
    tex = texture(image, width, height, margin).astype(np.float32)
    off = np.array([width * margin, height * margin], np.float32)
    cx_r, cy_r = (region[0] + region[2]) / 2.0, (region[1] + region[3]) / 2.0
    Kinv = np.linalg.inv(K)
    C = Kinv @ np.array([cx_r, cy_r, 1.0])
    lam = max(region[2] - region[0], 8) * 0.8  # width of the stretch, pixels
    lam_b = max(region[2] - region[0], 8) * wavelength  # bend wavelength, pixels
    rw_, rh_ = (region[2] - region[0]) / 2.0, (region[3] - region[1]) / 2.0
    folds = [
        (
            np.array([cx_r + wr.centre[0] * rw_, cy_r + wr.centre[1] * rh_]),
            np.array([np.cos(np.radians(wr.angle)), np.sin(np.radians(wr.angle))]),
            wr,
        )
        for wr in wrinkles
    ]

    def hom(pose: Pose) -> np.ndarray:
        H = K @ (pose.R @ Kinv + np.outer(C + pose.T - pose.R @ C, [0, 0, 1]))
        return H / H[2, 2]

    def fold_terms(u: np.ndarray, t: float):
        """Displacement (..., 2) of the wrinkles at ``u`` and their slope (for shading)."""
        d = np.zeros(u.shape, u.dtype)
        slope = np.zeros(u.shape[:-1], u.dtype)
        for c, n, wr in folds:
            a = wr.amplitude * np.sin(np.pi * t / wr.period) ** 2
            z = (u[..., 0] - c[0]) * n[0] + (u[..., 1] - c[1]) * n[1]
            along = -(u[..., 0] - c[0]) * n[1] + (u[..., 1] - c[1]) * n[0]
            q = z / wr.width
            env = np.exp(-0.5 * (along / wr.length) ** 2)
            g = np.exp(0.5 * (1 - q * q))
            d[..., 0] += (a * q * g * env * n[0]).astype(u.dtype)
            d[..., 1] += (a * q * g * env * n[1]).astype(u.dtype)
            slope += (wr.shading * a / wr.width * (1 - q * q) * g * env).astype(u.dtype)
        return d, slope

    def disp(u: np.ndarray, pose: Pose, t: float) -> np.ndarray:
        dx = pose.stretch * (u[..., 0] - cx_r) * np.exp(-(((u[..., 1] - cy_r) / lam) ** 2))
        dy = pose.bend * np.sin(2 * np.pi * (u[..., 0] - cx_r) / lam_b + pose.phase)
        d = np.stack([dx, dy], axis=-1).astype(u.dtype)
        if folds:
            d = d + fold_terms(u, t)[0]
        return d

    def forward(points, t: float) -> np.ndarray:
        pose = motion(t)
        p = np.asarray(points, float).reshape(-1, 2)
        u = p.copy()
        for _ in range(60):
            u = p + disp(u, pose, t)
        uh = np.c_[u, np.ones(len(u))] @ hom(pose).T
        return uh[:, :2] / uh[:, 2:3]

    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    pix = np.stack([xs.ravel(), ys.ravel(), np.ones(xs.size, np.float32)], axis=1)

    blurred = {}

    def render(t: float) -> np.ndarray:
        pose = motion(t)
        # anti-aliasing when the plane shrinks (a camera integrates over its pixels)
        c = forward([[cx_r, cy_r], [cx_r + 1, cy_r], [cx_r, cy_r + 1]], t)
        sc = np.sqrt(abs(np.linalg.det(np.c_[c[1] - c[0], c[2] - c[0]])))
        src = tex
        if sc < 0.9:
            sig = round(0.5 * np.sqrt(1 / sc**2 - 1), 1)
            if sig not in blurred:
                blurred[sig] = cv2.GaussianBlur(tex, (0, 0), sig)
            src = blurred[sig]
        Hi = np.linalg.inv(hom(pose)).astype(np.float32)
        uh = pix @ Hi.T
        u = (uh[:, :2] / uh[:, 2:3]).reshape(height, width, 2)
        p = u - disp(u, pose, t).astype(np.float32) + off
        img = cv2.remap(src, p[..., 0], p[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        if folds:
            img = img * (1.0 + fold_terms(u, t)[1])[..., None]
        return img

    other = hand = None
    if cut:
        other = texture(cut_image, width, height, margin).astype(np.float32)

    frames, anchors, Hs, Rs, vis = [], [], [], [], []
    for i in range(n_frames):
        if blur > 0 and i > 0:
            # the exposure integrates the motion: sub-frames at most a pixel apart along it
            # (5 at least), so that a fast smear is a streak and not a few ghost copies
            ends = forward([anchor], i - 0.5 * blur)[0], forward([anchor], i + 0.5 * blur)[0]
            n_sub = int(np.clip(np.ceil(np.hypot(*(ends[1] - ends[0]))) + 1, 5, 48))
            img = np.mean([render(i + blur * (k / (n_sub - 1) - 0.5)) for k in range(n_sub)], axis=0)
        else:
            img = render(float(i))
        a = forward([anchor], float(i))[0]
        visible = True
        if cut and cut[0] <= i <= cut[1]:  # another scene, panning
            sx = off[0] * (0.3 + 0.02 * (i - cut[0]))
            M = np.float32([[1, 0, sx], [0, 1, off[1] * 0.5]])
            img = cv2.warpAffine(other, M, (width, height), flags=cv2.WARP_INVERSE_MAP)
            visible = False
        if isinstance(occluder, Occluder) and occluder.first <= i <= occluder.last:
            s = (i - occluder.first) / max(occluder.last - occluder.first, 1)
            f = np.asarray(occluder.start) + s * (np.asarray(occluder.end) - np.asarray(occluder.start))
            cx, cy = cx_r + f[0] * rw_, cy_r + f[1] * rh_
            rad = occluder.radius * (region[3] - region[1])
            mask = ((xs - cx) ** 2 + (ys - cy) ** 2) < rad**2
            if occluder.texture:
                if hand is None:
                    hand = texture(occluder.texture, width, height, 0.0).astype(np.float32)
                hx = np.clip(xs[mask] - cx + width / 2, 0, width - 1).astype(int)
                hy = np.clip(ys[mask] - cy + height / 2, 0, height - 1).astype(int)
                img[mask] = hand[hy, hx]
            else:
                img[mask] = (150, 170, 200)
            visible = (a[0] - cx) ** 2 + (a[1] - cy) ** 2 >= rad**2
        elif occluder and not isinstance(occluder, Occluder) and occluder[0] <= i <= occluder[1]:
            s = (i - occluder[0]) / max(occluder[1] - occluder[0], 1)
            if occluder[2]:
                x0r, y0r, x1r, y1r = region
                cx, cy = (x0r + x1r) / 2, (y0r + y1r) / 2
                rad = 1.2 * np.hypot(x1r - x0r, y1r - y0r)
                cy = cy + (1 - 2 * s) * 0.05 * (y1r - y0r)
            else:
                rad = 0.35 * (region[3] - region[1])
                cx = region[0] - rad + s * (region[2] - region[0] + 2 * rad)
                cy = (region[1] + region[3]) / 2.0 + 0.3 * (region[3] - region[1])
            mask = ((xs - cx) ** 2 + (ys - cy) ** 2) < rad**2
            img[mask] = (150, 170, 200)  # skin-ish, flat
            visible = (a[0] - cx) ** 2 + (a[1] - cy) ** 2 >= rad**2
        if exposure:
            g = 1.0 + exposure * np.sin(2 * np.pi * i / 90.0)
            img = img * g + 20.0 * (g - 1.0)
        if noise:
            img = img + rng.normal(0.0, noise, img.shape).astype(np.float32)
        if i in black_frames:
            img = np.zeros_like(img)
            visible = False
        frames.append(np.clip(img + 0.5, 0, 255).astype(np.uint8))
        anchors.append(a)
        pose = motion(float(i))
        Hs.append(hom(pose))
        Rs.append(pose.R)
        vis.append(visible)
    return Sequence(
        frames,
        np.array(anchors),
        np.array(Hs),
        np.array(Rs),
        np.array(vis),
        K,
        tuple(region),
        tuple(anchor),
        fps,
        forward,
    )


def write_video(frames, path: str, fps: float = 30.0) -> str:
    """Write BGR frames as a real video file: MJPG in ``.avi`` (default, intra-frame, high
    quality; works with this OpenCV build) or mp4v in ``.mp4``."""
    import cv2

    if not frames:
        raise ValueError("no frames")
    h, w = frames[0].shape[:2]
    fourcc = "mp4v" if str(path).lower().endswith(".mp4") else "MJPG"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), float(fps), (w, h))
    if not vw.isOpened():
        raise OSError(f"cannot open a video writer for {path}")
    if fourcc == "MJPG":
        vw.set(cv2.VIDEOWRITER_PROP_QUALITY, 100)
    for f in frames:
        if f.shape[:2] != (h, w):
            f = cv2.resize(f, (w, h))
        vw.write(f if f.ndim == 3 else cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    vw.release()
    return str(path)


@dataclass
class CylinderSequence:
    frames: list
    anchors: np.ndarray
    rotations: np.ndarray
    K: np.ndarray
    region: tuple
    anchor: tuple
    radius: float
    fps: float = 30.0


def make_cylinder_sequence(
    width: int = 320,
    height: int = 240,
    n_frames: int = 30,
    *,
    radius: float = 30.0,
    depth: float = 400.0,
    twist: float = 25.0,
    tilt: float = 8.0,
    noise: float = 1.0,
    seed: int = 0,
    fps: float = 30.0,
) -> CylinderSequence:
    """A textured vertical cylinder (wrist/neck, ``radius`` mm, axis at ``depth`` mm) in front
    of a static photograph, twisting about its axis (``twist`` deg amplitude) and tilting.
    Ground truth: the anchor (surface point facing the camera at the image centre row) and the
    rotation relative to the first frame. Rendered by exact ray-cylinder intersection."""
    import cv2

    rng = np.random.default_rng(seed)
    K = default_intrinsics(width, height)
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    skin = texture("astronaut", 400, 400, 0.0).astype(np.float32)  # wrapped texture
    back = cv2.GaussianBlur(texture("coffee", width, height, 0.0), (0, 0), 3).astype(np.float32)
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = np.stack([(xs - cx) / f, (ys - cy) / f, np.ones_like(xs)], -1).reshape(-1, 3)
    t0 = np.array([0.0, 0.0, depth])
    A = np.array([0.0, 0.0, -radius])
    frames, anchors, Rs = [], [], []
    tex_scale = 400 / (np.pi * radius)  # texture pixels per mm of arc
    for i in range(n_frames):
        w = 2 * np.pi * i / 90.0
        R = rot(np.radians(tilt) * np.sin(0.5 * w), 0.0, 0.0) @ rot(0.0, np.radians(twist) * np.sin(w), 0.0)
        R = rot(0, 0, np.radians(tilt * 0.5) * np.sin(0.3 * w)) @ R
        t = t0 + np.array([8 * np.sin(0.4 * w), 5 * np.sin(0.6 * w), 20 * np.sin(0.2 * w)])
        o = -R.T @ t
        d = rays @ R
        a = d[:, 0] ** 2 + d[:, 2] ** 2
        b = 2 * (o[0] * d[:, 0] + o[2] * d[:, 2])
        c = o[0] ** 2 + o[2] ** 2 - radius**2
        disc = b * b - 4 * a * c
        s = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
        P = o + s[:, None] * d
        hit = (disc > 0) & (s > 0) & (np.abs(P[:, 1]) < 3 * radius)
        theta = np.arctan2(P[:, 0], -P[:, 2])
        u = (theta * radius * tex_scale + 200).reshape(height, width).astype(np.float32)
        v = (P[:, 1] * tex_scale + 200).reshape(height, width).astype(np.float32)
        img = cv2.remap(skin, u, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        img = np.where(hit.reshape(height, width, 1), img, back)
        img = img + rng.normal(0, noise, img.shape)
        frames.append(np.clip(img + 0.5, 0, 255).astype(np.uint8))
        X = K @ (R @ A + t)
        anchors.append(X[:2] / X[2])
        Rs.append(R)
    half = f * radius / np.sqrt(depth**2 - radius**2)
    region = (cx - half, cy - 1.2 * radius * f / depth, cx + half, cy + 1.2 * radius * f / depth)
    return CylinderSequence(
        frames, np.array(anchors), np.array(Rs), K, tuple(float(v) for v in region), (float(cx), float(cy)), radius, fps
    )
