// SPDX-License-Identifier: GPL-3.0-or-later
// Gems: light traced inside the cut's convex polytope, exactly, per pixel.
//
// A cut stone is the intersection of its facets' half-spaces (the export gives their planes per
// stone mesh, docs/export.md), so a ray inside it leaves through the nearest plane it heads
// towards: no mesh, no BVH, no baked normals. Per pixel, in the stone's own frame (instances
// carry only their transforms; rotations with an even scale):
//
// * the entry: the exact unpolarised dielectric Fresnel reflectance R at the facet, R of the
//   environment reflected, 1 - R refracted in, tinted by the square root of the material's base
//   colour at every crossing of the surface: light that goes in and out once has the base colour
//   (what Blender's Principled BSDF does: Cycles, the reference, agrees to 40 dB with it and to
//   28 dB with a whole base colour per crossing);
// * at every internal hit, the exit plane found analytically; Beer-Lambert absorption per
//   channel over the segment (the catalogue's coefficient, per mm); the Fresnel split from the
//   inside: the transmitted part leaves and shows what lies that way (the cube map, and the
//   parts behind the stone through the pass graph's background inputs where the graph says the
//   stone refracts them; a stone drawn once sees them from its centre, through a probe the
//   executor draws), the reflected part goes on; total internal reflection where the angle
//   passes the critical one;
// * a bounce limit, after which what is left of the light shows the environment's mean (a long
//   trapped path leaves anywhere; once under a thousandth it leaves along its next direction):
//   accounted for, not dropped: a clear stone in a uniform environment shows that environment
//   exactly, whatever the limit;
// * dispersion: three traces at the per-channel IORs of the export (its `iors`), each keeping its
//   own channel; left out per stone below a B-G threshold, and for stones small on screen.
//
// Level of detail by the stone's size on the picture, s pixels (its bounding diameter): the
// bounce limit is min(limit, max(m, ceil(2 log2 s) - 7)) (64 px: 5; 181 px: 8, the mirror's
// limit; 512 px: 11; a path cut short leaves along its next direction) and dispersion only from
// 16 pixels up. m is 4 for a loose stone: a small stone's light needs its bounces as much as a
// big one's (a diamond's returns after 3 or 4: with fewer, its pixels are 7-11 dB further from
// the full trace, whatever its size) while costing few pixels; m is 0 for a set stone (up to 11
// px none: what lies behind it, its seat, which a small set stone shows most). benchmarks/
// bench_gems.py measures what the rule costs in error and time.
import * as THREE from 'three';
import { COLOUR, FRESNEL, PART_FRAGMENT } from './glsl.js';

/** Largest plane table a stone may have (uniform vectors; the largest cut has 134). */
export const MAX_PLANES = 200;
export const DISPERSION_MIN_BG = 0.02;
/** Stones below this many pixels across are traced without dispersion. */
export const DISPERSION_MIN_PX = 16;
/** The level of detail's least bounce limit of a loose stone, however small (see above). */
export const LOD_MIN_BOUNCES = 4;

const VERTEX = /* glsl */ `
uniform float pxPerUnit;
uniform float stoneRadius;
uniform float bounceLimit;
uniform float lod;            // 0: every stone at the bounce limit, with dispersion
uniform float lodMinBounces;  // the rule's least bounce limit (LOD_MIN_BOUNCES)
uniform float qualityBounces; // the frame budget's bounce limit (./budget.js), over the rule below
out vec3 vWorldPos;
out vec3 vWorldNormal;
out vec2 vUv;
out vec3 vLocalPos;
flat out vec3 vL0;
flat out vec3 vL1;
flat out vec3 vL2;
flat out vec3 vOrigin;
flat out float vBounces;
flat out float vSize;
void main() {
#ifdef USE_INSTANCING
  mat4 m = modelMatrix * instanceMatrix;
#else
  mat4 m = modelMatrix;
#endif
  vec4 wp = m * vec4(position, 1.0);
  mat3 L = mat3(m);
  vL0 = L[0];
  vL1 = L[1];
  vL2 = L[2];
  vOrigin = m[3].xyz;
  vWorldPos = wp.xyz;
  vWorldNormal = normalize(L * normal);
  vUv = uv;
  vLocalPos = position;
  // the stone's size on the picture: its bounding diameter at its centre's depth
  float depth = max(-(viewMatrix * m[3]).z, 1e-6);
  vSize = 2.0 * stoneRadius * length(L[0]) * pxPerUnit / depth;
  vBounces = lod > 0.5 ? clamp(ceil(2.0 * log2(max(vSize, 1.0))) - 7.0, min(lodMinBounces, bounceLimit), bounceLimit) : bounceLimit;
  vBounces = min(vBounces, qualityBounces);
  if (lod < 0.5) vSize = 1e9;
  gl_Position = projectionMatrix * (viewMatrix * wp);
}
`;

function fragmentShader(planes, backgrounds, maxBounces) {
  const unrolled = Array.from({ length: backgrounds }, (_, k) => backgrounds - 1 - k)
    .map((i) => `    acc += (1.0 - acc.a) * texture(backgrounds[${i}], uv);`).join('\n');
  return /* glsl */ `
${PART_FRAGMENT}
in vec3 vLocalPos;
flat in vec3 vL0;
flat in vec3 vL1;
flat in vec3 vL2;
flat in vec3 vOrigin;
flat in float vBounces;
flat in float vSize;
uniform mat4 projectionMatrix;
uniform samplerCube envMap;
#define NPLANES ${planes}
uniform vec4 planes[NPLANES];
uniform vec3 iors;
uniform float iorD;          // n_D: the stone traced once, without dispersion
uniform vec3 tint;           // sqrt(base colour): every crossing of the surface
uniform vec3 sigma;          // absorption per metre of path, per channel
uniform float thickness;     // metres: how far behind the stone the parts it refracts lie
uniform float dispersionMinPx;
#if BACKGROUNDS > 0
uniform sampler2D backgrounds[BACKGROUNDS];
#endif
#ifdef PROBE
uniform samplerCube probe;   // the parts behind the stone rendered from its centre (alpha: coverage)
uniform samplerCube probeDistance; // how far from the centre each of its texels' surface lies (0: none)
uniform vec3 probeCentre;
uniform float probeFar;     // the parts' bounding sphere about the centre (PROBE_STEPS > 0)
#endif
${FRESNEL}
${COLOUR}
const int MAX_BOUNCES = ${maxBounces};

uniform sampler2D envMean;     // the environment's mean radiance (one pixel, the executor's)
uniform float stoneRadius;    // the farthest plane from the stone's origin (its frame's units)
vec3 environment(vec3 d) { return textureLod(envMap, d, 0.0).rgb; }
// what light trapped past the bounce limit shows on average: the environment's mean
vec3 environmentMean() { return texelFetch(envMean, ivec2(0), 0).rgb; }

#if defined(PROBE) && PROBE_STEPS > 0
// whether the ray from world point p along d meets the stone (its polytope, in its own frame)
bool entersStone(vec3 p, vec3 d) {
  mat3 L = mat3(vL0, vL1, vL2);
  mat3 Linv = transpose(L) / dot(vL0, vL0);
  vec3 o = Linv * (p - vOrigin);
  vec3 t = Linv * d;
  float tIn = 0.0;
  float tOut = 3.0e38;
  for (int i = 0; i < NPLANES; i++) {
    float den = dot(planes[i].xyz, t);
    float s = (planes[i].w - dot(planes[i].xyz, o)) / den;
    if (den > 1e-9) tOut = min(tOut, s);
    else if (den < -1e-9) tIn = max(tIn, s);
    else if (dot(planes[i].xyz, o) > planes[i].w) return false;
  }
  return tIn < tOut;
}
#endif

// the light arriving along -d at world point p, from what lies in direction d
vec3 seen(vec3 d, vec3 p) {
  vec3 env = environment(d);
#ifdef PROBE
  // the parts the graph puts behind the stone as the stone sees them from its centre: looked up
  // along d (PROBE_STEPS 0), or (PROBE_STEPS > 0, gemProbeSteps) where the ray from p meets them,
  // searched in the probe's distances (how far from the centre each texel's surface lies): steps
  // along the ray out to the parts' bounding sphere, denser near p (a seat the stone touches),
  // the first one at or behind a surface refined between it and the step before (a distance
  // impostor; a crossing farther behind than a step is a silhouette passed, not a hit); the
  // environment where the ray meets none of them
  vec3 q = d;
#if PROBE_STEPS > 0
  vec3 o = p - probeCentre;
  float b = dot(o, d);
  float tMax = sqrt(max(b * b - dot(o, o) + probeFar * probeFar, 0.0)) - b;
  float tPrev = 0.0;
  float fPrev = 0.0;
  bool front = false;      // the step before lay in front of a surface
  bool met = false;
  vec3 mirror = vec3(0.0); // the normal of a metal met (zero: a part that is no mirror)
  for (int k = 0; k <= PROBE_STEPS; k++) {
    float u = float(k) / float(PROBE_STEPS);
    float t = tMax * u * u;
    vec3 x = o + t * d;
    vec4 texel = texture(probeDistance, x);
    float r = texel.r;
    float f = length(x) - r; // how far behind the surface that way (r 0: none)
    if (r > 0.0 && f >= 0.0 && f <= 1.5 * (t - tPrev) + 1e-6) {
      float s = front ? clamp(-fPrev / max(f - fPrev, 1e-12), 0.0, 1.0) : 1.0;
      q = o + mix(tPrev, t, s) * d;
      mirror = texel.gba;
      met = true;
      break;
    }
    tPrev = t;
    fPrev = f;
    front = r > 0.0 && f < 0.0;
  }
  if (!met) return env;
#endif
  vec4 acc = texture(probe, q);
#if PROBE_STEPS > 0
  // a metal: its reflectance (the probe holds it at normal incidence; Schlick's rise towards
  // grazing) times what it mirrors from where the ray meets it: the environment, or, where the
  // mirrored ray heads back into the stone, the stone's colour times the environment's mean
  if (dot(mirror, mirror) > 0.25) {
    vec3 n = normalize(mirror);
    vec3 m = reflect(d, n);
    vec3 F = acc.rgb + (1.0 - acc.rgb) * pow(1.0 - clamp(-dot(d, n), 0.0, 1.0), 5.0);
    return F * (entersStone(q + probeCentre, m) ? tint * tint * environmentMean() : environment(m));
  }
#endif
  return acc.rgb + (1.0 - acc.a) * env;
#elif BACKGROUNDS > 0
  if (dot(d, normalize(p)) > 0.0) { // away from the camera: the parts behind, through the graph
    vec4 clip = projectionMatrix * vec4(p + d * thickness, 1.0);
    vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
    vec4 acc = vec4(0.0);
${unrolled}
    return acc.rgb + (1.0 - acc.a) * env;
  }
#endif
  return env;
}

// radiance towards the camera of the ray entering at the pixel, at refractive index n. What is
// left of the light at the end of the path leaves once, after the loop, along \`leave\` from
// \`from\` (or, \`mean\`, shows the environment's mean): SwiftShader runs every branch's reads, so
// a pixel pays one lookup per bounce (its exit) and one at the end, not one per way a path ends
vec3 trace(float n, vec3 Pw, vec3 Dw, vec3 Nw, mat3 L, mat3 Linv, float scale, int bounces) {
  float cosi = clamp(dot(-Dw, Nw), 0.0, 1.0);
  float F = fresnelDielectric(cosi, n);
  vec3 result = F * seen(reflect(Dw, Nw), Pw);
  vec3 w = (1.0 - F) * tint;
  vec3 Tw = refract(Dw, Nw, 1.0 / n);
  vec3 leave = Tw;
  vec3 from = Pw;
  bool mean = false;
  vec3 t = Linv * Tw;
  float tl = length(t);
  if (bounces <= 0) {
    // no internal path traced (the level of detail of a stone a few pixels across): the light
    // refracted in shows, a loose stone, the environment's mean, a set one what lies behind it
    // along the refracted ray (its seat, mostly), absorbed over the stone's mean chord (4/3 of
    // its radius) and tinted again on its way out: a clear stone in a uniform environment stays exact
    w *= tint * exp(-sigma * (stoneRadius * scale * 4.0 / 3.0));
    mean = BACKGROUNDS == 0;
  } else if (!(tl > 0.0)) {
    leave = Dw;
  } else {
    t /= tl;
    vec3 p = vLocalPos;
    for (int b = 0; b < MAX_BOUNCES; b++) {
      float sMin = 3.0e38;
      int j = -1;
      for (int i = 0; i < ${planes}; i++) {
        float den = dot(planes[i].xyz, t);
        if (den > 1e-7) {
          float s = max((planes[i].w - dot(planes[i].xyz, p)) / den, 0.0);
          if (s < sMin) { sMin = s; j = i; }
        }
      }
      if (j < 0) { // a closed polytope always has one: numerical guard only
        w = vec3(0.0);
        break;
      }
      p += t * sMin;
      w *= exp(-sigma * (sMin * scale));
      vec3 nl = planes[j].xyz;
      vec3 nw = normalize(L * nl);
      vec3 tw = normalize(L * t);
      vec3 pw = L * p + vOrigin;
      float Fi = fresnelDielectric(clamp(dot(tw, nw), 0.0, 1.0), 1.0 / n);
      if (Fi < 1.0) result += w * (1.0 - Fi) * tint * seen(refract(tw, -nw, n), pw);
      w *= Fi;
      t = reflect(t, nl);
      leave = normalize(L * t);
      from = pw;
      // once under a thousandth, what is left leaves along its next way, and so in a set stone
      // where the level of detail cuts the path short (its seat, what it would meet first);
      // otherwise after the limit it shows the environment's mean (where a long trapped path
      // leaves is anyone's guess): accounted for, not dropped
      if (max(w.r, max(w.g, w.b)) < 1e-3) break;
      if (b + 1 >= bounces) {
        mean = BACKGROUNDS == 0 || bounces >= MAX_BOUNCES;
        break;
      }
    }
  }
  return result + w * (mean ? environmentMean() : seen(leave, from));
}

void main() {
  vec3 Dw = normalize(vWorldPos);           // from the camera (at the origin) to the pixel
  vec3 Nw = facingNormal();
  mat3 L = mat3(vL0, vL1, vL2);
  float s2 = dot(vL0, vL0);
  mat3 Linv = transpose(L) / s2;            // rotations with an even scale
  float scale = sqrt(s2);
  int bounces = int(vBounces);
  // dispersion (a trace per channel at its IOR) compiled in or out, not chosen by a uniform:
  // SwiftShader would pay for the traces of both sides
  vec3 colour;
#if DISPERSION == 1
  if (vSize >= dispersionMinPx) {
    colour.r = trace(iors.r, vWorldPos, Dw, Nw, L, Linv, scale, bounces).r;
    colour.g = trace(iors.g, vWorldPos, Dw, Nw, L, Linv, scale, bounces).g;
    colour.b = trace(iors.b, vWorldPos, Dw, Nw, L, Linv, scale, bounces).b;
  } else {
    colour = trace(iorD, vWorldPos, Dw, Nw, L, Linv, scale, bounces);
  }
#else
  colour = trace(iorD, vWorldPos, Dw, Nw, L, Linv, scale, bounces);
#endif
  // never a NaN on the picture: a numerical failure shows the environment behind (or, for the
  // tests, magenta)
  if (any(isnan(colour)) || any(isinf(colour))) {
#ifdef FLAG_NONFINITE
    colour = vec3(1.0, 0.0, 1.0);
#else
    colour = environment(Dw);
#endif
  }
  outColor = vec4(max(colour, 0.0), 1.0);
}
`;
}

/**
 * The traced material of a stone mesh with a plane table (`planes`: [[nx, ny, nz, d], ...] in
 * the mesh's frame, metres), or null with the reason when it cannot be traced. Same contract as
 * ./stones.js: {material, note, bind({env, backgrounds, screen, K})}.
 */
export function createGemMaterial(gltfMaterial, planes, { dispersive, backgrounds, bounceLimit = 16, flagNonFinite = false, lod = true, lodMinBounces = LOD_MIN_BOUNCES, probe = false, probeSteps = 0 }) {
  const extras = gltfMaterial.userData?.jewel_mirror ?? {};
  if (!Array.isArray(planes) || planes.length < 4) return { material: null, reason: 'no facet planes' };
  if (planes.length > MAX_PLANES) return { material: null, reason: `${planes.length} facet planes (at most ${MAX_PLANES})` };
  const nD = Number(extras.ior ?? gltfMaterial.ior ?? 1.5);
  const iors = Array.isArray(extras.iors) && extras.iors.length === 3 ? extras.iors.map(Number) : [nD, nD, nD];
  if (!iors.every((n) => Number.isFinite(n) && n >= 1)) return { material: null, reason: `IORs ${iors} (at least 1)` };
  const perMm = Array.isArray(extras.absorption_per_mm) ? extras.absorption_per_mm.map(Number) : null;
  let sigma;
  if (perMm && perMm.every((x) => Number.isFinite(x) && x >= 0)) {
    sigma = perMm.map((x) => x * 1000);
  } else { // KHR_materials_volume: transmittance attenuationColor^(d / attenuationDistance)
    const att = gltfMaterial.attenuationColor ?? new THREE.Color(1, 1, 1);
    const dist = gltfMaterial.attenuationDistance;
    sigma = [att.r, att.g, att.b].map((c) => (Number.isFinite(dist) && dist > 0 ? -Math.log(Math.max(c, 1e-6)) / dist : 0));
  }
  const count = Math.min(backgrounds, 8);
  let radius = 0;
  for (const [nx, ny, nz, d] of planes) radius = Math.max(radius, Math.abs(d) / Math.max(Math.hypot(nx, ny, nz), 1e-12));
  const spread = Number(extras.dispersion_bg ?? 0);
  const uniforms = {
    envMap: { value: null },
    planes: { value: planes.map(([x, y, z, d]) => new THREE.Vector4(x, y, z, d)) },
    iors: { value: new THREE.Vector3(...iors) },
    iorD: { value: Math.max(nD, 1) },
    tint: { value: new THREE.Vector3(...(gltfMaterial.color ? [gltfMaterial.color.r, gltfMaterial.color.g, gltfMaterial.color.b] : [1, 1, 1]).map(Math.sqrt)) },
    sigma: { value: new THREE.Vector3(...sigma) },
    thickness: { value: Math.max(Number(gltfMaterial.thickness ?? 0.001), 0) },
    dispersionMinPx: { value: DISPERSION_MIN_PX },
    backgrounds: { value: new Array(Math.max(count, 1)).fill(null) },
    envMean: { value: null },
    pxPerUnit: { value: 1000 },
    stoneRadius: { value: radius },
    bounceLimit: { value: bounceLimit },
    lod: { value: lod ? 1 : 0 },
    // a set stone small on the picture shows mostly its seat (what lies behind it): the least
    // limit is a loose stone's (a pave of melee with 4 bounces measured further from Cycles in
    // the mirror, and 3x the time)
    lodMinBounces: { value: count > 0 ? 0 : Math.max(0, Number(lodMinBounces)) },
    qualityBounces: { value: 1e9 },
    probe: { value: null },
    probeDistance: { value: null },
    probeCentre: { value: new THREE.Vector3() },
    probeFar: { value: 0 },
  };
  const dispersiveStone = Boolean(dispersive && spread >= DISPERSION_MIN_BG && new Set(iors).size > 1);
  const defines = { BACKGROUNDS: count, DISPERSION: dispersiveStone ? 1 : 0 };
  if (flagNonFinite) defines.FLAG_NONFINITE = '';
  if (probe && count > 0) {
    defines.PROBE = '';
    defines.PROBE_STEPS = probeSteps;
  }
  const material = new THREE.ShaderMaterial({
    name: `jm_gem:${gltfMaterial.name}`,
    glslVersion: THREE.GLSL3,
    vertexShader: VERTEX,
    fragmentShader: fragmentShader(planes.length, count, Math.max(1, Math.ceil(bounceLimit))),
    uniforms,
    defines,
    side: THREE.FrontSide,
  });
  const disp = dispersiveStone
    ? `dispersion at n = ${iors.map((n) => n.toFixed(4)).join(', ')} (from ${DISPERSION_MIN_PX} px across)` : `at n = ${nD.toFixed(4)}`;
  return {
    material,
    note: `${gltfMaterial.name}: traced in ${planes.length} facet planes, at most ${Math.ceil(bounceLimit)} internal bounces, ${disp}${'PROBE' in defines ? `, the parts behind it seen from its centre${probeSteps > 0 ? ` (where its rays meet them: ${probeSteps} steps)` : ''}` : ''}`,
    /** Reads the environment's mean (the executor draws it with the cube map). */
    needsEnvironmentMean: true,
    /** Sees the parts behind it through a probe rendered from its centre (see the executor). */
    probe: 'PROBE' in defines,
    /** Steps of the march to where a ray meets the probe's parts (0: looked up along its direction). */
    probeSteps: 'PROBE' in defines ? probeSteps : 0,
    /** The frame budget's level (./budget.js): {bounces, dispersion}. */
    setQuality({ bounces, dispersion }) {
      uniforms.qualityBounces.value = Number.isFinite(bounces) ? bounces : 1e9;
      const traced = dispersiveStone && dispersion ? 1 : 0;
      if (material.defines.DISPERSION !== traced) { // the other program (compiled once, then kept)
        material.defines.DISPERSION = traced;
        material.needsUpdate = true;
      }
    },
    bindProbe(texture, distance, centre, far = 0) {
      uniforms.probe.value = texture;
      uniforms.probeDistance.value = distance;
      uniforms.probeCentre.value.copy(centre);
      uniforms.probeFar.value = far;
    },
    bind({ env, envMean, backgrounds: textures, screen, pxPerUnit }) {
      uniforms.envMap.value = env;
      uniforms.envMean.value = envMean;
      const kept = (textures || []).slice(-Math.max(count, 1));
      for (let i = 0; i < uniforms.backgrounds.value.length; i++) uniforms.backgrounds.value[i] = kept[i] ?? null;
      if (pxPerUnit) uniforms.pxPerUnit.value = pxPerUnit;
      void screen;
    },
  };
}
