// SPDX-License-Identifier: GPL-3.0-or-later
// The page a person opens: pick or drop a jewel's export, a recorded mirror video and its
// ANCHORS.json files (or give them in the URL), and watch the jewels worn, in real time.
//
// URL parameters (repeatable where marked +):
//   jewel+=URL[@ANCHOR]   a jewel's NAME.glb (its pass graph beside it)
//   anchors+=[NAME=]URL   an ANCHORS.json of the video (named after its file without NAME=)
//   video=URL             a video the browser plays (MP4/H.264, WebM)
//   frames-from=URL       or the frame server of `python -m jewel_mirror mirror --serve`
//   frames=A:B  size=WxH  msaa=N  recolour[=HUE]  overlay[=URL]  cloth-anchor=NAME  autoplay=1
//   env=URL               a folder of the mirror's fixed shots (xp.png, xm.png, yp.png, zp.png,
//                         zm.png; default: the bundled room)
// The headless command drives the same page through window.jewelMirror.
import { Mirror } from './mirror.js';
import { probeGlsl } from './probe.js';
import { MirrorInputError, parseSize, splitJewel } from './formats.js';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const headless = params.get('headless') === '1';
// the mirror's fixed shots of its room (env=URL of a folder; default: the bundled room)
const envBase = params.get('env') || new URL('../data/preview_env/', location.href).href;
const shotsIn = (base) => (face) => new URL(`${face}.png`, base.endsWith('/') ? base : `${base}/`).href;

const ui = {
  canvas: $('picture'), error: $('error'), progress: $('progress'), bar: $('progress-bar'), log: $('log'),
  play: $('play'), scrub: $('scrub'), counter: $('counter'), speed: $('speed'), passes: $('passes'),
  passList: $('pass-list'), drop: $('drop'), pick: $('pick'), files: $('files'), intro: $('intro'),
};

let mirror = null;
let playing = false;
let current = 0;
let lastStats = null;
const times = [];

function showError(e) {
  const text = e instanceof MirrorInputError ? e.message : `${e?.message ?? e}`;
  ui.error.textContent = `error: ${text}`;
  ui.error.hidden = false;
  playing = false;
  ui.play.textContent = 'Play';
  ui.progress.hidden = true;
  window.jewelMirror.lastError = { message: text, input: e instanceof MirrorInputError };
}

function clearError() {
  ui.error.hidden = true;
  ui.error.textContent = '';
}

function progress(label, done, total) {
  ui.progress.hidden = false;
  ui.bar.style.width = `${Math.round((100 * done) / Math.max(total, 1))}%`;
  ui.bar.textContent = `${label} ${Math.round(done / 1024)} / ${Math.round(total / 1024)} KiB`;
}

function showStats(stats) {
  lastStats = stats;
  ui.counter.textContent = `frame ${stats.frame + 1} / ${mirror.source.frames}`;
  ui.scrub.value = String(stats.frame);
  const now = performance.now();
  times.push(now);
  while (times.length > 30 || (times.length && now - times[0] > 2000)) times.shift();
  const fps = times.length > 1 ? (1000 * (times.length - 1)) / (times[times.length - 1] - times[0]) : 0;
  const q = stats.quality ? ` · stones: ${stats.quality.stones} (budget ${stats.quality.budgetMs.toFixed(0)} ms)` : '';
  ui.speed.textContent = `${fps ? fps.toFixed(1) : '-'} fps · ${stats.ms.toFixed(1)} ms/frame${q}`;
  ui.passes.textContent = `passes: ${stats.executed} of ${stats.total}${stats.hidden.length ? ` (hidden: ${stats.hidden.join(', ')})` : ''}`;
  ui.passList.textContent = stats.passes.join('\n');
}

async function show(i) {
  const stats = await mirror.renderFrame(i);
  showStats(stats);
  return stats;
}

/** Real time: each frame shown when its time comes; a slow machine skips frames. */
async function playLoop() {
  const [start, stop] = mirror.range;
  let t0 = performance.now();
  let f0 = current;
  while (playing) {
    try {
      if (!mirror.lost) await show(current);
    } catch (e) {
      showError(e);
      return;
    }
    const fps = mirror.source.fps;
    const wait = t0 + ((current - f0 + 1) * 1000) / fps - performance.now();
    await new Promise((ok) => (wait > 0 ? setTimeout(ok, wait) : requestAnimationFrame(ok)));
    let next = f0 + Math.floor(((performance.now() - t0) / 1000) * fps);
    if (next <= current) next = current + 1;
    if (next >= stop) { // loop
      next = start;
      f0 = start;
      t0 = performance.now();
    }
    current = next;
  }
}

function setPlaying(on) {
  playing = on;
  ui.play.textContent = on ? 'Pause' : 'Play';
  if (on) playLoop();
}

/** Open the mirror on `config` (see Mirror.open); returns the log lines. */
async function open(config) {
  clearError();
  setPlaying(false);
  ui.progress.hidden = false;
  const msaa = config.msaa ?? params.get('msaa') ?? 'auto';
  mirror?.executor?.dispose(); // other files: what the last ones held on the GPU is given back
  mirror = new Mirror(ui.canvas, {
    msaa,
    display: !headless,
    shots: shotsIn(config.env || envBase),
    onProgress: progress,
    resolve: config.resolve,
    onContextLost: () => { ui.passes.textContent = 'WebGL context lost: waiting for it to be restored'; },
    onContextRestored: () => { show(current).catch(showError); },
  });
  // for a person the stones follow the video's frame rate (?budget=MS, or off); the headless
  // command renders every frame at full quality unless it is given a budget
  const budget = config.budget ?? (headless ? null : params.get('budget') ?? 'auto');
  const log = await mirror.open({ ...config, budget: budget === 'off' ? null : budget });
  ui.log.textContent = log.join('\n');
  ui.progress.hidden = true;
  ui.intro.hidden = true;
  const [start, stop] = mirror.range;
  ui.scrub.min = String(start);
  ui.scrub.max = String(stop - 1);
  current = start;
  for (const el of [ui.play, ui.scrub]) el.disabled = false;
  if (!headless) await show(current);
  return log;
}

function configFromUrl() {
  const jewels = params.getAll('jewel');
  if (!jewels.length) return null;
  const video = params.get('frames-from') ? { frameServer: params.get('frames-from') } : { url: params.get('video') };
  const extras = [];
  const clothAnchor = params.get('cloth-anchor');
  if (params.has('recolour')) extras.push({ kind: 'cloth_recolour', hue_shift: Number(params.get('recolour') || 0.25), anchor: clothAnchor });
  if (params.has('overlay')) extras.push({ kind: 'texture_overlay', texture: params.get('overlay') || null, anchor: clothAnchor });
  return {
    jewels,
    video,
    anchors: params.getAll('anchors'),
    frames: params.get('frames'),
    size: params.get('size') ? parseSize(params.get('size')) : null,
    extras,
    // stones drawn once see their setting from where they sit (?see-setting=STEPS: the march)
    ...(params.has('see-setting') ? { gemProbe: true, gemProbeSteps: Number(params.get('see-setting') || 8) } : {}),
  };
}

/** Picked or dropped files: the .glb files are jewels (@ANCHOR by their order is not known:
 * each goes on the first anchor unless its name says NAME@ANCHOR.glb), .json files that are
 * not pass graphs are anchors, a video file the video; everything else is found by name. */
function configFromFiles(files) {
  const urls = new Map();
  for (const f of files) urls.set(f.name, URL.createObjectURL(f));
  const names = [...urls.keys()];
  const jewels = names.filter((n) => n.toLowerCase().endsWith('.glb')).map((n) => {
    const [base, anchor] = splitJewel(n.replace(/\.glb$/i, ''));
    return anchor ? `${urls.get(n)}@${anchor}` : urls.get(n);
  });
  const anchors = names.filter((n) => /anchors.*\.json$/i.test(n)).map((n) => `${n.replace(/\.json$/i, '').replace(/[._\- ]*anchors$/i, '') || 'anchor'}=${urls.get(n)}`);
  const videoName = names.find((n) => /\.(mp4|webm|mov|m4v|ogv|mkv)$/i.test(n));
  if (!jewels.length) throw new MirrorInputError(null, 'files', names, 'a jewel export (NAME.glb with NAME.passgraph.json)');
  if (!videoName) throw new MirrorInputError(null, 'files', names, 'a recorded mirror video the browser plays (MP4, WebM)');
  if (!anchors.length) throw new MirrorInputError(null, 'files', names, 'its ANCHORS.json (python -m jewel_mirror track)');
  return {
    jewels,
    video: { url: urls.get(videoName), label: videoName },
    anchors,
    resolve: (name) => urls.get(name.split('/').pop()) ?? name,
  };
}

ui.play.addEventListener('click', () => setPlaying(!playing));
ui.scrub.addEventListener('input', () => {
  setPlaying(false);
  current = Number(ui.scrub.value);
  show(current).catch(showError);
});
ui.pick.addEventListener('click', () => ui.files.click());
ui.files.addEventListener('change', () => {
  try {
    open(configFromFiles([...ui.files.files])).then(() => setPlaying(true)).catch(showError);
  } catch (e) {
    showError(e);
  }
});
for (const ev of ['dragenter', 'dragover']) document.addEventListener(ev, (e) => { e.preventDefault(); ui.drop.hidden = false; });
document.addEventListener('dragleave', (e) => { if (!e.relatedTarget) ui.drop.hidden = true; });
document.addEventListener('drop', (e) => {
  e.preventDefault();
  ui.drop.hidden = true;
  try {
    open(configFromFiles([...e.dataTransfer.files])).then(() => setPlaying(true)).catch(showError);
  } catch (err) {
    showError(err);
  }
});
window.addEventListener('error', (e) => showError(e.error || e.message));
window.addEventListener('unhandledrejection', (e) => showError(e.reason));

// What the headless command (and the tests) call.
window.jewelMirror = {
  lastError: null,
  open,
  renderFrame: async (i) => {
    const stats = await mirror.renderFrame(i);
    showStats(stats);
    return stats;
  },
  pixels: () => mirror.pixels(),
  /** The last picture's pixels as base64 (RGBA, top row first). */
  pixelsBase64: () => {
    const bytes = mirror.pixels();
    let s = '';
    for (let i = 0; i < bytes.length; i += 0x8000) s += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
    return btoa(s);
  },
  /** POST the last picture's pixels to `url` (the headless command's sink). */
  postPixels: async (url) => {
    const res = await fetch(url, { method: 'POST', body: mirror.pixels(), headers: { 'Content-Type': 'application/octet-stream' } });
    if (!res.ok) throw new Error(`${url}: HTTP ${res.status}`);
  },
  setSize: (w, h) => mirror.setSize(w, h),
  // (the extension object is kept: a lost context gives none)
  loseContext: () => { (window.jewelMirror.loser = mirror.gl.getExtension('WEBGL_lose_context')).loseContext(); },
  restoreContext: () => window.jewelMirror.loser.restoreContext(),
  isLost: () => mirror.lost || mirror.gl.isContextLost(),
  /** The last frame's output of one pass (a colour or mask resource id) on the picture. */
  showPass: (id) => mirror.executor.showResource(id),
  /** The runtime's GLSL on the GPU, for tests (./probe.js). */
  probe: (body, count) => probeGlsl(body, count),
  info: () => ({ gpu: mirror.gpu, size: mirror.size, frames: mirror.source.frames, fps: mirror.source.fps, range: mirror.range }),
  get stats() { return lastStats; },
};

const config = configFromUrl();
if (config && !headless) {
  open(config).then(() => { if (params.get('autoplay') === '1') setPlaying(true); }).catch(showError);
} else if (!config) {
  ui.intro.hidden = false;
}
