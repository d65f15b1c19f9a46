// SPDX-License-Identifier: GPL-3.0-or-later
// Reading what the mirror is given: a jewel's export (NAME.glb and the pass graph beside it),
// a recorded mirror video's ANCHORS.json files, and their alignment in time.
//
// Everything here is plain data and plain JavaScript (no three.js, no DOM), so that it runs
// under node as well as in the page. The formats are specified in docs/passgraph.md,
// docs/export.md and docs/anchors.md; a mistake in them stops with one MirrorInputError that
// names the file, the field, what it got and what was expected.

export const PASSGRAPH_FORMAT = 'jewel_mirror.passgraph';
export const PASSGRAPH_READER = [1, 1];
/** Major and newest minor version of the pass graph this runtime executes. */
export const EXPORT_FORMAT = 'jewel_mirror.export';
export const ANCHORS_FORMAT = 'jewel_mirror.anchors';

/** The shaders each pass kind may name (pass graph 1.x), and nothing else. */
export const PASS_SHADERS = {
  environment_cubemap: ['jm_cubemap_compose'],
  colour: ['jm_colour_opaque', 'jm_colour_reflective', 'jm_colour_refractive',
    'jm_colour_refractive_dispersive'],
  mask: ['jm_mask_from_alpha'],
  blur: ['jm_blur_gaussian'],
  composite: ['jm_composite_back_to_front'],
  image_based: ['jm_image_based'],
};
export const RESERVED_KINDS = ['shadow'];
export const SCREEN = 'screen';
export const SHARED = 'shared';

export class MirrorInputError extends Error {
  /** A mistake in what the mirror was given, phrased for the person who gave it. */
  constructor(file, field, got, expected) {
    super(`${file ? `${file}: ` : ''}${field}: got ${show(got)}, expected ${expected}`);
    this.name = 'MirrorInputError';
    this.file = file;
    this.field = field;
    this.got = got;
    this.expected = expected;
  }
}

function show(value) {
  if (value === undefined) return 'nothing';
  if (typeof value === 'string') return `'${value.length > 80 ? `${value.slice(0, 77)}...` : value}'`;
  try {
    const text = JSON.stringify(value);
    return text.length > 80 ? `${text.slice(0, 77)}...` : text;
  } catch {
    return String(value);
  }
}

const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);
const isFiniteNumber = (v) => typeof v === 'number' && Number.isFinite(v);

export function parseJson(text, file) {
  try {
    return JSON.parse(text);
  } catch (e) {
    throw new MirrorInputError(file, '(file)', e.message, 'a JSON document');
  }
}

// ---------------------------------------------------------------------------------------------
// The pass graph
// ---------------------------------------------------------------------------------------------
/** The version string's [major, minor], or null. */
export function semver(version) {
  const m = /^(\d+)\.(\d+)\.(\d+)$/.exec(String(version));
  return m ? [Number(m[1]), Number(m[2])] : null;
}

/**
 * Check a pass graph document (parsed JSON) for what executing it needs: the format, a 1.x
 * version no newer than this reader, known pass kinds and shaders, resources that exist, inputs
 * written by earlier passes (or kept from the previous frame), exactly one pass to the screen,
 * the last. Returns the document. A kind this runtime does not execute is an error, never a
 * silent skip.
 */
export function readPassGraph(doc, file) {
  if (!isObject(doc)) throw new MirrorInputError(file, '(document)', typeof doc, 'a pass graph object');
  if (doc.format !== PASSGRAPH_FORMAT) {
    throw new MirrorInputError(file, 'format', doc.format, `'${PASSGRAPH_FORMAT}'`);
  }
  const v = semver(doc.version);
  const [major, minor] = PASSGRAPH_READER;
  if (!v || v[0] !== major || v[1] > minor) {
    throw new MirrorInputError(file, 'version', doc.version,
      `a pass graph version ${major}.x no newer than ${major}.${minor} (this runtime's reader)`);
  }
  for (const key of ['screen', 'resources', 'passes', 'nodes']) {
    if (doc[key] === undefined) throw new MirrorInputError(file, key, undefined, 'present (pass graph 1.x)');
  }
  if (!Array.isArray(doc.screen) || doc.screen.length !== 2 || !doc.screen.every((x) => Number.isInteger(x) && x > 0)) {
    throw new MirrorInputError(file, 'screen', doc.screen, '[width, height] in pixels');
  }
  const resources = new Map();
  doc.resources.forEach((r, i) => {
    if (!isObject(r) || typeof r.id !== 'string') throw new MirrorInputError(file, `resources[${i}]`, r, 'a resource with an id');
    if (resources.has(r.id)) throw new MirrorInputError(file, `resources[${i}].id`, r.id, 'an id no other resource has');
    resources.set(r.id, r);
  });
  const nodes = new Set(doc.nodes.map((n) => n.id));
  const written = new Map();
  doc.passes.forEach((p, i) => {
    const where = `passes[${i}]`;
    if (!isObject(p)) throw new MirrorInputError(file, where, p, 'a pass object');
    if (RESERVED_KINDS.includes(p.kind)) {
      throw new MirrorInputError(file, `${where}.kind`, p.kind,
        `a pass kind this runtime executes (${Object.keys(PASS_SHADERS).join(', ')}); '${p.kind}' is reserved in 1.x`);
    }
    const shaders = PASS_SHADERS[p.kind];
    if (!shaders) {
      throw new MirrorInputError(file, `${where}.kind`, p.kind,
        `a pass kind this runtime executes (${Object.keys(PASS_SHADERS).join(', ')})`);
    }
    if (!shaders.includes(p.shader)) {
      throw new MirrorInputError(file, `${where}.shader`, p.shader, `a ${p.kind} shader (${shaders.join(', ')})`);
    }
    (p.draws || []).forEach((d, j) => {
      if (!nodes.has(d)) throw new MirrorInputError(file, `${where}.draws[${j}]`, d, 'the id of a listed node');
    });
    (p.inputs || []).forEach((inp, j) => {
      const r = resources.get(inp.resource);
      if (!r) throw new MirrorInputError(file, `${where}.inputs[${j}].resource`, inp.resource, 'a listed resource');
      if (r.kind === 'target' || r.kind === 'cubemap_target') {
        if (inp.frame === 'previous') {
          if (!r.history) throw new MirrorInputError(file, `${where}.inputs[${j}]`, inp.resource, 'a target with history to read its previous frame');
        } else if (!written.has(inp.resource)) {
          throw new MirrorInputError(file, `${where}.inputs[${j}].resource`, inp.resource,
            'a target written by an earlier pass (passes in dependency order)');
        }
      }
    });
    const isLast = i === doc.passes.length - 1;
    if (p.output === SCREEN) {
      if (!isLast) throw new MirrorInputError(file, `${where}.output`, p.output, 'the screen for the last pass only');
    } else {
      const r = resources.get(p.output);
      if (!r || (r.kind !== 'target' && r.kind !== 'cubemap_target')) {
        throw new MirrorInputError(file, `${where}.output`, p.output, "a listed render target or 'screen'");
      }
      written.set(p.output, i);
      if (isLast) throw new MirrorInputError(file, `${where}.output`, p.output, "'screen' (the last pass draws to the screen)");
    }
    if (p.depth) written.set(p.depth, i);
    if (p.kind === 'composite') {
      const inputs = new Set((p.inputs || []).map((x) => x.resource));
      (p.params?.layers || []).forEach((layer, k) => {
        for (const key of ['colour', 'mask', 'depth']) {
          if (layer[key] != null && !inputs.has(layer[key])) {
            throw new MirrorInputError(file, `${where}.params.layers[${k}].${key}`, layer[key], "one of the pass's inputs");
          }
        }
      });
      (p.params?.shadows || []).forEach((s, k) => {
        if (!inputs.has(s.mask)) throw new MirrorInputError(file, `${where}.params.shadows[${k}].mask`, s.mask, "one of the pass's inputs");
        for (const key of ['strength', 'scale']) {
          if (!isFiniteNumber(s[key])) throw new MirrorInputError(file, `${where}.params.shadows[${k}].${key}`, s[key], 'a finite number');
        }
      });
    }
    if (p.kind === 'image_based') {
      const a = p.params?.capture_angles;
      if (!Array.isArray(a) || !a.length || !a.every(isFiniteNumber) || a.some((x, k) => k && x <= a[k - 1])) {
        throw new MirrorInputError(file, `${where}.params.capture_angles`, a, 'strictly increasing angles in degrees');
      }
      if (!['nearest', 'linear', 'bezier'].includes(p.params.blend)) {
        throw new MirrorInputError(file, `${where}.params.blend`, p.params.blend, 'nearest, linear or bezier');
      }
    }
  });
  if (!doc.passes.length || doc.passes[doc.passes.length - 1].output !== SCREEN) {
    throw new MirrorInputError(file, 'passes', doc.passes.length, 'a last pass that draws to the screen');
  }
  return doc;
}

// ---------------------------------------------------------------------------------------------
// The glTF export
// ---------------------------------------------------------------------------------------------
/** The JSON chunk of a binary glTF (.glb), checked for the container's own structure. */
export function glbJson(buffer, file) {
  const bytes = new Uint8Array(buffer);
  const view = new DataView(buffer);
  if (bytes.length < 20 || view.getUint32(0, true) !== 0x46546c67) {
    throw new MirrorInputError(file, '(file)', `${bytes.length} bytes`, "a binary glTF file ('glTF' header)");
  }
  const length = view.getUint32(12, true);
  if (view.getUint32(16, true) !== 0x4e4f534a || 20 + length > bytes.length) {
    throw new MirrorInputError(file, '(file)', 'no JSON chunk', 'a binary glTF file with its JSON chunk first');
  }
  const text = new TextDecoder().decode(bytes.subarray(20, 20 + length));
  return parseJson(text, file);
}

/**
 * What makes a glTF a Jewel Mirror export: the root's extras.jewel_mirror (format
 * jewel_mirror.export: the jewel, the pass graph's file name), or, for an image-based jewel of a
 * turntable reconstruction, a node whose extras.jm_image_based names its pass graph. Returns
 * {jewel, passgraph, kind: 'modelled'|'image_based', variants}.
 */
export function exportInfo(json, file) {
  const root = json?.extras?.jewel_mirror;
  if (isObject(root) && root.format === EXPORT_FORMAT) {
    if (typeof root.passgraph !== 'string' || !root.passgraph) {
      throw new MirrorInputError(file, 'extras.jewel_mirror.passgraph', root.passgraph, "the pass graph's file name");
    }
    return { jewel: root.jewel, passgraph: root.passgraph, kind: 'modelled', variants: root.variants || [] };
  }
  for (const node of json?.nodes || []) {
    const raw = node?.extras?.jm_image_based;
    if (raw === undefined) continue;
    let info = raw;
    if (typeof raw === 'string') info = parseJson(raw, `${file} (extras.jm_image_based)`);
    if (!isObject(info) || typeof info.passgraph !== 'string') {
      throw new MirrorInputError(file, `nodes[${node.name}].extras.jm_image_based.passgraph`, info?.passgraph, "the pass graph's file name");
    }
    return { jewel: node.name, passgraph: info.passgraph, kind: 'image_based', variants: [] };
  }
  throw new MirrorInputError(file, 'extras.jewel_mirror', root === undefined ? undefined : root,
    `a Jewel Mirror export (format '${EXPORT_FORMAT}', written by python -m jewel_mirror export or the turntable command)`);
}

// ---------------------------------------------------------------------------------------------
// ANCHORS.json
// ---------------------------------------------------------------------------------------------
const isVec = (v, n) => Array.isArray(v) && v.length === n && v.every(isFiniteNumber);
const isMat3 = (m) => Array.isArray(m) && m.length === 3 && m.every((row) => isVec(row, 3));

/** Check an ANCHORS.json document for what the mirror reads of it. */
export function readAnchors(doc, file) {
  if (!isObject(doc)) throw new MirrorInputError(file, '(document)', typeof doc, 'an ANCHORS.json object');
  if (doc.format !== ANCHORS_FORMAT) throw new MirrorInputError(file, 'format', doc.format, `'${ANCHORS_FORMAT}'`);
  if (doc.version !== 1) throw new MirrorInputError(file, 'version', doc.version, '1');
  if (!Array.isArray(doc.frame_size) || doc.frame_size.length !== 2 || !doc.frame_size.every((x) => Number.isInteger(x) && x > 0)) {
    throw new MirrorInputError(file, 'frame_size', doc.frame_size, '[width, height] in pixels');
  }
  if (!isFiniteNumber(doc.fps) || doc.fps <= 0) throw new MirrorInputError(file, 'fps', doc.fps, 'a frame rate > 0');
  if (!isMat3(doc.intrinsics)) throw new MirrorInputError(file, 'intrinsics', '...', 'a 3x3 camera matrix of finite numbers');
  const K = doc.intrinsics;
  if (!(K[0][0] > 0 && K[1][1] > 0) || K[2][0] !== 0 || K[2][1] !== 0 || K[2][2] !== 1 || K[1][0] !== 0) {
    throw new MirrorInputError(file, 'intrinsics', K, 'a camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0');
  }
  if (doc.region != null && !isVec(doc.region, 4)) throw new MirrorInputError(file, 'region', doc.region, 'X0, Y0, X1, Y1 in pixels');
  if (!Array.isArray(doc.frames) || !doc.frames.length) throw new MirrorInputError(file, 'frames', doc.frames, 'a list of frame records');
  doc.frames.forEach((f, i) => {
    const where = `frames[${i}]`;
    if (!isObject(f)) throw new MirrorInputError(file, where, f, 'a frame record');
    if (!Number.isInteger(f.index) || f.index < 0) throw new MirrorInputError(file, `${where}.index`, f.index, 'a frame number >= 0');
    if (f.time != null && (!isFiniteNumber(f.time) || f.time < 0)) throw new MirrorInputError(file, `${where}.time`, f.time, 'seconds >= 0');
    if (f.lost) return;
    if (!isVec(f.anchor, 2)) throw new MirrorInputError(file, `${where}.anchor`, f.anchor, 'two finite pixel coordinates');
    if (f.homography != null && !isMat3(f.homography)) throw new MirrorInputError(file, `${where}.homography`, '...', 'a 3x3 matrix');
    if (f.rotation != null) {
      const R = f.rotation.matrix;
      if (!isMat3(R) || !orthonormal(R)) throw new MirrorInputError(file, `${where}.rotation.matrix`, '...', 'an orthonormal 3x3 matrix');
    }
    if (f.position_mm != null && !isVec(f.position_mm, 3)) {
      throw new MirrorInputError(file, `${where}.position_mm`, f.position_mm, 'three finite numbers (mm)');
    }
  });
  return doc;
}

function orthonormal(R) {
  for (let i = 0; i < 3; i++) {
    for (let j = 0; j < 3; j++) {
      const d = R[i][0] * R[j][0] + R[i][1] * R[j][1] + R[i][2] * R[j][2];
      if (Math.abs(d - (i === j ? 1 : 0)) > 1e-4) return false;
    }
  }
  return true;
}

/** The name of an anchor from its file: 'left.ANCHORS.json' -> 'left', 'ANCHORS.json' -> 'anchor'. */
export function anchorName(path) {
  let stem = String(path).split(/[\\/]/).pop().split('?')[0];
  if (stem.toLowerCase().endsWith('.json')) stem = stem.slice(0, -5);
  if (stem.toLowerCase().endsWith('anchors')) stem = stem.slice(0, -7);
  stem = stem.replace(/[._\- ]+$/, '');
  return stem || 'anchor';
}

/** 'NAME=PATH' -> [NAME, PATH]; a plain path is named by anchorName. */
export function splitNamed(text) {
  const k = text.indexOf('=');
  if (k > 0 && !/^[a-z]+:\/\//i.test(text.slice(0, k + 3))) {
    const name = text.slice(0, k).trim();
    if (name && !name.includes('/')) return [name, text.slice(k + 1)];
  }
  return [anchorName(text), text];
}

/** 'PATH@ANCHOR' -> [PATH, ANCHOR]; without '@' -> [PATH, null]. */
export function splitJewel(text) {
  const k = text.lastIndexOf('@');
  if (k > 0 && !text.slice(k + 1).includes('/')) {
    const anchor = text.slice(k + 1).trim();
    if (!anchor) throw new MirrorInputError(null, 'jewel', text, 'JEWEL or JEWEL@ANCHOR with an anchor name');
    return [text.slice(0, k), anchor];
  }
  return [text, null];
}

/**
 * Anchor records per video frame, as the Blender preview aligns them (nearest record in time
 * within half a frame; anchors at another frame rate are resampled, a video frame no record
 * covers counts as lost, records past the video's end are ignored). A frame-rate mismatch of
 * more than maxFpsRatio is a mistake. Returns {records: [record|null], notes: [text]}.
 */
export function alignAnchors(doc, videoFps, videoFrames, file = null, maxFpsRatio = 4) {
  const notes = [];
  const aFps = Number(doc.fps || videoFps);
  const ratio = Math.max(aFps, videoFps) / Math.max(Math.min(aFps, videoFps), 1e-9);
  if (ratio > maxFpsRatio) {
    throw new MirrorInputError(file, 'fps', aFps,
      `a frame rate within ${maxFpsRatio}x of the video's ${round(videoFps)} fps (anchors for another video?)`);
  }
  const frames = doc.frames;
  const times = frames.map((f) => (f.time != null ? Number(f.time) : f.index / aFps));
  if (Math.abs(aFps - videoFps) > 1e-3 * videoFps) {
    notes.push(`anchors at ${round(aFps)} fps, video at ${round(videoFps)} fps: anchors resampled to the video's frames (nearest in time)`);
  }
  const half = 0.5 / videoFps + 1e-6;
  const tol = Math.max(half, 0.5 / aFps + 1e-6);
  // nearest record in time (the first of equally near ones, as numpy's argmin), by bisection
  const order = times.map((_, k) => k).sort((a, b) => times[a] - times[b] || a - b);
  const records = [];
  let uncovered = 0;
  for (let i = 0; i < videoFrames; i++) {
    const t = i / videoFps;
    const k = nearest(times, order, t);
    if (k < 0 || Math.abs(times[k] - t) > tol) {
      uncovered++;
      records.push(null);
      continue;
    }
    const rec = frames[k];
    records.push(rec.lost ? null : rec);
  }
  if (uncovered === videoFrames) {
    throw new MirrorInputError(file, 'frames', `${frames.length} records over ${round(times[0] ?? 0)}-${round(times[times.length - 1] ?? 0)} s`,
      `records within the video's ${round((videoFrames - 1) / videoFps)} s (anchors for another video?)`);
  }
  if (uncovered) {
    notes.push(`video has ${videoFrames} frames, anchors cover ${videoFrames - uncovered}: the other ${uncovered} count as lost (jewel hidden)`);
  }
  const extra = times.filter((t) => t > (videoFrames - 1) / videoFps + half).length;
  if (extra) notes.push(`anchors have ${extra} records past the video's end: ignored`);
  return { records, notes };
}

function nearest(times, order, t) {
  if (!order.length) return -1;
  let lo = 0;
  let hi = order.length - 1;
  while (lo < hi) { // first position with times >= t
    const mid = (lo + hi) >> 1;
    if (times[order[mid]] < t) lo = mid + 1; else hi = mid;
  }
  let best = order[lo];
  if (lo > 0) {
    const prev = order[lo - 1];
    const dp = Math.abs(times[prev] - t);
    const db = Math.abs(times[best] - t);
    if (dp < db || (dp === db && prev < best)) best = prev;
  }
  return best;
}

const round = (x) => Math.round(x * 1000) / 1000;

/** The anchors must be for this video: same frame size. */
export function checkAnchorsForVideo(doc, file, video) {
  const [w, h] = doc.frame_size;
  if (w !== video.width || h !== video.height) {
    throw new MirrorInputError(file, 'frame_size', [w, h],
      `the video's frame size [${video.width}, ${video.height}] (anchors for another video?)`);
  }
}

/** 'A:B' (0-based video frames, B exclusive, either may be empty) -> [start, stop). */
export function parseFrames(text, total) {
  if (text == null || text === '') return [0, total];
  const m = /^\s*(-?\d*)\s*:\s*(-?\d*)\s*$/.exec(String(text));
  if (!m) throw new MirrorInputError(null, 'frames', text, 'A:B with integer frame numbers, e.g. 0:24');
  const start = Math.max(0, m[1] === '' ? 0 : Number(m[1]));
  const stop = Math.min(total, m[2] === '' ? total : Number(m[2]));
  if (stop <= start) throw new MirrorInputError(null, 'frames', text, `a non-empty range inside 0:${total}`);
  return [start, stop];
}

/** 'WxH' -> [W, H] (each 1..8192). */
export function parseSize(text) {
  const m = /^\s*(\d+)\s*[xX]\s*(\d+)\s*$/.exec(String(text));
  const size = m ? [Number(m[1]), Number(m[2])] : null;
  if (!size || !size.every((x) => x >= 1 && x <= 8192)) throw new MirrorInputError(null, 'size', text, 'WxH in pixels, each 1 to 8192');
  return size;
}
