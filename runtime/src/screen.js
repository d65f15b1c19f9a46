// SPDX-License-Identifier: GPL-3.0-or-later
// The screen-space shaders of the pass graph (docs/passgraph.md, "Executing a pass graph"):
// the environment cube map's faces (jm_cubemap_compose), masks (jm_mask_from_alpha), blurs
// (jm_blur_gaussian), and the stages of the composition over the mirrored video
// (jm_composite_back_to_front): the video (with the optional cloth passes), the shadows, the
// layers back to front (per pixel by depth inside a z-scope), the output encoded to sRGB.
//
// Screen passes draw one fullscreen triangle; gl_FragCoord gives the pixel (GL: y up, targets
// are stored bottom-up). Pictures handed to the runtime (video frames, shots, the strip) are
// stored top row first (flipY false), so an image pixel (x, y) is at texture (x + 0.5, y + 0.5) / size.
import * as THREE from 'three';
import { COLOUR, SCREEN_VERTEX } from './glsl.js';

/**
 * A studio render's environment (studio == 1): a constant radiance, or an equirectangular image
 * in the world's axes (Blender's convention: u = 0.5 - atan2(y, x) / 2 pi, v from the bottom =
 * 0.5 + atan2(z, |xy|) / pi; the image's top row is +Z), for a direction in the camera's axes.
 */
const STUDIO = /* glsl */ `
uniform int studio;
uniform vec3 studioColour;
uniform sampler2D studioMap;
uniform int studioHasMap;
uniform mat3 camToWorld;
vec3 studioEnvironment(vec3 dCamera) {
  if (studioHasMap == 0) return studioColour;
  vec3 w = camToWorld * dCamera;
  float u = 0.5 - atan(w.y, w.x) / 6.283185307179586;
  float v = 0.5 + atan(w.z, length(w.xy)) / 3.141592653589793;
  return texture(studioMap, vec2(fract(u), clamp(1.0 - v, 0.0, 1.0))).rgb;
}
`;
const studioUniforms = () => ({
  studio: { value: 0 }, studioColour: { value: new THREE.Vector3(1, 1, 1) }, studioMap: { value: null },
  studioHasMap: { value: 0 }, camToWorld: { value: new THREE.Matrix3() },
});

/** Set a material's studio uniforms (`studio`: null for the mirror). */
export function bindStudio(material, studio) {
  const u = material.uniforms;
  u.studio.value = studio ? 1 : 0;
  if (!studio) return;
  u.studioHasMap.value = studio.map ? 1 : 0;
  u.studioMap.value = studio.map ?? null;
  if (studio.colour) u.studioColour.value.set(...studio.colour);
  const M = studio.camToWorld;
  u.camToWorld.value.set(M[0][0], M[0][1], M[0][2], M[1][0], M[1][1], M[1][2], M[2][0], M[2][1], M[2][2]);
}

function screenMaterial(name, fragmentShader, uniforms, extra = {}) {
  return new THREE.ShaderMaterial({
    name,
    glslVersion: THREE.GLSL3,
    vertexShader: SCREEN_VERTEX,
    fragmentShader: `precision highp float;\nprecision highp sampler2D;\nout vec4 outColor;\n${fragmentShader}`,
    uniforms,
    depthTest: false,
    depthWrite: false,
    ...extra,
  });
}

/** Blending that mixes the picture towards the shader's colour by its alpha: mix(dst, src, a). */
const MIX = { blending: THREE.CustomBlending, blendEquation: THREE.AddEquation, blendSrc: THREE.SrcAlphaFactor, blendDst: THREE.OneMinusSrcAlphaFactor, blendSrcAlpha: THREE.ZeroFactor, blendDstAlpha: THREE.OneFactor };

/** The texture coordinate of the mirrored picture's video pixel (x right, y down, pixel
 * centres at integers) in a frame stored top row first, or (videoMirrored) already mirrored
 * and bottom row first. */
const VIDEO_UV = /* glsl */ `
vec2 videoUv(vec2 p) {
  vec2 uv = (p + 0.5) / videoSize;
  return videoMirrored == 1 ? vec2(uv.x, 1.0 - uv.y) : vec2(1.0 - uv.x, uv.y);
}
`;

/**
 * One face of the environment cube map (paper, Fig. 3), for the direction of each of its
 * texels (the GL cube-face table, in the camera's frame: x+ right, y- behind the jewel = -Z,
 * y+ behind the camera = +Z, z+ ceiling = +Y, z- floor = -Y): the fixed shot of that face, or
 * the mirrored live video looked up through the camera matrix (y- whole; the centred fraction of
 * y+ that the graph gives: the user seen from the jewel), the frame's border extended.
 */
export function cubeFaceMaterial(face, studio) {
  const uniforms = {
    faceSize: { value: 256 },
    shot: { value: null },
    hasShot: { value: 0 },
    video: { value: null },
    videoEncoded: { value: 0 },
    videoMirrored: { value: 0 },
    videoSize: { value: new THREE.Vector2(1, 1) },
    K: { value: new THREE.Matrix3() },
    liveBack: { value: 0 },
    liveFront: { value: 0 },
    ...studioUniforms(),
  };
  // FACE: 0 x+, 1 x-, 2 y+, 3 y-, 4 z+, 5 z- (GL's cube faces), one program each: SwiftShader
  // runs every side of a branch, so a face chosen by a uniform would pay for six shots' reads
  const fragment = /* glsl */ `
#define FACE ${face}
#define STUDIO_RENDER ${studio ? 1 : 0}
uniform float faceSize;
uniform sampler2D shot;
uniform int hasShot;
uniform sampler2D video;
uniform int videoEncoded;
uniform int videoMirrored;
uniform vec2 videoSize;
uniform mat3 K;
${COLOUR}
${VIDEO_UV}
uniform float liveBack;
uniform float liveFront;
${STUDIO}
vec3 shotAt(vec2 uvs) { return hasShot == 1 ? texture(shot, uvs).rgb : vec3(0.0); }
vec2 st(float a, float b, float m) { return vec2(0.5 * (a / (m + 1e-9) + 1.0), 0.5 * (1.0 - b / (m + 1e-9))); }
// the mirrored frame's pixel (px, py) -> the stored frame's texture coordinate
vec3 live(float px, float py) {
  px = clamp(px, 0.0, videoSize.x - 1.0);
  py = clamp(py, 0.0, videoSize.y - 1.0);
  vec3 c = texture(video, videoUv(vec2(px, py))).rgb;
  return videoEncoded == 1 ? srgbToLinear(c) : c;
}
void main() {
  vec2 s = gl_FragCoord.xy / faceSize;
  float sc = 2.0 * s.x - 1.0;
  float tc = 2.0 * s.y - 1.0;
#if FACE == 0
  vec3 d = vec3(1.0, -tc, -sc);
#elif FACE == 1
  vec3 d = vec3(-1.0, -tc, sc);
#elif FACE == 2
  vec3 d = vec3(sc, 1.0, tc);
#elif FACE == 3
  vec3 d = vec3(sc, -1.0, -tc);
#elif FACE == 4
  vec3 d = vec3(sc, -tc, 1.0);
#else
  vec3 d = vec3(-sc, -tc, -1.0);
#endif
  d = normalize(d);
#if STUDIO_RENDER == 1
  outColor = vec4(studioEnvironment(d), 1.0);
#else
  float x = d.x, y = d.y, z = d.z;
#if FACE == 0
  vec3 c = shotAt(st(-z, y, abs(x)));
#elif FACE == 1
  vec3 c = shotAt(st(z, y, abs(x)));
#elif FACE == 2
  vec3 c = shotAt(st(x, z, abs(y)));
#elif FACE == 3
  vec3 c = shotAt(st(x, -z, abs(y)));
#elif FACE == 4
  vec2 q = st(-x, y, abs(z));
  vec3 c;
  float half_ = sqrt(min(liveFront, 1.0));
  if (liveFront > 0.0 && abs(q.x - 0.5) <= half_ / 2.0 && abs(q.y - 0.5) <= half_ / 2.0) {
    c = live(K[0][0] * (-x / z) + K[1][0] * (-y / z) + K[2][0], K[1][1] * (-y / z) + K[2][1]);
  } else {
    c = shotAt(q);
  }
#else
  float zz = min(z, -1e-9);
  vec3 c = liveBack > 0.0 ? live(K[0][0] * (x / -zz) + K[1][0] * (-y / -zz) + K[2][0], K[1][1] * (-y / -zz) + K[2][1])
                          : shotAt(st(x, y, abs(z)));
#endif
  outColor = vec4(clamp(c, 0.0, 1.0), 1.0);
#endif
}
`;
  return screenMaterial(`jm_cubemap_compose_${face}${studio ? '_studio' : ''}`, fragment, uniforms);
}

/**
 * The environment's mean radiance into a target of one pixel: the cube map read at level 0 on a
 * grid of 16 x 16 points of each face, averaged (what its last mip level holds, without
 * building the mip levels every frame: on SwiftShader they cost a third of a frame).
 */
export function environmentMeanMaterial() {
  const uniforms = { envMap: { value: null } };
  const fragment = /* glsl */ `
uniform samplerCube envMap;
const int N = 16;
void main() {
  vec3 sum = vec3(0.0);
  for (int j = 0; j < N; j++) {
    for (int i = 0; i < N; i++) {
      float s = (2.0 * float(i) + 1.0) / float(N) - 1.0;
      float t = (2.0 * float(j) + 1.0) / float(N) - 1.0;
      sum += textureLod(envMap, vec3(1.0, t, s), 0.0).rgb + textureLod(envMap, vec3(-1.0, t, s), 0.0).rgb
           + textureLod(envMap, vec3(s, 1.0, t), 0.0).rgb + textureLod(envMap, vec3(s, -1.0, t), 0.0).rgb
           + textureLod(envMap, vec3(s, t, 1.0), 0.0).rgb + textureLod(envMap, vec3(s, t, -1.0), 0.0).rgb;
    }
  }
  outColor = vec4(sum / float(6 * N * N), 1.0);
}
`;
  return screenMaterial('jm_environment_mean', fragment, uniforms);
}

/** jm_mask_from_alpha: the colour target's coverage, where it exceeds the threshold. */
export function maskMaterial() {
  const uniforms = { colour: { value: null }, threshold: { value: 0 } };
  const fragment = /* glsl */ `
uniform sampler2D colour;
uniform float threshold;
void main() {
  float a = clamp(texelFetch(colour, ivec2(gl_FragCoord.xy), 0).a, 0.0, 1.0);
  outColor = vec4(a > threshold ? a : 0.0, 0.0, 0.0, 1.0);
}
`;
  return screenMaterial('jm_mask_from_alpha', fragment, uniforms);
}

/**
 * jm_blur_gaussian, one direction of the separable blur: a Gaussian of standard deviation
 * radius / 3 truncated at the radius (Blender's Gaussian filter of that size), border extended.
 */
export function blurMaterial() {
  const uniforms = { source: { value: null }, radius: { value: 3 }, direction: { value: new THREE.Vector2(1, 0) }, size: { value: new THREE.Vector2(1, 1) } };
  const fragment = /* glsl */ `
uniform sampler2D source;
uniform float radius;
uniform vec2 direction;
uniform vec2 size;
void main() {
  int R = int(ceil(radius));
  float sigma = max(radius / 3.0, 1e-3);
  float sum = 0.0;
  float acc = 0.0;
  ivec2 p = ivec2(gl_FragCoord.xy);
  ivec2 hi = ivec2(size) - 1;
  for (int i = -R; i <= R; i++) {
    float x = float(i);
    float w = exp(-0.5 * x * x / (sigma * sigma));
    ivec2 q = clamp(p + ivec2(direction) * i, ivec2(0), hi);
    acc += w * texelFetch(source, q, 0).r;
    sum += w;
  }
  outColor = vec4(acc / sum, 0.0, 0.0, 1.0);
}
`;
  return screenMaterial('jm_blur_gaussian', fragment, uniforms);
}

/**
 * The composition's first stage: the mirrored video, in linear light, with the optional cloth
 * passes on the tracked region (its first-frame rectangle moved by the anchor's homography):
 * recolouring (hue turned, saturation raised, on the region) and a texture overlay (alpha over).
 */
export function backgroundMaterial() {
  const uniforms = {
    video: { value: null },
    videoEncoded: { value: 0 },
    videoMirrored: { value: 0 },
    size: { value: new THREE.Vector2(1, 1) },
    videoSize: { value: new THREE.Vector2(1, 1) },
    recolour: { value: 0 },
    hueShift: { value: 0.25 },
    saturation: { value: 1.2 },
    overlay: { value: 0 },
    overlayOpacity: { value: 0.8 },
    overlayTexture: { value: null },
    recolourToRegion: { value: new THREE.Matrix3() },
    recolourRegion: { value: new THREE.Vector4(0, 0, 1, 1) },
    overlayToRegion: { value: new THREE.Matrix3() },
    overlayRegion: { value: new THREE.Vector4(0, 0, 1, 1) },
    overlaySize: { value: new THREE.Vector2(1, 1) },
    Kinv: { value: new THREE.Matrix3() },
    ...studioUniforms(),
  };
  const fragment = /* glsl */ `
uniform sampler2D video;
uniform int videoEncoded;
uniform int videoMirrored;
uniform vec2 size;
uniform vec2 videoSize;
${VIDEO_UV}
uniform int recolour;
uniform float hueShift;
uniform float saturation;
uniform int overlay;
uniform float overlayOpacity;
uniform sampler2D overlayTexture;
uniform mat3 recolourToRegion;
uniform vec4 recolourRegion;
uniform mat3 overlayToRegion;
uniform vec4 overlayRegion;
uniform vec2 overlaySize;
uniform mat3 Kinv;
${COLOUR}
${STUDIO}
vec3 rgb2hsv(vec3 c) {
  float mx = max(c.r, max(c.g, c.b));
  float mn = min(c.r, min(c.g, c.b));
  float d = mx - mn;
  float h = 0.0;
  if (d > 0.0) {
    if (mx == c.r) h = mod((c.g - c.b) / d, 6.0);
    else if (mx == c.g) h = (c.b - c.r) / d + 2.0;
    else h = (c.r - c.g) / d + 4.0;
    h /= 6.0;
  }
  return vec3(fract(h), mx > 0.0 ? d / mx : 0.0, mx);
}
vec3 hsv2rgb(vec3 c) {
  vec3 p = abs(fract(c.xxx + vec3(0.0, 2.0 / 3.0, 1.0 / 3.0)) * 6.0 - 3.0);
  return c.z * mix(vec3(1.0), clamp(p - 1.0, 0.0, 1.0), c.y);
}
// first-frame (stored) pixel of a video pixel of the mirrored picture
vec2 regionPoint(mat3 toRegion, vec2 pv) {
  vec3 q = toRegion * vec3(pv, 1.0);
  return q.xy / q.z;
}
bool inRegion(vec4 region, vec2 q) { return q.x >= region.x && q.x <= region.z && q.y >= region.y && q.y <= region.w; }
// the fraction of the pixel inside the tracked region (2 x 2 samples: its edge)
float cover(mat3 toRegion, vec4 region, vec2 pv) {
  float c = 0.0;
  for (int i = 0; i < 4; i++) {
    vec2 o = vec2(float(i % 2) - 0.5, float(i / 2) - 0.5) * 0.5 * videoSize / size;
    c += inRegion(region, regionPoint(toRegion, pv + o)) ? 0.25 : 0.0;
  }
  return c;
}
void main() {
  vec2 pix = vec2(gl_FragCoord.x, size.y - gl_FragCoord.y);          // picture pixel + 0.5, y down
  if (studio == 1) { // the environment behind the jewel, along each pixel's ray
    vec3 r = Kinv * vec3(pix - 0.5, 1.0);
    outColor = vec4(studioEnvironment(normalize(vec3(r.x, -r.y, -1.0))), 1.0);
    return;
  }
  vec2 pv = pix * videoSize / size - 0.5;                             // the video's pixel (mirrored)
  vec3 c = texture(video, videoUv(pv)).rgb;
  if (videoEncoded == 1) c = srgbToLinear(c);
  if (recolour == 1) {
    float k = cover(recolourToRegion, recolourRegion, pv);
    if (k > 0.0) {
      vec3 hsv = rgb2hsv(c);
      vec3 shifted = hsv2rgb(vec3(fract(hsv.x + hueShift), clamp(hsv.y * saturation, 0.0, 1.0), hsv.z));
      c = mix(c, shifted, k);
    }
  }
  if (overlay == 1) {
    float k = cover(overlayToRegion, overlayRegion, pv);
    if (k > 0.0) {
      vec2 q = regionPoint(overlayToRegion, pv);
      vec2 tuv = (q - overlayRegion.xy) / (overlayRegion.zw - overlayRegion.xy) + 0.5 / overlaySize;
      vec4 t = texture(overlayTexture, clamp(tuv, 0.0, 1.0));
      c = mix(c, t.rgb, overlayOpacity * t.a * k);
    }
  }
  outColor = vec4(c, 1.0);
}
`;
  return screenMaterial('jm_composite_back_to_front:video', fragment, uniforms);
}

/**
 * A shadow layer of the composition: the unit's blurred mask scaled by `scale` about the
 * jewel's anchor and moved by `offset` (fractions of the picture, y up), darkening the picture
 * by `strength`: picture = mix(picture, black, strength * mask).
 */
export function shadowMaterial() {
  const uniforms = { mask: { value: null }, size: { value: new THREE.Vector2(1, 1) }, translate: { value: new THREE.Vector2() }, scale: { value: 1 }, strength: { value: 0.5 } };
  const fragment = /* glsl */ `
uniform sampler2D mask;
uniform vec2 size;
uniform vec2 translate;
uniform float scale;
uniform float strength;
void main() {
  vec2 p = gl_FragCoord.xy - 0.5 * size;           // about the centre, y up
  vec2 q = (p - translate) / scale + 0.5 * size;
  float m = (q.x < 0.0 || q.y < 0.0 || q.x > size.x || q.y > size.y) ? 0.0 : texture(mask, q / size).r;
  outColor = vec4(0.0, 0.0, 0.0, clamp(strength * m, 0.0, 1.0));
}
`;
  return screenMaterial('jm_composite_back_to_front:shadow', fragment, uniforms, MIX);
}

/** What a layer of the composition reads: its colour, its mask (or its own alpha), its depth. */
const LAYER_INPUTS = /* glsl */ `
uniform sampler2D colour;
uniform sampler2D mask;
uniform sampler2D depth;
uniform int useMask;
uniform vec2 clipRange;
// the view distance of a depth-buffer value (the camera's near and far planes)
float viewDepth(float d) {
  float n = clipRange.x, f = clipRange.y;
  return 2.0 * n * f / (f + n - (2.0 * d - 1.0) * (f - n));
}
float coverage(ivec2 p, vec4 c) { return useMask == 1 ? texelFetch(mask, p, 0).r : c.a; }
`;
const layerUniforms = () => ({
  colour: { value: null }, mask: { value: null }, depth: { value: null }, useMask: { value: 0 },
  clipRange: { value: new THREE.Vector2(0.01, 100) },
});

/**
 * A layer of the composition: the unit's colour made straight (un-premultiplied) mixed into the
 * picture through its blurred mask (or its own alpha). In a z-scope the weight is
 * m * (front ? 1 : 1 - C_o), C_o and Z_o the coverage and nearest depth of the scope's layers
 * of other z-keys drawn so far (their accumulators), front = this layer's depth < Z_o.
 */
export function layerMaterial(others) {
  const uniforms = { ...layerUniforms(), accumulators: { value: new Array(Math.max(others, 1)).fill(null) } };
  const unrolled = Array.from({ length: others }, (_, i) =>
    `    { vec4 o = texelFetch(accumulators[${i}], p, 0); cover = 1.0 - (1.0 - cover) * (1.0 - o.r); zo = min(zo, o.a); }`).join('\n');
  const fragment = /* glsl */ `
${LAYER_INPUTS}
#if OTHERS > 0
uniform sampler2D accumulators[OTHERS];
#endif
void main() {
  ivec2 p = ivec2(gl_FragCoord.xy);
  vec4 c = texelFetch(colour, p, 0);
  vec3 straight = c.a > 0.0 ? c.rgb / c.a : vec3(0.0);
  float m = coverage(p, c);
#if OTHERS > 0
  {
    float cover = 0.0;
    float zo = 3.0e38;
${unrolled}
    float z = viewDepth(texelFetch(depth, p, 0).r);
    bool front = z < zo;
    m *= front ? 1.0 : 1.0 - cover;
  }
#endif
  outColor = vec4(straight, clamp(m, 0.0, 1.0));
}
`;
  return screenMaterial(`jm_composite_back_to_front:layer${others}`, fragment, uniforms, { ...MIX, defines: { OTHERS: others } });
}

/** A z-key's accumulator: coverage union (r) and nearest view depth (a) of its layers so far. */
export function accumulateMaterial() {
  const uniforms = layerUniforms();
  const fragment = /* glsl */ `
${LAYER_INPUTS}
void main() {
  ivec2 p = ivec2(gl_FragCoord.xy);
  float m = coverage(p, texelFetch(colour, p, 0));
  outColor = vec4(m, m, m, viewDepth(texelFetch(depth, p, 0).r));
}
`;
  return screenMaterial('jm_composite_back_to_front:accumulate', fragment, uniforms, {
    blending: THREE.CustomBlending,
    blendEquation: THREE.AddEquation,
    blendSrc: THREE.OneFactor,
    blendDst: THREE.OneMinusSrcColorFactor,
    blendEquationAlpha: THREE.MinEquation,
    blendSrcAlpha: THREE.OneFactor,
    blendDstAlpha: THREE.OneFactor,
  });
}

/** The picture (an sRGB target, read in linear light) on the canvas, sRGB-encoded. */
export function outputMaterial() {
  const uniforms = { picture: { value: null } };
  const fragment = /* glsl */ `
uniform sampler2D picture;
${COLOUR}
void main() {
  vec3 c = texelFetch(picture, ivec2(gl_FragCoord.xy), 0).rgb;
  outColor = vec4(linearToSrgb(c), 1.0);
}
`;
  return screenMaterial('jm_output', fragment, uniforms);
}

/**
 * One pass's output on the picture instead of the composite (the page's pass viewer): a mask as
 * grey, a colour target's premultiplied RGB over black, linear.
 */
export function passViewMaterial() {
  const uniforms = { source: { value: null }, isMask: { value: 0 } };
  const fragment = /* glsl */ `
uniform sampler2D source;
uniform float isMask;
void main() {
  vec4 c = texelFetch(source, ivec2(gl_FragCoord.xy), 0);
  outColor = vec4(isMask > 0.5 ? c.rrr : c.rgb, 1.0);
}
`;
  return screenMaterial('jm_pass_view', fragment, uniforms);
}

/** A fullscreen pass: one triangle, drawn with any of the materials above. */
export class ScreenPass {
  constructor() {
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.Float32BufferAttribute([-1, -1, 0, 3, -1, 0, -1, 3, 0], 3));
    this.mesh = new THREE.Mesh(geometry, null);
    this.mesh.frustumCulled = false;
    this.camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 0, 1);
  }

  draw(renderer, material, target, box = null) {
    this.mesh.material = material;
    scissor(renderer, target, box);
    renderer.render(this.mesh, this.camera);
  }
}

/**
 * Restrict drawing (and clearing) to a pixel box [x0, y0, x1, y1] of the picture (y down), or
 * lift the restriction (box null). Targets are stored bottom-up.
 */
export function scissor(renderer, target, box) {
  const H = target ? target.height : renderer.getDrawingBufferSize(new THREE.Vector2()).y;
  const W = target ? target.width : renderer.getDrawingBufferSize(new THREE.Vector2()).x;
  const b = box || [0, 0, W, H];
  const rect = [b[0], H - b[3], b[2] - b[0], b[3] - b[1]];
  if (target) {
    target.scissor.set(...rect);
    target.scissorTest = Boolean(box);
    target.viewport.set(0, 0, W, H);
    renderer.setRenderTarget(target);
  } else {
    renderer.setRenderTarget(null);
    renderer.setScissor(...rect);
    renderer.setScissorTest(Boolean(box));
    renderer.setViewport(0, 0, W, H);
  }
}
