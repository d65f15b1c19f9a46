// SPDX-License-Identifier: GPL-3.0-or-later
// The pass graph executed as written (docs/passgraph.md, "Executing a pass graph").
//
// Every pass of every jewel's graph becomes a step in the graph's (dependency) order: its output
// a render target, its inputs bound as textures (the video frame, fixed shots, outputs of earlier
// passes, or, for history, the previous frame's). Several jewels, each on its named anchor, are
// executed as the Blender preview does: one environment cube map for all (its faces the union of
// theirs), each jewel's own colour / mask / blur chains, one composition over the mirrored video
// with every jewel's shadows first and then every layer back to front, the layers of different
// jewels (and of a depth group) ordered per pixel by depth.
//
// What a frame does not need is not run, and counted: the passes of a jewel whose anchor is lost
// (it is hidden) or whose parts are outside the picture; the environment's live faces when no
// jewel is seen. Every pass works in the pixel box its parts cover (grown by the blur and the
// shadow's move), so a small jewel costs little on a large picture.
import * as THREE from 'three';
import {
  anchorPose, clipBox, growBox, jewelDistance, mirroredK, projectedExtent, projectionFromK, scaleK,
  scalePixel, screenBox, transformCorners, unionBox,
} from './camera.js';
import { MirrorInputError, SHARED } from './formats.js';
import { loadImageTexture } from './jewel.js';
import { imageBasedMaterial, opaqueMaterial, probeDistanceMaterial, reflectiveMaterial } from './materials.js';
import {
  accumulateMaterial, backgroundMaterial, bindStudio, blurMaterial, cubeFaceMaterial, environmentMeanMaterial,
  layerMaterial,
  maskMaterial, outputMaterial, passViewMaterial, ScreenPass, scissor, shadowMaterial,
} from './screen.js';
import { createGemMaterial } from './gems.js';
import { createStoneMaterial } from './stones.js';

const FACES = ['x+', 'x-', 'y+', 'y-', 'z+', 'z-'];

/** How far from `centre` the parts of `units` reach: the farthest corner of their bounding box. */
function reach(units, centre) {
  const box = new THREE.Box3();
  for (const u of units) for (const o of u.objects) box.expandByObject(o);
  if (box.isEmpty()) return 0;
  let far = 0;
  for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y]) for (const z of [box.min.z, box.max.z]) {
    far = Math.max(far, Math.hypot(x - centre.x, y - centre.y, z - centre.z));
  }
  return far;
}
/** Pixels per cube face of a stone's probe. */
const PROBE_SIZE = 128;
/** GL cube face (+X, -X, +Y, -Y, +Z, -Z) of each pass-graph face, camera frame. */
const GL_FACE = { 'x+': 0, 'x-': 1, 'z+': 2, 'z-': 3, 'y+': 4, 'y-': 5 };
const FILE_FACE = (f) => f.replace('+', 'p').replace('-', 'm');
const BLANK = new THREE.DataTexture(new Uint8Array([0, 0, 0, 0]), 1, 1);
BLANK.needsUpdate = true;

/** The unit a pass id names: 'colour:<unit>' -> '<unit>'. */
export const unitOf = (id) => id.slice(id.indexOf(':') + 1);

export class Executor {
  /**
   * `renderer`: a three.js WebGLRenderer (WebGL 2). `options.msaa`: samples of the colour
   * targets (0: none); `options.shots(face)`: the URL of the mirror's fixed shot of a face
   * ('xp', 'xm', 'yp', 'ym', 'zp', 'zm');
   * `options.fetchBytes`: as for loadJewel; `options.extras`: optional cloth passes
   * [{kind: 'cloth_recolour'|'texture_overlay', anchor, hue_shift, texture}]; `options.studio`:
   * a studio render ({colour | map, camToWorld}: the jewel alone in that environment, on a track
   * whose `pose` is fixed, no video); `options.stones`: 'traced' (default), 'simple', 'threejs';
   * `options.bounces`: the gems' bounce limit; `options.gemProbe`: a stone drawn once sees its
   * setting from where it sits (`options.gemProbeSteps`: its rays marched that many steps to
   * where they meet it; 0: looked up along their direction); `options.profile`: every pass
   * waited for and timed (the frame's `passMs`).
   */
  constructor(renderer, options = {}) {
    this.renderer = renderer;
    this.options = { msaa: 4, ...options };
    const steps = this.options.gemProbeSteps;
    if (steps != null && !(Number.isInteger(steps) && steps >= 0 && steps <= 64)) {
      throw new MirrorInputError(null, 'gemProbeSteps (see-setting)', steps, 'the steps of the march to a stone\'s setting, an integer in [0, 64]');
    }
    this.screen = new ScreenPass();
    this.scene = new THREE.Scene();
    this.scene.matrixWorldAutoUpdate = false;
    this.camera = new THREE.Camera();
    this.materials = {
      faces: {}, mask: maskMaterial(), blur: blurMaterial(), background: backgroundMaterial(),
      shadow: shadowMaterial(), accumulate: accumulateMaterial(), output: outputMaterial(), layers: new Map(),
    };
    this.notes = [];
    this.size = null;
    this.floatBlend = Boolean(renderer.extensions.get('EXT_float_blend'));
  }

  /**
   * Put `jewels` ([{jewel, anchor}]) on the anchors (`anchors`: Map name -> {doc, file,
   * records}, the first the camera's) of a video of `videoSize` [w, h].
   */
  async setup(jewels, anchors, videoSize) {
    this.anchors = anchors;
    this.videoSize = videoSize;
    const first = anchors.values().next().value;
    this.cameraDoc = first.doc;
    const counts = new Map();
    for (const j of jewels) counts.set(j.jewel.name, (counts.get(j.jewel.name) || 0) + 1);
    this.instances = jewels.map(({ jewel, anchor }, index) => {
      const track = anchors.get(anchor);
      const key = counts.get(jewel.name) > 1 ? `${jewel.name}_${anchor.replace(/[^A-Za-z0-9_-]+/g, '_')}` : jewel.name;
      const group = new THREE.Group();
      group.matrixAutoUpdate = false;
      this.scene.add(group);
      return {
        index, key, jewel, anchor, track, group, distance: jewelDistance(jewel.size, track.doc), steps: [], units: new Map(),
        corners: jewel.cornersOf([...jewel.nodes.keys()]),
      };
    });
    const keys = this.instances.map((i) => i.key);
    if (new Set(keys).size !== keys.length) {
      throw new MirrorInputError(null, 'jewels', keys, 'one anchor per copy of a jewel');
    }
    const distances = this.instances.map((i) => i.distance);
    this.near = Math.min(0.1, 0.05 * Math.min(...distances, 2));
    this.far = Math.max(100, 100 * Math.max(...distances, 1));
    for (const t of anchors.values()) {
      const K = t.doc.intrinsics;
      const K0 = this.cameraDoc.intrinsics;
      if (K.some((row, i) => row.some((v, j) => Math.abs(v - K0[i][j]) > 1e-6 * Math.max(1, Math.abs(K0[i][j]))))) {
        this.notes.push(`anchor ${t.name}: other intrinsics than the first anchor's; the camera uses the first's`);
      }
    }
    await this.setupEnvironment();
    for (const inst of this.instances) this.setupInstance(inst);
    if (this.environment) { // mip levels only for a metal rough enough to read them
      const size = this.environment.target.width;
      const parts = this.parts();
      const lods = parts.map((p) => p.maxLod?.(size) ?? 0);
      this.environment.mipmaps = Math.max(0, ...lods) > 0.25;
      if (!this.environment.mipmaps) this.environment.target.texture.minFilter = THREE.LinearFilter;
      if (parts.some((p) => p.needsEnvironmentMean)) { // the stones' light trapped past their bounce limit
        this.environment.mean = new THREE.WebGLRenderTarget(1, 1, { type: THREE.HalfFloatType, depthBuffer: false });
        this.materials.mean = environmentMeanMaterial();
      }
    }
    this.setupComposite();
    this.totalPasses = (this.environment ? 1 : 0) + this.instances.reduce((n, i) => n + i.steps.length, 0) + 1;
    for (const extra of this.options.extras || []) await this.setupExtra(extra);
  }

  // ------------------------------------------------------------------------------------------
  // Environment: the shared cube map of Fig. 3
  // ------------------------------------------------------------------------------------------
  async setupEnvironment() {
    if (this.options.studio) { // the studio's environment all round, in radiance
      const target = new THREE.WebGLCubeRenderTarget(this.options.studio.cubeSize || 1024, { type: THREE.HalfFloatType, generateMipmaps: false, depthBuffer: false });
      target.texture.minFilter = THREE.LinearMipmapLinearFilter;
      target.texture.magFilter = THREE.LinearFilter;
      this.environment = { pass: 'environment (studio)', target, faces: [...FACES], live: {}, textures: {}, liveFaces: [], staticDone: false, mipmaps: false };
      return;
    }
    const faces = new Set();
    const live = {};
    let size = 0;
    let pass = null;
    for (const inst of this.instances) {
      const g = inst.jewel.graph;
      const cube = g.resources.find((r) => r.kind === 'cubemap' || r.kind === 'cubemap_target');
      if (!cube) continue;
      (cube.faces || []).forEach((f) => faces.add(f));
      size = Math.max(size, cube.size[0]);
      const p = g.passes.find((q) => q.kind === 'environment_cubemap');
      if (p) {
        pass = pass || `${p.id}`;
        for (const [f, v] of Object.entries(p.params.faces || {})) {
          live[f] = Math.max(live[f] || 0, Number(v.live_fraction) || 0);
        }
      }
    }
    if (!faces.size) {
      this.environment = null;
      return;
    }
    const target = new THREE.WebGLCubeRenderTarget(size, { type: THREE.UnsignedByteType, generateMipmaps: false, depthBuffer: false });
    target.texture.colorSpace = THREE.SRGBColorSpace;
    target.texture.minFilter = THREE.LinearMipmapLinearFilter;
    target.texture.magFilter = THREE.LinearFilter;
    // the fixed shots are the mirror's own (its room), not the jewel's: read from the
    // environment folder (docs/passgraph.md), named by face as the preview's (xp.png, ...)
    const textures = {};
    for (const f of faces) {
      if ((live[f] || 0) >= 1) continue;
      textures[f] = await loadImageTexture(this.options.shots(FILE_FACE(f)), `${FILE_FACE(f)}.png`, this.options.fetchBytes, `environment shot ${f}`);
    }
    this.environment = {
      pass, target, faces: [...faces], live, textures,
      liveFaces: [...faces].filter((f) => (live[f] || 0) > 0),
      staticDone: false,
      mipmaps: false,
    };
  }

  renderEnvironment(frame, liveOnly, timed = () => {}) {
    const env = this.environment;
    const studio = Boolean(this.options.studio);
    const K = mirroredK(this.cameraDoc);
    const faces = liveOnly ? env.liveFaces : env.faces;
    for (const f of faces) {
      const m = (this.materials.faces[f] ||= cubeFaceMaterial(GL_FACE[f], studio));
      const u = m.uniforms;
      u.faceSize.value = env.target.width;
      u.shot.value = env.textures[f] || BLANK;
      u.hasShot.value = env.textures[f] ? 1 : 0;
      bindVideo(u, frame, this.videoSize);
      u.K.value.set(K[0][0], K[0][1], K[0][2], K[1][0], K[1][1], K[1][2], K[2][0], K[2][1], K[2][2]);
      u.liveBack.value = env.live['y-'] > 0 ? 1 : 0;
      u.liveFront.value = env.live['y+'] || 0;
      bindStudio(m, this.options.studio);
      this.screen.mesh.material = m;
      env.target.scissor.set(0, 0, env.target.width, env.target.height);
      env.target.scissorTest = false;
      const fraction = env.live[f] || 0;
      if (liveOnly && fraction > 0 && fraction < 1) { // only the live square of the face
        const side = Math.ceil(Math.sqrt(Math.min(fraction, 1)) * env.target.width) + 2;
        const o = Math.max(0, Math.floor((env.target.width - side) / 2));
        env.target.scissor.set(o, o, Math.min(side, env.target.width - o), Math.min(side, env.target.width - o));
        env.target.scissorTest = true;
      }
      this.renderer.setRenderTarget(env.target, GL_FACE[f]);
      this.renderer.render(this.screen.mesh, this.screen.camera);
    }
    env.target.scissorTest = false;
    timed('environment faces');
    if (env.mipmaps) { // the mip levels once for the faces drawn (rough metals read them)
      const gl = this.renderer.getContext();
      const tex = this.renderer.properties.get(env.target.texture).__webglTexture;
      this.renderer.state.bindTexture(gl.TEXTURE_CUBE_MAP, tex);
      gl.generateMipmap(gl.TEXTURE_CUBE_MAP);
      this.renderer.state.unbindTexture();
      timed('environment mip levels');
    }
    if (env.mean) {
      this.materials.mean.uniforms.envMap.value = env.target.texture;
      this.screen.draw(this.renderer, this.materials.mean, env.mean, null);
      timed('environment mean');
    }
  }

  // ------------------------------------------------------------------------------------------
  // Per jewel: colour, image-based, mask and blur passes
  // ------------------------------------------------------------------------------------------
  setupInstance(inst) {
    const g = inst.jewel.graph;
    const resources = new Map(g.resources.map((r) => [r.id, r]));
    for (const p of g.passes) {
      if (p.kind === 'environment_cubemap' || p.kind === 'composite') continue;
      const unit = unitOf(p.id);
      const label = this.instances.length > 1 ? `${inst.key}: ${p.id}` : p.id;
      const step = { pass: p, kind: p.kind, unit, label, output: p.output, inputs: p.inputs, resource: resources.get(p.output) };
      if (p.kind === 'colour' || p.kind === 'image_based') {
        const u = { id: unit, pass: p, objects: [], parts: [], corners: inst.jewel.cornersOf(p.draws) };
        this.buildUnit(inst, u, p);
        inst.units.set(unit, u);
        step.unitRef = u;
      } else if (p.kind === 'blur') {
        step.radius = Number(p.params.radius_px) || 0;
      } else if (p.kind === 'mask') {
        step.threshold = Number(p.params.threshold) || 0;
      }
      inst.steps.push(step);
    }
  }

  /**
   * A stone's material: light traced inside its facet planes (./gems.js), or, where the export
   * gives no planes (a designer's concave stone) or `options.stones` asks, the single refraction
   * of ./stones.js (`simple`), or three.js's own transmission (`threejs`), said in the log.
   */
  stoneMaterial(jewel, mesh, pass, backgrounds, uneven, single = false) {
    const dispersive = pass.shader === 'jm_colour_refractive_dispersive' && this.options.dispersion !== false;
    const mode = this.options.stones || 'traced';
    if (mode === 'threejs') return threeTransmission(mesh.material);
    const extras = mesh.material.userData?.jewel_mirror;
    if (extras?.kind === 'gem') { // a catalogue stone must say its optics
      const where = `materials[${mesh.material.name}].extras.jewel_mirror`;
      if (!(Number(extras.ior) >= 1)) throw new MirrorInputError(jewel.file, `${where}.ior`, extras.ior, 'the stone\'s n_D (>= 1)');
      if (extras.iors != null && !(Array.isArray(extras.iors) && extras.iors.length === 3 && extras.iors.every((x) => Number(x) >= 1))) {
        throw new MirrorInputError(jewel.file, `${where}.iors`, extras.iors, 'three refractive indices (R, G, B), each >= 1');
      }
    }
    if (mode === 'traced') {
      const { planes, why } = uneven ? { planes: null, why: 'scaled unevenly' } : jewel.planesOf(mesh);
      const made = planes ? createGemMaterial(mesh.material, planes, {
        // a studio render is a still: every stone at 32 bounces, no level of detail, unless asked
        dispersive, backgrounds, bounceLimit: this.options.bounces ?? (this.options.studio ? 32 : 8), flagNonFinite: this.options.flagNonFinite,
        lod: this.options.gemLod ?? !this.options.studio,
        lodMinBounces: this.options.gemLodMinBounces,
        // asked for (gemProbe), a stone drawn once sees the parts behind it from its own centre
        // (copies of a stone, drawn at once, look them up on the picture); gemProbeSteps: where
        // its rays meet them, marched in the probe's distances; not by default: it gains on the
        // brooch it was made on and the held-out halo pendant, and loses on the held-out stud
        // earrings (bench_gems.py)
        probe: single && this.options.gemProbe === true,
        probeSteps: this.options.gemProbeSteps ?? 0,
      }) : { material: null, reason: why };
      if (made.material) return made;
      const simple = createStoneMaterial(mesh.material, { dispersive, backgrounds });
      simple.note = [`${mesh.material.name} (${mesh.name}): ${made.reason}: one refraction, no internal bounces`, simple.note].filter(Boolean).join('; ');
      return simple;
    }
    return createStoneMaterial(mesh.material, { dispersive, backgrounds });
  }

  buildUnit(inst, unit, pass) {
    const jewel = inst.jewel;
    const groups = new Map();
    for (const part of jewel.meshesOf(pass.draws)) {
      const key = `${part.mesh.geometry.uuid}|${part.mesh.material.uuid}|${jewel.shading.get(part.id)}`;
      if (!groups.has(key)) groups.set(key, { mesh: part.mesh, shading: jewel.shading.get(part.id), matrices: [] });
      groups.get(key).matrices.push(part.matrix);
    }
    const backgrounds = pass.inputs.filter((i) => i.role === 'background');
    for (const { mesh, shading, matrices } of groups.values()) {
      let made;
      if (pass.kind === 'image_based') {
        const input = (role) => jewel.textures.get(pass.inputs.find((i) => i.role === role)?.resource) ?? null;
        made = imageBasedMaterial(pass.params, input('views'), { captures: input('captures'), depth: input('capture_depth') });
      } else if (shading === 'refractive') {
        made = this.stoneMaterial(jewel, mesh, pass, backgrounds.length, matrices.some(unevenScale), matrices.length === 1);
      } else if (shading === 'reflective') {
        made = reflectiveMaterial(mesh.material);
      } else {
        made = opaqueMaterial(mesh.material);
      }
      if (made.note && !this.notes.includes(made.note)) this.notes.push(made.note);
      if (matrices.some(unevenScale)) {
        made.material.defines.NONUNIFORM_SCALE = '';
        made.material.needsUpdate = true;
      }
      let obj;
      if (matrices.length > 1) { // one draw for every copy of a stone (instancing)
        obj = new THREE.InstancedMesh(mesh.geometry, made.material, matrices.length);
        matrices.forEach((m, k) => obj.setMatrixAt(k, m));
        obj.instanceMatrix.needsUpdate = true;
      } else {
        obj = new THREE.Mesh(mesh.geometry, made.material);
        obj.matrix.copy(matrices[0]);
      }
      obj.matrixAutoUpdate = false;
      obj.frustumCulled = false;
      obj.visible = false;
      inst.group.add(obj);
      unit.objects.push(obj);
      unit.parts.push(made);
      if (made.probe) {
        const cube = () => new THREE.WebGLCubeRenderTarget(PROBE_SIZE, { type: THREE.HalfFloatType, generateMipmaps: false });
        const target = cube();
        // marched (gemProbeSteps), how far each texel's surface lies from the stone's centre and,
        // for a metal, its normal: a ray leaving the stone elsewhere finds where it meets them
        // and what a metal there mirrors (./gems.js)
        const distance = made.probeSteps > 0 ? cube() : null;
        if (distance) { // read texel by texel: a filtered distance at a part's outline is no surface's
          distance.texture.minFilter = THREE.NearestFilter;
          distance.texture.magFilter = THREE.NearestFilter;
        }
        const tint = made.material.uniforms.tint.value; // sqrt(base colour): squared, the base colour
        (unit.probes ||= []).push({
          obj, made, target, camera: new THREE.CubeCamera(1e-5, 100, target),
          distance, distanceCamera: distance && new THREE.CubeCamera(1e-5, 100, distance), colour: tint.clone().multiply(tint),
        });
      }
    }
    unit.draws = [...groups.values()].reduce((n, gr) => n + gr.matrices.length, 0);
    unit.calls = groups.size;
  }

  // ------------------------------------------------------------------------------------------
  // The composition
  // ------------------------------------------------------------------------------------------
  setupComposite() {
    const layers = [];
    const shadows = [];
    for (const inst of this.instances) {
      const comp = inst.jewel.graph.passes.find((p) => p.kind === 'composite');
      const mine = (comp.params.layers || []).map((l) => ({
        inst, unit: unitOf(l.colour), colour: l.colour, mask: l.mask || null,
        zscope: l.depth_group != null ? `${inst.key}: depth group ${l.depth_group}` : (l.depth ? `${inst.key}: ${l.depth}` : null),
      }));
      // a layer between two members of a depth group is ordered per pixel with them
      for (const scope of new Set(mine.map((l) => l.zscope).filter(Boolean))) {
        const idx = mine.map((l, k) => (l.zscope === scope ? k : -1)).filter((k) => k >= 0);
        for (let k = idx[0]; k <= idx[idx.length - 1]; k++) mine[k].zscope = scope;
      }
      mine.forEach((l) => { l.zkey = `${inst.key}/${l.unit}`; });
      layers.push(...mine);
      for (const s of comp.params.shadows || []) {
        shadows.push({ inst, unit: unitOf(s.mask), mask: s.mask, strength: Number(s.strength), scale: Number(s.scale), offset: (s.offset || [0, 0]).map(Number) });
      }
    }
    if (this.instances.length > 1 && layers.length > 1) { // several jewels: all by depth
      for (const l of layers) {
        if (l.zscope === null) l.zkey = l.inst.key;
        l.zscope = 'jewels';
      }
    }
    if (this.options.studio) { // the jewel alone: each part by its own coverage, no mirror shadows
      for (const l of layers) l.mask = null;
      shadows.length = 0;
    }
    this.layers = layers;
    this.shadows = shadows;
    for (const l of layers) {
      const u = l.inst.units.get(l.unit);
      if (u && l.zscope) u.depthRead = true;
    }
  }

  async setupExtra(extra) {
    const track = this.anchors.get(extra.anchor) || this.anchors.values().next().value;
    const e = { ...extra, track };
    if (extra.kind === 'texture_overlay') {
      if (extra.texture) e.texture = await loadImageTexture(extra.texture, extra.textureLabel || extra.texture, this.options.fetchBytes, 'overlay');
      else e.texture = latticeTexture();
    }
    (this.extras ||= []).push(e);
  }

  // ------------------------------------------------------------------------------------------
  // Targets
  // ------------------------------------------------------------------------------------------
  setSize(width, height) {
    if (this.size && this.size[0] === width && this.size[1] === height) return;
    this.disposeTargets();
    this.size = [width, height];
    const W = width;
    const H = height;
    const colour = () => {
      const t = new THREE.WebGLRenderTarget(W, H, { type: THREE.HalfFloatType, depthBuffer: true });
      t.depthTexture = new THREE.DepthTexture(W, H, THREE.FloatType);
      return t;
    };
    const mask = () => new THREE.WebGLRenderTarget(W, H, { format: THREE.RedFormat, type: THREE.UnsignedByteType, depthBuffer: false });
    this.targets = new Map();
    for (const inst of this.instances) {
      for (const s of inst.steps) {
        const key = `${inst.key}|${s.output}`;
        if (s.kind === 'colour' || s.kind === 'image_based') {
          this.targets.set(key, colour());
          if (s.resource?.history) this.targets.set(`${key}|previous`, colour());
        } else {
          this.targets.set(key, mask());
          if (s.kind === 'blur') this.targets.set(`${key}|half`, mask());
        }
      }
    }
    // the picture: sRGB (SRGB8_ALPHA8), blended in linear light by the GPU, read back as it is
    this.picture = new THREE.WebGLRenderTarget(W, H, { type: THREE.UnsignedByteType, depthBuffer: false });
    this.picture.texture.colorSpace = THREE.SRGBColorSpace;
    this.videoRead = null;
    this.multisample = this.options.msaa > 0 ? new Multisample(this.renderer, W, H, this.options.msaa) : null;
    this.accumulators = [];
    const K = scaleK(mirroredK(this.cameraDoc), W / this.videoSize[0], H / this.videoSize[1]);
    this.K = K;
    this.camera.projectionMatrix.set(...projectionFromK(K, W, H, this.near, this.far));
    this.camera.projectionMatrixInverse.copy(this.camera.projectionMatrix).invert();
    this.renderer.setSize(W, H, false);
  }

  accumulator(k) {
    while (this.accumulators.length <= k) {
      this.accumulators.push(new THREE.WebGLRenderTarget(this.size[0], this.size[1], {
        type: this.floatBlend ? THREE.FloatType : THREE.HalfFloatType, depthBuffer: false,
        minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter,
      }));
    }
    return this.accumulators[k];
  }

  /** Wait for the GPU to finish what it was given: one pixel of a target of its own read back
   * (gl.finish() does not wait in Chromium). */
  waitForGpu() {
    const r = this.renderer;
    this.sync ||= new THREE.WebGLRenderTarget(1, 1, { depthBuffer: false });
    r.setRenderTarget(this.sync); // drawn now: what it waits for comes after everything else
    r.clear(true, false, false);
    r.setRenderTarget(null); // (three.js binds the current target again after reading: not a cube's face)
    r.readRenderTargetPixels(this.sync, 0, 0, 1, 1, this.syncPixel ||= new Uint8Array(4));
  }

  /** Every material made for a unit of every jewel ({material, note, ...}). */
  parts() {
    return (this.instances || []).flatMap((i) => [...i.units.values()].flatMap((u) => u.parts));
  }

  /** The traced stones at a frame budget's level ({bounces, dispersion}, ./budget.js). */
  setGemQuality(level) {
    for (const p of this.parts()) p.setQuality?.(level);
  }

  /**
   * Every program the budget's levels switch the stones between compiled now (a dispersive
   * stone's with and without dispersion), so that no frame of the play pays for a compile.
   */
  compileGemQualities(levels) {
    if (!this.parts().some((p) => p.setQuality)) return;
    for (const level of [...levels].reverse()) {
      this.setGemQuality(level);
      this.renderer.compile(this.scene, this.camera);
    }
  }

  /** Every GPU resource of this execution given back (a page that opens other files). */
  dispose() {
    this.disposeTargets();
    this.environment?.target?.dispose();
    this.environment?.mean?.dispose();
    this.sync?.dispose();
    for (const t of Object.values(this.environment?.textures || {})) t?.dispose?.();
    for (const inst of this.instances || []) {
      for (const u of inst.units.values()) {
        for (const o of u.objects) {
          o.geometry?.dispose();
          o.material?.dispose();
        }
        for (const p of u.probes || []) {
          p.target.dispose();
          p.distance?.dispose();
        }
      }
    }
    for (const m of [...Object.values(this.materials), ...Object.values(this.materials.faces)]) m?.dispose?.();
  }

  disposeTargets() {
    for (const t of this.targets?.values() || []) t.dispose();
    this.picture?.dispose();
    this.multisample?.dispose();
    for (const t of this.accumulators || []) t.dispose();
  }

  /**
   * The last frame's output of the pass writing resource `id` (a colour or mask target of the
   * graph) drawn on the picture instead of the composite; the first jewel that has it.
   */
  showResource(id) {
    const inst = this.instances.find((i) => this.target(i, id));
    if (!inst) {
      const ids = [...new Set([...this.targets.keys()].map((k) => k.split('|')[1]))];
      throw new MirrorInputError('pass graph', 'resources', id, `a colour or mask target: ${ids.join(', ')}`);
    }
    const t = this.target(inst, id);
    const m = (this.materials.passView ||= passViewMaterial());
    m.uniforms.source.value = t.texture;
    m.uniforms.isMask.value = t.texture.format === THREE.RedFormat ? 1 : 0;
    this.screen.draw(this.renderer, m, this.picture);
  }

  target(inst, id, frame = 'current') {
    const key = `${inst.key}|${id}`;
    if (frame === 'previous') return this.targets.get(`${key}|previous`) || this.targets.get(key);
    return this.targets.get(key);
  }

  // ------------------------------------------------------------------------------------------
  // A frame
  // ------------------------------------------------------------------------------------------
  /** After a lost WebGL context: everything on the GPU is made again on its next use. */
  contextRestored() {
    if (this.environment) this.environment.staticDone = false;
    this.multisample?.lost();
  }

  /**
   * Render video frame `index` (its texture `video`) to the canvas. Returns what ran:
   * {passes: [labels], executed, total, boxes: {instance key: [x0, y0, x1, y1] | null}, hidden}.
   */
  render(index, video) {
    const r = this.renderer;
    const [W, H] = this.size;
    const ran = [];
    const boxes = {};
    const bounds = {};
    this.frameIndex = index;
    // `options.profile`: each pass waited for and timed (stats.passMs), for finding the costly
    // ones; the waits cost time of their own
    const passMs = this.options.profile ? {} : null;
    let t = passMs ? performance.now() : 0;
    const timed = (label) => {
      if (!passMs) return;
      this.waitForGpu();
      const now = performance.now();
      passMs[label] = (passMs[label] || 0) + (now - t);
      t = now;
    };
    const sx = W / this.videoSize[0];
    const sy = H / this.videoSize[1];
    // poses
    for (const inst of this.instances) {
      const rec = inst.track.records[index] || null;
      inst.pose = inst.track.pose ?? (rec ? anchorPose(rec, inst.track.doc, inst.distance) : null);
      inst.shadowAnchor = null;
      for (let k = Math.min(index, inst.track.records.length - 1); k >= 0; k--) { // the last good anchor
        const good = inst.track.records[k];
        if (good) {
          inst.shadowAnchor = scalePixel([(this.videoSize[0] - 1) - good.anchor[0], good.anchor[1]], sx, sy);
          break;
        }
      }
      inst.visible = false;
      if (inst.pose) {
        const { position: t, rotation: R } = inst.pose;
        inst.group.matrix.set(R[0][0], R[0][1], R[0][2], t[0], R[1][0], R[1][1], R[1][2], t[1], R[2][0], R[2][1], R[2][2], t[2], 0, 0, 0, 1);
        inst.group.matrixWorld.copy(inst.group.matrix);
        for (const o of inst.group.children) o.matrixWorld.multiplyMatrices(inst.group.matrix, o.matrix);
        for (const u of inst.units.values()) {
          u.box = u.corners ? screenBox(this.K, transformCorners(u.corners, inst.pose), W, H, 2) : null;
          inst.visible ||= Boolean(u.box);
        }
      }
      boxes[inst.key] = null;
      // where the jewel's bounds project (pixel centres, unclipped): what tests compare
      bounds[inst.key] = inst.pose && inst.corners ? projectedExtent(this.K, transformCorners(inst.corners, inst.pose)) : null;
    }
    const frame = this.uploadFrame(video);
    if (frame) timed('video upload');
    // the environment
    const env = this.environment;
    if (env) {
      if (!env.staticDone) {
        this.renderEnvironment(frame, false, timed);
        env.staticDone = true;
        ran.push(env.pass || 'environment (static)');
      } else if (env.liveFaces.length && this.instances.some((i) => i.visible)) {
        this.renderEnvironment(frame, true, timed);
        ran.push(env.pass || 'environment');
      }
    }
    // per jewel, in each graph's order
    for (const inst of this.instances) {
      if (!inst.visible) continue;
      for (const s of inst.steps) {
        if (this.runStep(inst, s)) {
          ran.push(s.label);
          timed(s.label);
        }
      }
      for (const u of inst.units.values()) boxes[inst.key] = unionBox(boxes[inst.key], u.outBox || u.box);
    }
    // the composition over the mirrored video, to the screen
    const shadowBoxes = this.compose(frame);
    for (const [key, box] of Object.entries(shadowBoxes)) boxes[key] = unionBox(boxes[key], box);
    ran.push('composite');
    timed('composite');
    this.swapHistory();
    return {
      passes: ran, executed: ran.length, total: this.totalPasses, boxes, bounds, hidden: this.instances.filter((i) => !i.visible).map((i) => i.key),
      ...(passMs ? { passMs } : {}),
    };
  }

  /**
   * Start writing `target` inside `box`: what it held outside the box is cleared (the union of
   * its last box and this one), so a target is zero wherever its pass did not draw this frame.
   */
  begin(target, box, depth = false) {
    const r = this.renderer;
    const clear = unionBox(target.jmBox || null, box);
    if (clear) {
      scissor(r, target, clear);
      r.setClearColor(0x000000, 0);
      r.clear(true, depth, false);
    }
    target.jmBox = box;
    return clear;
  }

  runStep(inst, s) {
    const r = this.renderer;
    const [W, H] = this.size;
    if (s.kind === 'colour' || s.kind === 'image_based') {
      const u = s.unitRef;
      const target = this.target(inst, s.output);
      if (!u.box) { // outside the picture: nothing of it may show through a stone in front
        if (target.jmBox) this.begin(target, null, true);
        return false;
      }
      if (u.probes) this.renderProbes(inst, s, u);
      // drawn over the union of its last box and this one, both cleared
      const area = this.begin(target, u.box, true);
      const bgs = s.inputs.filter((i) => i.role === 'background').map((i) => this.target(inst, i.resource, i.frame).texture);
      const envTex = this.environment ? this.environment.target.texture : null;
      const bound = {
        env: envTex, envSize: this.environment?.target.width ?? 1, envMean: this.environment?.mean?.texture ?? null,
        backgrounds: bgs, screen: [W, H], pxPerUnit: this.K[0][0],
      };
      for (const made of u.parts) made.bind(bound);
      this.showOnly(u);
      if (this.multisample) { // multisampled, resolved into the target inside the box only
        this.multisample.draw(this.scene, this.camera, target, u.box, u.depthRead);
      } else {
        scissor(r, target, area);
        r.render(this.scene, this.camera);
      }
      u.outBox = u.box;
      return true;
    }
    const u = inst.units.get(s.unit);
    if (!u || !u.box) return false;
    if (s.kind === 'mask') {
      const m = this.materials.mask;
      const out = this.target(inst, s.output);
      m.uniforms.colour.value = this.target(inst, s.inputs[0].resource).texture;
      m.uniforms.threshold.value = s.threshold;
      this.begin(out, u.box);
      this.screen.draw(r, m, out, u.box);
      u.maskBox = u.box;
      return true;
    }
    if (s.kind === 'blur') {
      const radius = s.radius * W / inst.jewel.graph.screen[0];
      // the Gaussian is cut at the radius: one more pixel of zeros around what it reaches
      const box = growBox(u.maskBox || u.box, Math.ceil(radius) + 1, W, H);
      const m = this.materials.blur;
      const half = this.target(inst, `${s.output}|half`);
      const out = this.target(inst, s.output);
      m.uniforms.radius.value = radius;
      m.uniforms.size.value.set(W, H);
      m.uniforms.source.value = this.target(inst, s.inputs[0].resource).texture;
      m.uniforms.direction.value.set(1, 0);
      this.begin(half, box);
      this.screen.draw(r, m, half, box);
      m.uniforms.source.value = half.texture;
      m.uniforms.direction.value.set(0, 1);
      this.begin(out, box);
      this.screen.draw(r, m, out, box);
      u.blurBox = box;
      u.outBox = box;
      return true;
    }
    return false;
  }

  showOnly(...units) {
    for (const inst of this.instances) for (const u of inst.units.values()) for (const o of u.objects) o.visible = units.includes(u);
  }

  /**
   * What a stone drawn once sees behind it: the parts of its pass's background inputs (their
   * colour passes' units, shaded as in those passes) rendered from the stone's centre into a
   * cube map, coverage in alpha, every frame; the stone looks it up where its rays leave.
   */
  renderProbes(inst, step, unit) {
    // the background inputs' units, found once (every step is known by the first frame)
    const units = (unit.probeUnits ||= step.inputs.filter((i) => i.role === 'background')
      .map((i) => inst.steps.find((x) => x.output === i.resource)?.unitRef).filter(Boolean));
    const r = this.renderer;
    const auto = r.autoClear;
    r.autoClear = true;
    r.setClearColor(0x000000, 0);
    this.showOnly(...units);
    const metals = units.flatMap((u) => u.parts).filter((m) => m.occlude);
    for (const p of unit.probes) {
      p.obj.updateWorldMatrix(true, false);
      p.camera.position.setFromMatrixPosition(p.obj.matrixWorld);
      p.camera.updateMatrixWorld(true);
      const radius = p.made.material.uniforms.stoneRadius.value * p.obj.matrixWorld.getMaxScaleOnAxis();
      for (const m of metals) {
        m.occlude(p.camera.position, radius, p.colour);
        m.probeReflectance(Boolean(p.distance));
      }
      p.camera.update(r, this.scene);
      if (p.distance) { // the parts' distances from the centre (and the metals' normals)
        p.distanceCamera.position.copy(p.camera.position);
        p.distanceCamera.updateMatrixWorld(true);
        const plain = (this.materials.probeDistance ||= probeDistanceMaterial());
        const mirror = (this.materials.probeDistanceReflective ||= probeDistanceMaterial(true));
        const kept = [];
        for (const u of units) {
          u.objects.forEach((o, i) => {
            kept.push([o, o.material]);
            o.material = u.parts[i].occlude ? mirror : plain;
          });
        }
        p.distanceCamera.update(r, this.scene);
        for (const [o, m] of kept) o.material = m;
      }
      p.made.bindProbe(p.target.texture, p.distance?.texture ?? null, p.camera.position, p.distance ? reach(units, p.camera.position) : 0);
    }
    for (const m of metals) {
      m.occlude(null);
      m.probeReflectance(false);
    }
    r.autoClear = auto;
  }

  /** The composite pass: video, shadows, layers; returns the shadows' boxes per jewel. */
  compose(frame) {
    const r = this.renderer;
    const [W, H] = this.size;
    // 1. the mirrored video (and the cloth passes on their regions) into the picture: an sRGB
    //    target, so that every later layer blends with it in linear light, as the preview does
    const bg = this.materials.background;
    const bu = bg.uniforms;
    bindStudio(bg, this.options.studio);
    if (this.options.studio) { // the environment behind the jewel
      const Ki = new THREE.Matrix3().set(...this.K.flat()).invert();
      bu.Kinv.value.copy(Ki);
      bu.size.value.set(W, H);
      this.screen.draw(r, bg, this.picture, null);
    } else {
      this.copyVideo(frame);
    }
    bindVideo(bu, frame, this.videoSize);
    bu.size.value.set(W, H);
    bu.recolour.value = 0;
    bu.overlay.value = 0;
    let clothBox = null;
    for (const e of this.extras || []) clothBox = unionBox(clothBox, this.bindExtra(e));
    if (clothBox) this.screen.draw(r, bg, this.picture, clothBox);
    // 2. shadows: blurred masks scaled about each jewel's anchor and moved, darkening the video
    const boxes = {};
    const sh = this.materials.shadow;
    for (const s of this.shadows) {
      const u = s.inst.units.get(s.unit);
      if (!s.inst.visible || !u?.box || !s.inst.shadowAnchor) continue;
      const a = s.inst.shadowAnchor;
      const ac = [a[0] + 0.5 - W / 2, H / 2 - (a[1] + 0.5)];
      const t = [(1 - s.scale) * ac[0] + s.offset[0] * W, (1 - s.scale) * ac[1] + s.offset[1] * H];
      sh.uniforms.mask.value = this.target(s.inst, s.mask).texture;
      sh.uniforms.size.value.set(W, H);
      sh.uniforms.translate.value.set(t[0], t[1]);
      sh.uniforms.scale.value = s.scale;
      sh.uniforms.strength.value = s.strength;
      // the mask's box moved the same way (picture pixels, y down)
      const src = u.blurBox || u.box;
      const move = ([x, y]) => [a[0] + s.scale * (x - a[0]) + s.offset[0] * W, a[1] + s.scale * (y - a[1]) - s.offset[1] * H];
      const p0 = move([src[0], src[1]]);
      const p1 = move([src[2], src[3]]);
      const box = clipBox([Math.floor(Math.min(p0[0], p1[0])) - 1, Math.floor(Math.min(p0[1], p1[1])) - 1,
        Math.ceil(Math.max(p0[0], p1[0])) + 1, Math.ceil(Math.max(p0[1], p1[1])) + 1], W, H);
      if (!box) continue;
      this.screen.draw(r, sh, this.picture, box);
      boxes[s.inst.key] = unionBox(boxes[s.inst.key], box);
    }
    // 3. layers back to front; a z-scope's layers per pixel by depth against other z-keys
    let scope = null;
    let keys = new Map();
    let runBox = null;
    for (let k = 0; k < this.layers.length; k++) {
      const l = this.layers[k];
      const u = l.inst.units.get(l.unit);
      if (l.zscope !== scope) {
        scope = l.zscope;
        keys = new Map();
        runBox = null;
        if (scope) { // the run's accumulators, cleared where its layers lie
          for (let j = k; j < this.layers.length && this.layers[j].zscope === scope; j++) {
            const lj = this.layers[j];
            const uj = lj.inst.units.get(lj.unit);
            if (lj.inst.visible && uj?.box) runBox = unionBox(runBox, uj.outBox || uj.box);
          }
        }
      }
      if (!l.inst.visible || !u?.box) continue;
      const colour = this.target(l.inst, l.colour);
      const mask = l.mask ? this.target(l.inst, l.mask) : null;
      const box = (mask ? u.blurBox || u.maskBox : null) || u.box;
      const others = scope ? [...keys.entries()].filter(([key]) => key !== l.zkey).map(([, acc]) => acc) : [];
      const m = this.layerMaterial(others.length);
      m.uniforms.colour.value = colour.texture;
      m.uniforms.mask.value = mask ? mask.texture : BLANK;
      m.uniforms.useMask.value = mask ? 1 : 0;
      m.uniforms.depth.value = colour.depthTexture;
      m.uniforms.clipRange.value.set(this.near, this.far);
      others.forEach((acc, i) => { m.uniforms.accumulators.value[i] = acc.texture; });
      this.screen.draw(r, m, this.picture, box);
      if (scope) {
        if (!keys.has(l.zkey)) {
          const acc = this.accumulator(keys.size);
          scissor(r, acc, runBox);
          r.setClearColor(0x000000, 6e4);
          r.clear(true, false, false);
          keys.set(l.zkey, acc);
        }
        const am = this.materials.accumulate;
        am.uniforms.colour.value = colour.texture;
        am.uniforms.mask.value = mask ? mask.texture : BLANK;
        am.uniforms.useMask.value = mask ? 1 : 0;
        am.uniforms.depth.value = colour.depthTexture;
        am.uniforms.clipRange.value.set(this.near, this.far);
        this.screen.draw(r, am, keys.get(l.zkey), box);
      }
    }
    r.setClearColor(0x000000, 0);
    // 4. the picture on the canvas, when the page shows it
    if (this.options.display !== false) {
      const out = this.materials.output;
      out.uniforms.picture.value = this.picture.texture;
      this.screen.draw(r, out, null, null);
    }
    return boxes;
  }

  /**
   * This frame's video where the passes read it ({texture, mirrored, encoded, inPicture}). A
   * frame server's frame in the picture's own layout (mirrored, the bottom row first) and size
   * is uploaded straight into the picture, whose texture is then the video the passes read
   * until the composition draws over it: no copy of a whole frame on the GPU (on a CPU's WebGL
   * the costliest step of a frame). Any other frame (a browser-played video, another size, a
   * cloth pass that reads the video while drawing into the picture) is uploaded as its own
   * texture and copied or drawn into the picture by the composition.
   */
  uploadFrame(video) {
    if (!video) return null;
    const r = this.renderer;
    const mirrored = video.userData?.mirrored ? 1 : 0;
    const inPicture = Boolean(mirrored && this.isPictureSized(video) && !this.options.studio && !this.extras?.length);
    if (!inPicture) {
      r.initTexture(video); // uploads the new frame
      return { texture: video, mirrored, encoded: video.isVideoTexture ? 1 : 0, inPicture };
    }
    const gl = r.getContext();
    r.initRenderTarget(this.picture);
    r.state.bindTexture(gl.TEXTURE_2D, r.properties.get(this.picture.texture).__webglTexture);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_PREMULTIPLY_ALPHA_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 4);
    gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, this.size[0], this.size[1], gl.RGBA, gl.UNSIGNED_BYTE, video.image.data);
    r.state.unbindTexture();
    return { texture: this.picture.texture, mirrored, encoded: 0, inPicture };
  }

  /** Whether `video` holds its bytes (a frame server's frame) at the picture's and the video's size. */
  isPictureSized(video) {
    const [W, H] = this.size;
    return Boolean(video.isDataTexture && video.image.width === W && video.image.height === H
      && W === this.videoSize[0] && H === this.videoSize[1]);
  }

  /**
   * The mirrored video into the picture (unless it is there already): a frame server's frame of
   * the picture's size copied (flipped about both axes when stored top row first and unmirrored),
   * any other drawn by the shader.
   */
  copyVideo(frame) {
    if (!frame || frame.inPicture) return;
    const r = this.renderer;
    const gl = r.getContext();
    const [W, H] = this.size;
    const [Wv, Hv] = this.videoSize;
    const video = frame.texture;
    if (!this.isPictureSized(video)) {
      const bg = this.materials.background;
      bindVideo(bg.uniforms, frame, this.videoSize);
      bg.uniforms.size.value.set(W, H);
      bg.uniforms.recolour.value = 0;
      bg.uniforms.overlay.value = 0;
      bindStudio(bg, null);
      this.screen.draw(r, bg, this.picture, null);
      return;
    }
    const tex = r.properties.get(video).__webglTexture;
    if (!this.videoRead || this.videoRead.tex !== tex || !gl.isFramebuffer(this.videoRead.fbo)) {
      const fbo = gl.createFramebuffer();
      r.state.bindFramebuffer(gl.FRAMEBUFFER, fbo);
      gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, tex, 0);
      r.state.bindFramebuffer(gl.FRAMEBUFFER, null);
      this.videoRead = { tex, fbo };
    }
    r.initRenderTarget(this.picture);
    r.state.bindFramebuffer(gl.READ_FRAMEBUFFER, this.videoRead.fbo);
    r.state.bindFramebuffer(gl.DRAW_FRAMEBUFFER, r.properties.get(this.picture).__webglFramebuffer);
    r.state.disable(gl.SCISSOR_TEST);
    const [x0, y0, x1, y1] = frame.mirrored ? [0, 0, W, H] : [W, H, 0, 0];
    gl.blitFramebuffer(0, 0, Wv, Hv, x0, y0, x1, y1, gl.COLOR_BUFFER_BIT, gl.NEAREST);
    r.state.bindFramebuffer(gl.READ_FRAMEBUFFER, null);
    r.state.bindFramebuffer(gl.DRAW_FRAMEBUFFER, null);
    r.setRenderTarget(null);
  }

  layerMaterial(others) {
    if (!this.materials.layers.has(others)) this.materials.layers.set(others, layerMaterial(others));
    return this.materials.layers.get(others);
  }

  /** Set the uniforms of a cloth pass for this frame; returns its pixel box, or null. */
  bindExtra(e) {
    const bu = this.materials.background.uniforms;
    const rec = e.track.records[this.frameIndex ?? 0];
    const Hm = rec?.homography;
    if (!Hm) return null;
    const [x0, y0, x1, y1] = e.track.doc.region;
    const [Wv, Hv] = this.videoSize;
    const [W, H] = this.size;
    // mirrored video pixel -> stored pixel -> first frame: H^-1 M
    const Hf = new THREE.Matrix3().set(...Hm.flat());
    const M = new THREE.Matrix3().set(-1, 0, Wv - 1, 0, 1, 0, 0, 0, 1);
    const prefix = e.kind === 'cloth_recolour' ? 'recolour' : 'overlay';
    bu[`${prefix}ToRegion`].value.copy(Hf.clone().invert().multiply(M));
    bu[`${prefix}Region`].value.set(x0, y0, x1, y1);
    if (e.kind === 'cloth_recolour') {
      bu.recolour.value = 1;
      bu.hueShift.value = Number(e.hue_shift ?? 0.25);
      bu.saturation.value = Number(e.saturation ?? 1.2);
    } else {
      bu.overlay.value = 1;
      bu.overlayOpacity.value = Number(e.opacity ?? 0.8);
      bu.overlayTexture.value = e.texture;
      const img = e.texture.image;
      bu.overlaySize.value.set(img.width, img.height);
    }
    // the region's corners this frame, in the picture's pixels
    const corners = [[x0, y0], [x1, y0], [x1, y1], [x0, y1]].map(([x, y]) => {
      const q = new THREE.Vector3(x, y, 1).applyMatrix3(Hf);
      return [(Wv - 1) - q.x / q.z, q.y / q.z];
    });
    if (corners.some(([x, y]) => !Number.isFinite(x) || !Number.isFinite(y))) return [0, 0, W, H];
    const xs = corners.map((c) => (c[0] + 0.5) * W / Wv - 0.5);
    const ys = corners.map((c) => (c[1] + 0.5) * H / Hv - 0.5);
    return clipBox([Math.floor(Math.min(...xs)) - 2, Math.floor(Math.min(...ys)) - 2, Math.ceil(Math.max(...xs)) + 3, Math.ceil(Math.max(...ys)) + 3], W, H);
  }

  swapHistory() {
    for (const inst of this.instances) {
      for (const s of inst.steps) {
        if (!s.resource?.history) continue;
        const key = `${inst.key}|${s.output}`;
        const cur = this.targets.get(key);
        this.targets.set(key, this.targets.get(`${key}|previous`));
        this.targets.set(`${key}|previous`, cur);
      }
    }
  }

  /** What the graphs hold and what this runtime made of them, one line each. */
  describe() {
    const lines = [];
    const env = this.environment;
    if (env) {
      lines.push(`environment: cube map ${env.target.width} px, faces ${env.faces.join(' ')}; live ${env.liveFaces.map((f) => `${f} ${env.live[f]}`).join(', ') || 'none (built once)'}`);
    } else {
      lines.push('environment: none (nothing reflects or refracts)');
    }
    for (const inst of this.instances) {
      lines.push(`${inst.key} on anchor ${inst.anchor}: ${inst.steps.length + 2} passes (${inst.jewel.graph.passes.length} in its graph), depth ${inst.distance.toFixed(4)} m`);
      for (const u of inst.units.values()) {
        lines.push(`  ${u.pass.id}: ${u.draws} part${u.draws === 1 ? '' : 's'} in ${u.calls} draw call${u.calls === 1 ? '' : 's'}`);
      }
      for (const e of inst.jewel.graph.log || []) {
        lines.push(`  graph: ${e.rule}: ${(e.subjects || []).slice(0, 6).join(', ')}${(e.subjects || []).length > 6 ? ', ...' : ''}${e.subjects?.length ? ': ' : ''}${e.detail}`);
      }
    }
    const scopes = [...new Set(this.layers.map((l) => l.zscope).filter(Boolean))];
    lines.push(`composite: ${this.shadows.length} shadow layer(s), ${this.layers.length} layer(s) back to front${scopes.length ? `; per pixel by depth: ${scopes.join(', ')}` : ''}`);
    for (const e of this.extras || []) lines.push(`extra pass ${e.kind} on anchor ${e.track.name}`);
    return [...lines, ...this.notes];
  }
}

/**
 * The multisampled colour passes: one multisampled frame buffer (colour RGBA16F and depth
 * 32F renderbuffers) shared by every colour pass, drawn by three.js through a proxy target and
 * resolved into the pass's own target inside the pass's pixel box only (three.js resolves a
 * whole multisampled target, which on a CPU renderer costs as much as the picture's size).
 */
class Multisample {
  constructor(renderer, width, height, samples) {
    Object.assign(this, { renderer, width, height, samples });
    this.proxy = new THREE.WebGLRenderTarget(width, height, { type: THREE.HalfFloatType, depthBuffer: false, generateMipmaps: false });
    this.fbo = null;
  }

  ensure() {
    const gl = this.renderer.getContext();
    if (this.fbo && gl.isFramebuffer(this.fbo)) return;
    const samples = Math.min(this.samples, gl.getParameter(gl.MAX_SAMPLES));
    const make = (format) => {
      const rb = gl.createRenderbuffer();
      gl.bindRenderbuffer(gl.RENDERBUFFER, rb);
      gl.renderbufferStorageMultisample(gl.RENDERBUFFER, samples, format, this.width, this.height);
      return rb;
    };
    this.colour = make(gl.RGBA16F);
    this.depth = make(gl.DEPTH_COMPONENT32F);
    this.fbo = gl.createFramebuffer();
    this.renderer.state.bindFramebuffer(gl.FRAMEBUFFER, this.fbo);
    gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.RENDERBUFFER, this.colour);
    gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, this.depth);
    this.renderer.state.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.bindRenderbuffer(gl.RENDERBUFFER, null);
    this.renderer.initRenderTarget(this.proxy);
    this.renderer.properties.get(this.proxy).__webglFramebuffer = this.fbo;
  }

  /**
   * Draw `scene` inside `box`, resolved into `target` there: its colour, and its depth when
   * something reads it (`depth`: the unit's layer is ordered per pixel by depth).
   */
  draw(scene, camera, target, box, depth) {
    this.ensure();
    const r = this.renderer;
    const gl = r.getContext();
    scissor(r, this.proxy, box);
    r.setClearColor(0x000000, 0);
    r.clear(true, true, false);
    r.render(scene, camera);
    r.initRenderTarget(target);
    const dst = r.properties.get(target).__webglFramebuffer;
    const H = this.height;
    const [x0, y0, x1, y1] = box;
    r.state.bindFramebuffer(gl.READ_FRAMEBUFFER, this.fbo);
    r.state.bindFramebuffer(gl.DRAW_FRAMEBUFFER, dst);
    r.state.disable(gl.SCISSOR_TEST);
    const mask = gl.COLOR_BUFFER_BIT | (depth ? gl.DEPTH_BUFFER_BIT : 0);
    gl.blitFramebuffer(x0, H - y1, x1, H - y0, x0, H - y1, x1, H - y0, mask, gl.NEAREST);
    r.state.bindFramebuffer(gl.READ_FRAMEBUFFER, null);
    r.state.bindFramebuffer(gl.DRAW_FRAMEBUFFER, null);
    r.setRenderTarget(null); // three.js's own state again (scissor and frame buffer)
  }

  lost() {
    this.fbo = null;
  }

  dispose() {
    const gl = this.renderer.getContext();
    if (this.fbo && gl.isFramebuffer(this.fbo)) {
      gl.deleteFramebuffer(this.fbo);
      gl.deleteRenderbuffer(this.colour);
      gl.deleteRenderbuffer(this.depth);
    }
    this.proxy.dispose();
  }
}

/**
 * three.js's own transmission (MeshPhysicalMaterial: one refraction through a fixed thickness,
 * the environment as its envMap), the peer the gem benchmark measures.
 */
function threeTransmission(gltfMaterial) {
  const m = gltfMaterial.clone();
  m.transmission = 1;
  m.side = THREE.FrontSide;
  return {
    material: m,
    note: null,
    bind({ env }) {
      if (m.envMap !== env) {
        m.envMap = env;
        m.needsUpdate = true;
      }
    },
  };
}

/** True when a matrix scales its axes differently (normals then need the inverse transpose). */
function unevenScale(m) {
  const e = m.elements;
  const n = [0, 4, 8].map((k) => Math.hypot(e[k], e[k + 1], e[k + 2]));
  return Math.max(...n) - Math.min(...n) > 1e-5 * Math.max(...n);
}

/** The overlay's default texture: a red lattice (as the preview's). */
function latticeTexture() {
  const s = 64;
  const data = new Uint8Array(s * s * 4);
  for (let y = 0; y < s; y++) {
    for (let x = 0; x < s; x++) {
      const on = (Math.floor(x / 8) + Math.floor(y / 8)) % 2 === 0;
      data.set(on ? [200, 40, 40, 255] : [0, 0, 0, 0], 4 * (y * s + x));
    }
  }
  const t = new THREE.DataTexture(data, s, s, THREE.RGBAFormat);
  t.colorSpace = THREE.SRGBColorSpace;
  t.magFilter = THREE.LinearFilter;
  t.minFilter = THREE.LinearFilter;
  t.needsUpdate = true;
  return t;
}

export { SHARED };

/** A shader's video uniforms (video, videoEncoded, videoMirrored, videoSize) for this frame. */
function bindVideo(u, frame, videoSize) {
  u.video.value = frame?.texture ?? null;
  u.videoEncoded.value = frame?.encoded ?? 0;
  u.videoMirrored.value = frame?.mirrored ?? 0;
  u.videoSize.value.set(videoSize[0], videoSize[1]);
}
