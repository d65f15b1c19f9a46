// SPDX-License-Identifier: GPL-3.0-or-later
// The shading of drawn parts in their colour passes (pass graph shaders jm_colour_opaque,
// jm_colour_reflective, jm_image_based; the stones' jm_colour_refractive* live behind the
// boundary of ./stones.js).
//
// Every part is shaded in the camera's frame (the world: the camera sits at its origin); a
// colour pass writes premultiplied linear colour and coverage (alpha) into its RGBA16F target.
import * as THREE from 'three';
import { COLOUR, FRESNEL, PART_FRAGMENT, PART_VERTEX } from './glsl.js';
import { captureCameraProblem, imageBasedShader, projectiveImageBasedMaterial } from './imagebased.js';

/** The catalogue's metal: conductor n, k per channel at these wavelengths (docs/export.md). */
export const METAL_WAVELENGTHS_NM = [650, 550, 450];

const vec3 = (a, fallback) => new THREE.Vector3(...(Array.isArray(a) && a.length >= 3 ? a.slice(0, 3) : fallback));

function partMaterial(name, fragmentShader, uniforms, gltfMaterial, defines = {}) {
  const m = new THREE.ShaderMaterial({
    name,
    glslVersion: THREE.GLSL3,
    vertexShader: PART_VERTEX,
    fragmentShader,
    uniforms,
    defines,
    side: gltfMaterial?.side ?? THREE.FrontSide,
  });
  return m;
}

/**
 * A metal (jm_colour_reflective): the cube map reflected with the exact Fresnel reflectance of
 * the catalogue's conductor (n, k per channel from the material's extras), blurred by the
 * catalogue's roughness through the cube map's mip levels (the level whose texels are as wide as
 * the GGX lobe: the catalogue's sharp metals read level 0). A designer's metal without n, k
 * reflects with Schlick's approximation from its base colour (F0).
 */
export function reflectiveMaterial(gltfMaterial) {
  const extras = gltfMaterial.userData?.jewel_mirror ?? {};
  const hasNK = Array.isArray(extras.n) && Array.isArray(extras.k);
  const base = gltfMaterial.color ? [gltfMaterial.color.r, gltfMaterial.color.g, gltfMaterial.color.b] : [0.9, 0.9, 0.9];
  const uniforms = {
    envMap: { value: null },
    envSize: { value: 256 },
    eta: { value: vec3(extras.n, [1, 1, 1]) },
    kappa: { value: vec3(extras.k, [0, 0, 0]) },
    f0: { value: new THREE.Vector3(...base) },
    useNK: { value: hasNK },
    roughness: { value: gltfMaterial.roughness ?? 0.1 },
    occluder: { value: new THREE.Vector4(0, 0, 0, 0) },
    occluderTint: { value: new THREE.Vector3(1, 1, 1) },
    envMean: { value: null },
    probeReflectance: { value: 0 },
  };
  const fragment = /* glsl */ `
${PART_FRAGMENT}uniform samplerCube envMap;
uniform vec4 occluder;      // a stone's sphere (centre, radius; radius 0: none) hiding what is behind it
uniform vec3 occluderTint;  // its base colour: it shows the environment's mean through it
uniform sampler2D envMean;  // the environment's mean radiance (one pixel, the executor's)
uniform float envSize;
uniform vec3 eta;
uniform vec3 kappa;
uniform vec3 f0;
uniform bool useNK;
uniform float roughness;
uniform int probeReflectance; // drawn for a stone's probe that finds where rays meet it: its reflectance at normal incidence
${FRESNEL}
void main() {
  if (probeReflectance == 1) {
    outColor = vec4(useNK ? fresnelConductor(1.0, eta, kappa) : f0, 1.0);
    return;
  }
  vec3 V = toCamera();
  vec3 N = facingNormal();
  float c = clamp(dot(N, V), 0.0, 1.0);
  vec3 R = reflect(-V, N);
  vec3 F = useNK ? fresnelConductor(c, eta, kappa) : f0 + (1.0 - f0) * pow(1.0 - c, 5.0);
  // the mip level whose texels are as wide as the GGX lobe (alpha = roughness^2 radians)
  float alpha = roughness * roughness;
  float lod = log2(max(alpha * envSize / 1.5707963, 1.0));
  vec3 env = textureLod(envMap, R, lod).rgb;
  if (occluder.w > 0.0) { // drawn for a stone's probe: the metal mirrors the stone, not what it hides
    vec3 o = occluder.xyz - vWorldPos;
    float b = dot(o, R);
    if (b > 0.0 && b * b > dot(o, o) - occluder.w * occluder.w) {
      env = occluderTint * texelFetch(envMean, ivec2(0), 0).rgb;
    }
  }
  outColor = vec4(F * env, 1.0);
}
`;
  const material = partMaterial(`jm_colour_reflective:${gltfMaterial.name}`, fragment, uniforms, gltfMaterial);
  return {
    material,
    note: hasNK ? null : `${gltfMaterial.name}: no conductor n, k in its extras: Schlick from the base colour`,
    /** The mip level this metal reads at most (its roughness on this cube map). */
    maxLod: (envSize) => Math.log2(Math.max((uniforms.roughness.value ** 2) * envSize / (Math.PI / 2), 1)),
    bind({ env, envSize, envMean }) {
      uniforms.envMap.value = env;
      uniforms.envSize.value = envSize;
      uniforms.envMean.value = envMean;
    },
    /** While a stone's probe is drawn: the stone's sphere (centre, radius: world) and its colour. */
    occlude(centre, radius, tint) {
      uniforms.occluder.value.set(centre?.x ?? 0, centre?.y ?? 0, centre?.z ?? 0, centre ? radius : 0);
      if (tint) uniforms.occluderTint.value.copy(tint);
    },
    /** While a stone's probe that finds where its rays meet the metal is drawn (./gems.js): the
     * metal's reflectance at normal incidence, not what it mirrors from the stone's centre. */
    probeReflectance(on) {
      uniforms.probeReflectance.value = on ? 1 : 0;
    },
  };
}

/** What a stone's probe stores of the parts behind it: each surface's distance from the probe's
 * centre (the camera drawing it), 0 where nothing is, and (`reflective`, a metal) its normal
 * facing the centre in the other three channels (zero for a part that is not a mirror). */
export function probeDistanceMaterial(reflective = false) {
  const fragment = /* glsl */ `
${PART_FRAGMENT}void main() {
  outColor = vec4(length(vWorldPos - cameraPosition), ${reflective ? 'facingNormal()' : 'vec3(0.0)'});
}
`;
  return partMaterial(`jm_probe_distance${reflective ? '_reflective' : ''}`, fragment, {}, { side: THREE.DoubleSide });
}

/** An opaque part (jm_colour_opaque): its base colour under a soft light from above and front. */
export function opaqueMaterial(gltfMaterial) {
  const base = gltfMaterial.color ? [gltfMaterial.color.r, gltfMaterial.color.g, gltfMaterial.color.b] : [0.8, 0.8, 0.8];
  const uniforms = { baseColour: { value: new THREE.Vector3(...base) } };
  const fragment = /* glsl */ `
${PART_FRAGMENT}uniform vec3 baseColour;
void main() {
  vec3 N = facingNormal();
  float light = 0.35 + 0.45 * max(dot(N, normalize(vec3(0.3, 0.8, 0.6))), 0.0) + 0.2 * max(N.z, 0.0);
  outColor = vec4(baseColour * light, 1.0);
}
`;
  return { material: partMaterial(`jm_colour_opaque:${gltfMaterial.name}`, fragment, uniforms, gltfMaterial), note: null, bind() {} };
}

/**
 * An image-based jewel (jm_image_based, paper section 2). With the captures' strip and their
 * cameras (pass graph 1.1.1: inputs `captures`, `capture_depth`, params `camera`, `capture_layout`): the paper's
 * projective lookups through the hull (./imagebased.js). Without them (an older export): the
 * per-view atlas strip on the hull's own texture coordinates, as follows: the vertex stage finds the view angle
 * of the camera in the object's frame (as the Blender node group "JM Image-Based": the capture
 * convention turns the jewel by +a about its up axis, the camera looking from its -Y, Blender's
 * frame; the glTF frame's -Z), the two captures just below and above it and their tiles' texture
 * coordinates in the strip; the fragment stage blends them (nearest, linear, or the paper's
 * Bezier with a steepness from the grey-level difference) and takes the strip's alpha (the views'
 * silhouettes, blended alike) as coverage. The captures hold the lighting: no environment.
 */
export function imageBasedMaterial(params, strip, { captures = null, depth = null } = {}) {
  let why = null;
  if (captures) {
    why = captureCameraProblem(params);
    if (!why) return projectiveImageBasedMaterial(params, captures, { depth });
  }
  const made = atlasImageBasedMaterial(params, strip);
  if (why) made.note = `jm_image_based: ${why} expected; drawn from the view strip instead`;
  return made;
}

function atlasImageBasedMaterial(params, strip) {
  const angles = params.capture_angles;
  const N = angles.length;
  const layout = params.layout || { cols: 1, rows: 1 };
  const uniforms = {
    strip: { value: strip },
    angles: { value: angles.map(Number) },
    cols: { value: Number(layout.cols) },
    rows: { value: Number(layout.rows) },
    mode: { value: { nearest: 0, linear: 1, bezier: 2 }[params.blend] },
    steepness: { value: Number(params.steepness ?? 4) },
  };
  const vertex = /* glsl */ `
uniform float angles[N_ANGLES];
uniform float cols;
uniform float rows;
out vec2 vUv0;
out vec2 vUv1;
out float vT;
out float vAngle;
out vec3 vWorldPos;
vec2 tileUv(float k, vec2 uvg) {
  float col = floor(mod(k, cols));
  float row = floor(k / cols);
  return vec2((col + uvg.x) / cols, (row + uvg.y) / rows);
}
void main() {
  vec4 wp = modelMatrix * vec4(position, 1.0);
  vWorldPos = wp.xyz;
  gl_Position = projectionMatrix * viewMatrix * wp;
  // the camera in the object's frame (glTF axes; Blender's x = x, y = -z)
  vec3 cam = (inverse(modelMatrix) * vec4(cameraPosition, 1.0)).xyz;
  float theta = degrees(atan(1e-20 - cam.x, cam.z)); // SwiftShader: NaN for y exactly 0
  float c = clamp(theta, angles[0], angles[N_ANGLES - 1]);
  float f = 0.0;
  float af = angles[0];
  float ac = angles[N_ANGLES > 1 ? 1 : 0];
  for (int i = 1; i < N_ANGLES - 1; i++) {
    float gi = c > angles[i] - 1e-4 ? 1.0 : 0.0;
    f += gi;
    af += gi * (angles[i] - angles[i - 1]);
    ac += gi * (angles[i + 1] - angles[i]);
  }
  float t = N_ANGLES > 1 ? clamp((c - af) / max(ac - af, 1e-6), 0.0, 1.0) : 0.0;
  float kc = N_ANGLES > 1 ? f + 1.0 : 0.0;
  vUv0 = tileUv(f, uv);
  vUv1 = tileUv(kc, uv);
  vT = t;
  vAngle = c;
}
`;
  const fragment = /* glsl */ `
precision highp float;
in vec2 vUv0;
in vec2 vUv1;
in float vT;
in float vAngle;
in vec3 vWorldPos;
out vec4 outColor;
uniform sampler2D strip;
uniform int mode;
uniform float steepness;
${COLOUR}
void main() {
  vec4 a = texture(strip, vUv0);
  vec4 b = texture(strip, vUv1);
  float t = vT;
  float w;
  if (mode == 0) {
    w = t > 0.5 - 1e-7 ? 1.0 : 0.0;
  } else if (mode == 1) {
    w = t;
  } else {
    float s = clamp(steepness * abs(lum709(a.rgb - b.rgb)), 0.0, 1.0);
    float k = (1.0 - s) / 3.0;
    float u = 1.0 - t;
    w = 3.0 * k * t * u * u + 3.0 * (1.0 - k) * t * t * u + t * t * t;
  }
  w = clamp(w, 0.0, 1.0);
  vec3 colour = mix(a.rgb, b.rgb, w);
  float alpha = clamp(mix(a.a, b.a, w), 0.0, 1.0);
  outColor = vec4(colour * alpha, alpha);
}
`;
  const material = imageBasedShader(vertex, fragment, uniforms, N);
  return { material, note: null, bind() {} };
}
