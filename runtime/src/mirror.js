// SPDX-License-Identifier: GPL-3.0-or-later
// The mirror: jewels' exports on tracked anchors over a recorded mirror video, each frame the
// pass graphs executed (./executor.js). The page (./page.js) and the headless command drive it
// through the same calls: open(), renderFrame(i), setSize(), pixels().
import * as THREE from 'three';
import {
  alignAnchors, checkAnchorsForVideo, MirrorInputError, parseFrames, parseJson, readAnchors, splitJewel, splitNamed,
} from './formats.js';
import { FrameBudget, LEVELS, describeLevel } from './budget.js';
import { Executor } from './executor.js';
import { fileName, loadEnvironmentMap, loadJewel } from './jewel.js';
import { studioCamera } from './studio.js';
import { FrameServerSource, VideoElementSource } from './sources.js';

/** fetch() of a file as an ArrayBuffer; a missing or unreadable file is a MirrorInputError. */
export function fetcher(onProgress = () => {}) {
  return async function fetchBytes(url, label = fileName(url)) {
    let res;
    try {
      res = await fetch(url);
    } catch (e) {
      throw new MirrorInputError(label, '(file)', String(e.message || e), 'a file the page can read');
    }
    if (!res.ok) throw new MirrorInputError(label, '(file)', `HTTP ${res.status}`, 'an existing file');
    const total = Number(res.headers.get('content-length')) || 0;
    if (!res.body || !total) return res.arrayBuffer();
    const reader = res.body.getReader();
    const chunks = [];
    let got = 0;
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      chunks.push(value);
      got += value.length;
      onProgress(label, got, total);
    }
    const out = new Uint8Array(got);
    let at = 0;
    for (const c of chunks) { out.set(c, at); at += c.length; }
    return out.buffer;
  };
}

export class Mirror {
  /**
   * `canvas`: the page's canvas. `options`: {msaa, shots(face) -> URL of a fixed shot, onProgress(label,
   * done, total), resolve(name, base) -> URL (dropped files)}.
   */
  constructor(canvas, options = {}) {
    this.canvas = canvas;
    this.options = options;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, alpha: false, preserveDrawingBuffer: true, powerPreference: 'high-performance' });
    this.renderer.setPixelRatio(1);
    this.renderer.autoClear = false;
    this.renderer.outputColorSpace = THREE.LinearSRGBColorSpace; // our shaders encode the output
    this.gl = this.renderer.getContext();
    if (!(this.gl instanceof WebGL2RenderingContext)) throw new MirrorInputError(null, 'browser', 'WebGL 1', 'WebGL 2');
    this.lost = false;
    canvas.addEventListener('webglcontextlost', () => { this.lost = true; this.options.onContextLost?.(); });
    canvas.addEventListener('webglcontextrestored', () => {
      this.lost = false;
      this.executor?.contextRestored();
      if (this.budget) this.executor?.setGemQuality(LEVELS[this.budget.level]);
      this.options.onContextRestored?.();
    });
    this.fetchBytes = fetcher(options.onProgress);
  }

  /**
   * Samples of the multisampled colour passes: `options.msaa`, or 'auto': 4 on a GPU, none on
   * SwiftShader (a CPU, where they cost about three times the frame; the blurred masks
   * anti-alias the jewel's outline against the video either way).
   */
  get msaa() {
    const m = this.options.msaa ?? 'auto';
    if (m !== 'auto') return Number(m);
    return /swiftshader|llvmpipe|software/i.test(this.gpu) ? 0 : 4;
  }

  /** The renderer's own description of the GPU (SwiftShader in the headless command). */
  get gpu() {
    const ext = this.gl.getExtension('WEBGL_debug_renderer_info');
    return ext ? this.gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : this.gl.getParameter(this.gl.RENDERER);
  }

  /**
   * Open the inputs: `jewels` ['URL[@ANCHOR]'], `video` (a source, or {url, label} of a video the
   * browser plays, or {frameServer: base}), `anchors` ['NAME=URL' | 'URL'], optional `frames`
   * 'A:B', `size` [W, H], `extras` (cloth passes). Everything is checked before the first frame.
   */
  async open(config) {
    const { jewels, video, anchors, frames = null, size = null, extras = [], studio = null, budget = null } = config;
    if (!jewels?.length) throw new MirrorInputError(null, 'jewel', jewels, 'at least one jewel (its .glb)');
    if (studio) return this.openStudio(config);
    if (!anchors?.length) throw new MirrorInputError(null, 'anchors', anchors, 'at least one ANCHORS.json');
    const docs = new Map();
    for (const text of anchors) {
      const [name, url] = splitNamed(text);
      if (docs.has(name)) throw new MirrorInputError(null, 'anchors', text, `distinct anchor names ('${name}' is given twice; name them NAME=PATH)`);
      const label = fileName(url);
      const doc = readAnchors(parseJson(new TextDecoder().decode(await this.fetchBytes(url, label)), label), label);
      docs.set(name, { name, doc, file: label });
    }
    const firstDoc = docs.values().next().value.doc;
    this.source = await openSource(video, firstDoc.fps);
    for (const t of docs.values()) {
      checkAnchorsForVideo(t.doc, t.file, this.source);
      const { records, notes } = alignAnchors(t.doc, this.source.fps, this.source.frames, t.file);
      t.records = records;
      t.notes = notes;
    }
    const names = [...docs.keys()];
    const loaded = [];
    const cache = new Map();
    for (const text of jewels) {
      const [url, anchorName] = splitJewel(text);
      const anchor = anchorName ?? names[0];
      if (!docs.has(anchor)) throw new MirrorInputError(null, `anchor of ${fileName(url)}`, anchor, `one of the anchors given: ${names.join(', ')}`);
      if (!cache.has(url)) cache.set(url, await loadJewel(url, { fetchBytes: this.fetchBytes, resolve: this.options.resolve }));
      loaded.push({ jewel: cache.get(url), anchor });
    }
    for (const e of extras) {
      if (e.anchor != null && !docs.has(e.anchor)) throw new MirrorInputError(null, `${e.kind}.anchor`, e.anchor, `one of the anchors given: ${names.join(', ')}`);
      const track = docs.get(e.anchor ?? names[0]);
      if (!track.doc.region) throw new MirrorInputError(track.file, 'region', null, `a tracked region (the ${e.kind} pass follows it)`);
    }
    this.range = parseFrames(frames, this.source.frames);
    this.executor = new Executor(this.renderer, {
      ...executorOptions(config),
      msaa: this.msaa,
      shots: this.options.shots,
      display: this.options.display,
      fetchBytes: this.fetchBytes,
      extras,
    });
    await this.executor.setup(loaded, docs, [this.source.width, this.source.height]);
    this.setSize(...(size || [this.source.width, this.source.height]));
    this.budget = null;
    if (budget != null && budget !== false) {
      const ms = budget === 'auto' ? 1000 / this.source.fps : Number(budget);
      if (!(ms > 0 && ms < 1e6)) throw new MirrorInputError(null, 'budget', budget, "a frame budget in ms (> 0), or 'auto' (the video's frame interval)");
      this.budget = new FrameBudget(ms);
      this.executor.compileGemQualities(LEVELS); // ends at the first level's programs
    }
    this.log = [
      `video: ${this.source.name}, ${this.source.width}x${this.source.height}, ${this.source.frames} frames at ${round(this.source.fps)} fps; rendering frames ${this.range[0]}:${this.range[1]} at ${this.size[0]}x${this.size[1]}`,
      `WebGL 2 on ${this.gpu}; colour passes ${this.msaa ? `multisampled ${this.msaa}x` : 'not multisampled'}`,
      ...(this.budget ? [`frame budget ${round(this.budget.ms)} ms: the traced stones step down to fewer bounces and no dispersion while frames take longer, and back up when there is room`] : []),
      ...this.executor.describe(),
      ...[...docs.values()].flatMap((t) => t.notes.map((n) => (docs.size > 1 ? `note: ${t.name}: ${n}` : `note: ${n}`))),
    ];
    return this.log;
  }

  /**
   * A studio render (docs/runtime.md): one jewel alone in `studio.environment` ({colour: [r, g,
   * b]} linear radiance, or {url, label} of an equirectangular PNG, HDR or EXR) seen from
   * `studio.view` ({yaw, pitch, distanceMm, fov}); one frame, no video.
   */
  async openStudio(config) {
    const { jewels, size, studio } = config;
    this.budget = null;
    const [url] = splitJewel(jewels[0]);
    const jewel = await loadJewel(url, { fetchBytes: this.fetchBytes, resolve: this.options.resolve });
    const [W, H] = size || [512, 512];
    const b = jewel.bounds;
    const cam = studioCamera(studio.view || {}, [W, H], b.min.toArray(), b.max.toArray());
    let map = null;
    const env = studio.environment || {};
    if (env.url) map = await loadEnvironmentMap(env.url, env.label || fileName(env.url), this.fetchBytes);
    const doc = { intrinsics: cam.K, frame_size: [W, H], fps: 1, region: null };
    const track = { name: 'studio', doc, file: 'studio', records: [null], pose: cam.pose, notes: [] };
    this.source = { name: 'studio', width: W, height: H, fps: 1, frames: 1, frame: async () => null };
    this.range = [0, 1];
    this.executor = new Executor(this.renderer, {
      msaa: this.options.msaa === 'auto' || this.options.msaa == null ? 4 : Number(this.options.msaa),
      fetchBytes: this.fetchBytes,
      studio: { colour: env.colour || [1, 1, 1], map, camToWorld: cam.camToWorld },
      ...executorOptions(config),
    });
    await this.executor.setup([{ jewel, anchor: 'studio' }], new Map([['studio', track]]), [W, H]);
    this.setSize(W, H);
    this.log = [
      `studio: ${jewel.name} alone, ${W}x${H}, from yaw ${studio.view?.yaw ?? 0} deg, pitch ${studio.view?.pitch ?? 0} deg at ${(cam.distance * 1000).toFixed(1)} mm, ${env.url ? `environment ${env.label || fileName(env.url)}` : `constant environment ${(env.colour || [1, 1, 1]).join(', ')}`}`,
      `WebGL 2 on ${this.gpu}; colour passes ${this.executor.options.msaa ? `multisampled ${this.executor.options.msaa}x` : 'not multisampled'}`,
      ...this.executor.describe(),
    ];
    return this.log;
  }

  setSize(width, height) {
    this.size = [width, height];
    this.executor.setSize(width, height);
  }

  /** Render video frame `i`: {frame, ms, passes, executed, total, boxes, hidden}. */
  async renderFrame(i) {
    if (this.lost) throw new Error('the WebGL context is lost (waiting for the browser to restore it)');
    const texture = await this.source.frame(i);
    const t0 = performance.now();
    const programs = this.renderer.info.programs?.length ?? 0;
    const stats = this.executor.render(i, texture);
    this.executor.waitForGpu(); // the frame's GPU work done
    stats.ms = performance.now() - t0;
    stats.compiled = (this.renderer.info.programs?.length ?? 0) > programs; // a shader compiled in it
    stats.frame = i;
    if (this.budget) { // the stones of the next frame at the level this one's time calls for
      const level = this.budget.level;
      stats.quality = { level, stones: describeLevel(level), budgetMs: this.budget.ms };
      if (this.budget.update(stats.ms, stats.compiled) !== level) this.executor.setGemQuality(LEVELS[this.budget.level]);
    }
    return stats;
  }

  /** The last rendered picture: RGBA bytes, top row first. */
  pixels() {
    const [W, H] = this.size;
    const gl = this.gl;
    const buf = new Uint8Array(W * H * 4);
    this.renderer.readRenderTargetPixels(this.executor.picture, 0, 0, W, H, buf);
    const row = W * 4;
    const out = new Uint8Array(buf.length);
    for (let y = 0; y < H; y++) out.set(buf.subarray((H - 1 - y) * row, (H - y) * row), y * row);
    return out;
  }
}

/** The options of open() that go to the executor (./executor.js says each). */
const EXECUTOR_OPTIONS = ['stones', 'bounces', 'dispersion', 'flagNonFinite', 'gemLod', 'gemLodMinBounces', 'gemProbe', 'gemProbeSteps', 'profile'];
const executorOptions = (config) => Object.fromEntries(EXECUTOR_OPTIONS.map((k) => [k, config[k]]));

async function openSource(video, fps) {
  if (video && typeof video.frame === 'function') return video;
  if (video?.frameServer) return FrameServerSource.open(video.frameServer);
  if (video?.url) return VideoElementSource.open(video.url, video.label || fileName(video.url), fps);
  throw new MirrorInputError(null, 'video', video, 'a recorded mirror video');
}

const round = (x) => Math.round(x * 1000) / 1000;
