// SPDX-License-Identifier: GPL-3.0-or-later
// Camera sources: where the mirror's frames come from. Every source has the same shape,
//
//   {name, width, height, fps, frames, async frame(i) -> THREE.Texture (sRGB; the top row first,
//    or, with `userData.mirrored`, flipped left to right and the bottom row first)}
//
// so that the mirror does not care whether a frame was decoded by the local frame server
// (any video OpenCV reads, frame-exact: the headless command and `--serve`), by the browser
// (a recorded video it plays: a dropped file or a URL), or, later, captured live.
import * as THREE from 'three';
import { MirrorInputError } from './formats.js';

/**
 * Frames decoded by the local frame server of `python -m jewel_mirror mirror` (mirror/server.py):
 * GET BASE/info -> {width, height, fps, frames, name}; GET BASE/mirrored/I -> width x height RGBA
 * bytes of the frame as the mirror shows it (flipped left to right), the bottom row first: a
 * texture in the picture's own layout (`userData.mirrored`), which the executor uploads straight
 * into its picture (no copy of a whole frame on the GPU).
 */
export class FrameServerSource {
  static async open(base) {
    const res = await fetch(`${base}/info`);
    const info = await res.json().catch(() => ({}));
    if (!res.ok) throw new MirrorInputError(info.file || base, info.field || 'video', info.got ?? null, info.expected || 'a video the frame server decodes');
    return new FrameServerSource(base, info);
  }

  constructor(base, info) {
    Object.assign(this, { base, name: info.name, width: info.width, height: info.height, fps: info.fps, frames: info.frames });
    const data = new Uint8Array(this.width * this.height * 4);
    this.texture = new THREE.DataTexture(data, this.width, this.height, THREE.RGBAFormat, THREE.UnsignedByteType);
    Object.assign(this.texture, { flipY: false, colorSpace: THREE.SRGBColorSpace, minFilter: THREE.LinearFilter, magFilter: THREE.LinearFilter, generateMipmaps: false });
    this.texture.userData.mirrored = true;
    this.pending = new Map();
  }

  fetchFrame(i) {
    if (!this.pending.has(i)) {
      this.pending.set(i, fetch(`${this.base}/mirrored/${i}`).then(async (res) => {
        if (!res.ok) throw new MirrorInputError(this.name, `frame ${i}`, res.status, 'a frame the video decodes');
        return new Uint8Array(await res.arrayBuffer());
      }));
    }
    return this.pending.get(i);
  }

  async frame(i) {
    const bytes = await this.fetchFrame(i);
    this.pending.delete(i);
    if (i + 1 < this.frames) this.fetchFrame(i + 1).catch(() => {}); // the next one on its way
    this.texture.image.data.set(bytes.subarray(0, this.texture.image.data.length));
    this.texture.needsUpdate = true;
    return this.texture;
  }
}

/**
 * A recorded video the browser plays (MP4/H.264, WebM: a dropped file or a URL), frame by
 * frame: frame i is shown at (i + 0.5) / fps seconds. The browser does not tell a video's frame
 * rate: the anchors' is taken.
 */
export class VideoElementSource {
  static async open(url, label, fps) {
    const video = document.createElement('video');
    video.muted = true;
    video.playsInline = true;
    video.preload = 'auto';
    video.crossOrigin = 'anonymous';
    await new Promise((ok, fail) => {
      video.addEventListener('loadeddata', ok, { once: true });
      video.addEventListener('error', () => fail(new MirrorInputError(label, 'video', label,
        'a video this browser plays (MP4/H.264 or WebM; other formats through python -m jewel_mirror mirror --serve)')), { once: true });
      video.src = url;
    });
    return new VideoElementSource(video, label, fps);
  }

  constructor(video, name, fps) {
    Object.assign(this, { video, name, width: video.videoWidth, height: video.videoHeight, fps });
    this.frames = Math.max(1, Math.floor(video.duration * fps + 1e-6));
    // a VideoTexture: three.js uploads it at the video's own size (a plain texture of a video
    // element would be sized from its width attribute, 0)
    this.texture = new THREE.VideoTexture(video);
    Object.assign(this.texture, { flipY: false, colorSpace: THREE.SRGBColorSpace, minFilter: THREE.LinearFilter, magFilter: THREE.LinearFilter, generateMipmaps: false });
  }

  async frame(i) {
    const t = (i + 0.5) / this.fps;
    const v = this.video;
    if (Math.abs(v.currentTime - t) > 1e-4 || !this.shown) {
      // seeked, and that frame handed to the compositor (only then can WebGL read it)
      const presented = new Promise((ok) => {
        if (v.requestVideoFrameCallback) v.requestVideoFrameCallback(() => ok());
        setTimeout(ok, 500);
      });
      await new Promise((ok) => {
        v.addEventListener('seeked', ok, { once: true });
        v.currentTime = t;
      });
      await presented;
      this.shown = true;
    }
    this.texture.needsUpdate = true;
    return this.texture;
  }
}
