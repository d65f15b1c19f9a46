// SPDX-License-Identifier: GPL-3.0-or-later
// An image-based jewel drawn as the paper's GPU method does (section 2.2): its visual hull, each
// vertex projected through the two capture cameras just below and above the view angle into
// their captures (projective texture lookups, perspective-correct per pixel), the two samples
// blended nearest, linear or Bezier; the captures' silhouettes (the tiles' alpha) blended alike
// are the coverage. docs/passgraph.md (`image_based`) and docs/mirror.md say what it computes.
//
// The per-pixel fallback to the naive blend: a second pair of lookups, the same two captures at
// the pixel where the rig's camera at the view angle itself sees the point (for a view from the
// rig, the naive two-image blend of the Python reference), and the two pairs weighted by how
// well each pair's two samples agree (photo-consistency over five taps, the reference's
// exp(-(e - min e) / 20) on the mean |dR| + |dG| + |dB|): where the hull's lookups disagree
// more than the raw captures do, the raw blend wins.
import * as THREE from 'three';
import { COLOUR } from './glsl.js';

/** Rec. 709 luma weights and the photo-consistency scale of turntable/blending.py (grey levels). */
export const SELECT_SIGMA = 20.0;

/**
 * The turntable angle (degrees) at which the rig's camera centre has azimuth 0 in the jewel's
 * frame (Blender's axes: atan2(-x, -y)); 0 for a rig without offset. The view angle of a camera
 * at azimuth phi is phi minus it.
 */
export function rigAzimuth(rig) {
  const R = rig.slice(0, 3).map((row) => row.slice(0, 3));
  const t = rig.slice(0, 3).map((row) => row[3]);
  // the camera centre: -R^T t
  const C = [0, 1, 2].map((j) => -(R[0][j] * t[0] + R[1][j] * t[1] + R[2][j] * t[2]));
  return (Math.atan2(-C[0], -C[1]) * 180) / Math.PI;
}

/** A texture read as its stored bytes (no colour conversion, no mip levels). */
function rawTexture(texture, filter) {
  texture.colorSpace = THREE.NoColorSpace;
  texture.generateMipmaps = false;
  texture.minFilter = filter;
  texture.magFilter = filter;
  texture.needsUpdate = true;
}

/** The jm_image_based shader material of either kind (`N`: its capture angles). */
export function imageBasedShader(vertex, fragment, uniforms, N) {
  return new THREE.ShaderMaterial({
    name: 'jm_image_based',
    glslVersion: THREE.GLSL3,
    vertexShader: vertex,
    fragmentShader: fragment,
    uniforms,
    defines: { N_ANGLES: N },
    side: THREE.DoubleSide,
    transparent: false,
  });
}

/**
 * The jm_image_based material with projective lookups: `params` the pass's (capture_angles,
 * blend, steepness, camera {intrinsics, image_size, rig}, capture_layout {crop, tile, cols,
 * rows, depth_range, depth_tolerance}), `captures` the captures' strip texture. Options: `depth`
 * the hull's depth in the same tiles (the occlusion test: a point the hull hides from one
 * capture takes the other's sample for both, as the reference's warp does), `fallback` (the
 * per-pixel fallback to the raw blend; default true).
 */
export function projectiveImageBasedMaterial(params, captures, { depth = null, fallback = true } = {}) {
  const angles = params.capture_angles.map(Number);
  const N = angles.length;
  const cam = params.camera;
  const lay = params.capture_layout;
  const K = cam.intrinsics;
  const rig = new THREE.Matrix4().set(...cam.rig.flat().map(Number)); // row-major in, GL's columns out
  // raw 8-bit values: the blend is taken on them, as the reference blends the files' values
  if (captures) rawTexture(captures, THREE.LinearFilter);
  const occlusion = !!(depth && Array.isArray(lay.depth_range)) && params.occlusion !== false;
  if (occlusion) rawTexture(depth, THREE.NearestFilter);
  const uniforms = {
    captures: { value: captures },
    angles: { value: angles },
    azimuth0: { value: rigAzimuth(cam.rig) },
    intrinsics: { value: new THREE.Vector4(K[0][0], K[1][1], K[0][2], K[1][2]) },
    skew: { value: Number(K[0][1] || 0) },
    rig: { value: rig },
    crop: { value: new THREE.Vector4(...lay.crop.map(Number)) },
    tileSize: { value: new THREE.Vector2(...lay.tile.map(Number)) },
    grid: { value: new THREE.Vector2(Number(lay.cols), Number(lay.rows)) },
    mode: { value: { nearest: 0, linear: 1, bezier: 2 }[params.blend] },
    steepness: { value: Number(params.steepness ?? 4) },
    fallback: { value: fallback && params.fallback !== false },
    depthMap: { value: occlusion ? depth : null },
    occlusion: { value: occlusion },
    depthRange: { value: new THREE.Vector2(...(occlusion ? lay.depth_range.map(Number) : [0, 1])) },
    tolerance: { value: Number(lay.depth_tolerance ?? 0) },
    growCentre: { value: new THREE.Vector3(...(cam.grow?.centre ?? [0, 0, 0]).map((x) => Number(x) / 1000)) },
    growScale: { value: Number(cam.grow?.scale ?? 1) },
  };
  const vertex = /* glsl */ `
uniform float angles[N_ANGLES];
uniform float azimuth0;
uniform vec4 intrinsics;  // fx, fy, cx, cy
uniform float skew;
uniform mat4 rig;         // jewel at angle 0 (Blender's axes, mm) -> OpenCV camera (mm)
uniform vec3 growCentre;  // the hull drawn scaled by growScale about it (Blender's axes, m)
uniform float growScale;
out vec3 vP0;             // homogeneous capture pixels of the point in the view below ...
out vec3 vP1;             // ... above the view angle ...
out vec3 vPv;             // ... and in the rig's camera at the view angle itself
flat out vec3 vPick;      // capture k below, k above, t
vec3 pixelsAt(float deg, vec3 xb) {
  float a = radians(deg);
  float c = cos(a), s = sin(a);
  vec4 xc = rig * vec4(c * xb.x - s * xb.y, s * xb.x + c * xb.y, xb.z, 1.0);
  return vec3(intrinsics.x * xc.x + skew * xc.y + intrinsics.z * xc.z, intrinsics.y * xc.y + intrinsics.w * xc.z, xc.z);
}
void main() {
#ifdef USE_INSTANCING
  mat4 model = modelMatrix * instanceMatrix;
#else
  mat4 model = modelMatrix;
#endif
  // a pixel is drawn where its centre is covered: the hull grown by a capture pixel or so, so
  // that the outline's pixels are (the silhouettes' alpha trims the rest)
  vec3 c0 = vec3(growCentre.x, growCentre.z, -growCentre.y);
  vec3 grown = c0 + growScale * (position - c0);
  gl_Position = projectionMatrix * (viewMatrix * (model * vec4(grown, 1.0)));
  // the camera in the object's frame (glTF axes); its azimuth in Blender's axes (x, -z)
  vec3 eye = (inverse(model) * vec4(cameraPosition, 1.0)).xyz;
  // (+1e-20: SwiftShader's atan(y, x) gives NaN for y exactly 0, the view from the front)
  float view = degrees(atan(1e-20 - eye.x, eye.z)) - azimuth0;
  view = mod(view + 180.0, 360.0) - 180.0;
  float c = clamp(view, angles[0], angles[N_ANGLES - 1]);
  float f = 0.0;
  for (int i = 1; i < N_ANGLES - 1; i++) f += c >= angles[i] ? 1.0 : 0.0;
  float kc = min(f + 1.0, float(N_ANGLES - 1));
  float af = angles[int(f)], ac = angles[int(kc)];
  float t = ac > af ? clamp((c - af) / (ac - af), 0.0, 1.0) : 0.0;
  vPick = vec3(f, kc, t);
  // the vertex in the capture frame: Blender's axes in millimetres (glTF x, y, z = x, z, -y)
  vec3 xb = 1000.0 * vec3(grown.x, -grown.z, grown.y);
  vP0 = pixelsAt(af, xb);
  vP1 = pixelsAt(ac, xb);
  vPv = pixelsAt(c, xb);
}
`;
  const fragment = /* glsl */ `
precision highp float;
in vec3 vP0;
in vec3 vP1;
in vec3 vPv;
flat in vec3 vPick;
out vec4 outColor;
uniform sampler2D captures;
uniform vec4 crop;      // x0, y0, x1, y1 of the captures in each tile (capture pixels)
uniform vec2 tileSize;  // tile's texels
uniform vec2 grid;      // cols, rows
uniform int mode;
uniform float steepness;
uniform bool fallback;
uniform sampler2D depthMap;
uniform bool occlusion;
uniform vec2 depthRange; // mm at 0 and 254/255
uniform float tolerance; // mm
${COLOUR}
// capture k's value (0..255 RGB, alpha 0..1) at capture pixel p (centres at integers)
vec2 tileCoord(float k, vec2 p) {
  vec2 s = (p - crop.xy + 0.5) / (crop.zw - crop.xy);
  s = clamp(s, 0.5 / tileSize, 1.0 - 0.5 / tileSize);
  vec2 cell = vec2(mod(k, grid.x), floor(k / grid.x));
  return (cell + s) / grid;
}
vec4 lookup(float k, vec2 p) {
  vec4 v = texture(captures, tileCoord(k, p));
  return vec4(255.0 * v.rgb, v.a);
}
// whether capture k sees the point at depth z (mm) at pixel p: not behind the hull's front there
bool seen(float k, vec2 p, float z) {
  float q = floor(255.0 * texture(depthMap, tileCoord(k, floor(p + 0.5))).r + 0.5);
  if (q > 254.5) return true;
  return z <= depthRange.x + (depthRange.y - depthRange.x) * q / 254.0 + tolerance;
}
float weight(float t, vec3 a, vec3 b) {
  if (mode == 0) return t >= 0.5 ? 1.0 : 0.0;
  if (mode == 1) return t;
  float s = clamp(steepness * abs(lum709(a - b)) / 255.0, 0.0, 1.0);
  float k = (1.0 - s) / 3.0;
  float u = 1.0 - t;
  return 3.0 * k * t * u * u + 3.0 * (1.0 - k) * t * t * u + t * t * t;
}
const vec2 TAPS[5] = vec2[5](vec2(0.0), vec2(1.5, 1.5), vec2(-1.5, 1.5), vec2(1.5, -1.5), vec2(-1.5, -1.5));
void main() {
  float kf = vPick.x, kc = vPick.y, t = vPick.z;
  vec2 p0 = vP0.xy / vP0.z, p1 = vP1.xy / vP1.z;
  vec4 a = lookup(kf, p0), b = lookup(kc, p1);
  if (occlusion && kf != kc) {
    bool s0 = seen(kf, p0, vP0.z), s1 = seen(kc, p1, vP1.z);
    if (s0 && !s1) b = a;
    if (s1 && !s0) a = b;
  }
  float w = clamp(weight(t, a.rgb, b.rgb), 0.0, 1.0);
  vec3 colour = mix(a.rgb, b.rgb, w);
  float alpha = mix(a.a, b.a, w);
  if (fallback && kf != kc && t > 0.0 && t < 1.0) {
    vec2 pv = vPv.xy / vPv.z;
    vec4 ra = lookup(kf, pv), rb = lookup(kc, pv);
    float eh = 0.0, en = 0.0;
    for (int i = 0; i < 5; i++) {
      vec3 d = lookup(kf, p0 + TAPS[i]).rgb - lookup(kc, p1 + TAPS[i]).rgb;
      eh += abs(d.r) + abs(d.g) + abs(d.b);
      d = lookup(kf, pv + TAPS[i]).rgb - lookup(kc, pv + TAPS[i]).rgb;
      en += abs(d.r) + abs(d.g) + abs(d.b);
    }
    eh /= 5.0;
    en /= 5.0;
    float m = min(eh, en);
    float wh = exp(-(eh - m) / ${SELECT_SIGMA.toFixed(1)});
    float wn = exp(-(en - m) / ${SELECT_SIGMA.toFixed(1)});
    float wr = clamp(weight(t, ra.rgb, rb.rgb), 0.0, 1.0);
    colour = (wh * colour + wn * mix(ra.rgb, rb.rgb, wr)) / (wh + wn);
    alpha = (wh * alpha + wn * mix(ra.a, rb.a, wr)) / (wh + wn);
  }
  alpha = clamp(alpha, 0.0, 1.0);
  outColor = vec4(srgbToLinear(clamp(colour / 255.0, 0.0, 1.0)) * alpha, alpha);
}
`;
  const material = imageBasedShader(vertex, fragment, uniforms, N);
  return {
    material,
    note: null,
    bind() {},
    /** The per-pixel fallback to the raw captures' blend on or off (comparisons). */
    setFallback(on) {
      uniforms.fallback.value = !!on;
    },
  };
}

/**
 * What is wrong with a pass's capture cameras for the projective lookups (pass graph 1.1.1),
 * as `params.FIELD: expected`, or null when they are usable.
 */
export function captureCameraProblem(params) {
  const c = params?.camera;
  const l = params?.capture_layout;
  const finite = (x) => typeof x === 'number' && Number.isFinite(x);
  const matrix = (m, n) => Array.isArray(m) && m.length === n && m.every((r) => Array.isArray(r) && r.length === n && r.every(finite));
  if (!c || typeof c !== 'object') return 'params.camera: the capture camera (intrinsics, image_size, rig)';
  if (!matrix(c.intrinsics, 3) || !(c.intrinsics[0][0] > 0) || !(c.intrinsics[1][1] > 0)) return 'params.camera.intrinsics: a 3x3 camera matrix with fx, fy > 0';
  if (!matrix(c.rig, 4)) return 'params.camera.rig: a 4x4 row-major matrix of finite numbers';
  if (!l || typeof l !== 'object') return 'params.capture_layout: the captures strip layout (crop, tile, cols, rows, count)';
  if (!Array.isArray(l.crop) || l.crop.length !== 4 || !l.crop.every(finite) || !(l.crop[2] > l.crop[0]) || !(l.crop[3] > l.crop[1])) return 'params.capture_layout.crop: [x0, y0, x1, y1] with x1 > x0, y1 > y0';
  if (!Array.isArray(l.tile) || l.tile.length !== 2 || !l.tile.every((x) => finite(x) && x >= 1)) return 'params.capture_layout.tile: [width, height] of at least 1 texel';
  if (!(l.cols >= 1) || !(l.rows >= 1) || l.cols * l.rows < params.capture_angles.length) return 'params.capture_layout.cols, rows: a grid with a tile for every capture angle';
  return null;
}
