// SPDX-License-Identifier: GPL-3.0-or-later
// The stones' shading (pass graph shaders jm_colour_refractive and
// jm_colour_refractive_dispersive): everything the runtime knows about gems sits behind this one
// module boundary, createStoneMaterial(), so that a physically based gem shader can replace it.
//
// This shading is one refraction, as three.js's transmission is, with exact dielectric Fresnel:
// * the entry reflection of the cube map, weighted by the exact unpolarised Fresnel reflectance
//   at the stone's n (per channel with dispersion);
// * the refracted ray travels the stone's thickness (KHR_materials_volume's thicknessFactor)
//   and shows, at the point where it leaves, the units behind the stone that the pass graph
//   gives as its background inputs (their colour targets, composed back to front), and where
//   they do not cover, the cube map along the refracted direction (its y- face: the mirrored
//   video behind the jewel);
// * Beer-Lambert absorption over that thickness (attenuationColor per attenuationDistance);
// * dispersion (the _dispersive shader): three refractions at the per-channel IORs of the
//   material's extras (iors; else a Cauchy fit through n_D and the B-G spread).
// There are no internal bounces: total internal reflection, which sends most light back out of
// a brilliant's crown, is not modelled here.
import * as THREE from 'three';
import { FRESNEL, PART_FRAGMENT, PART_VERTEX } from './glsl.js';

const FRAUNHOFER_NM = { B: 686.7, D: 589.3, G: 430.8 };
const RGB_NM = [650, 550, 450];

/** Per-channel IORs from n_D and the B-G spread (Cauchy), as the catalogue defines them. */
export function channelIors(nD, spreadBG) {
  const b = spreadBG / (1 / FRAUNHOFER_NM.G ** 2 - 1 / FRAUNHOFER_NM.B ** 2);
  const a = nD - b / FRAUNHOFER_NM.D ** 2;
  return RGB_NM.map((w) => a + b / (w * w));
}

export const MAX_BACKGROUNDS = 8;

/**
 * The material of a stone drawn by a colour pass. `gltfMaterial`: three.js's material from the
 * glTF (MeshPhysicalMaterial: ior, thickness, attenuation), its extras in userData.jewel_mirror;
 * `dispersive`: the pass's shader is the dispersive one; `backgrounds`: how many background
 * inputs the pass gives. Returns {material, note, bind({env, envLod, backgrounds, screen})}.
 */
export function createStoneMaterial(gltfMaterial, { dispersive, backgrounds }) {
  const extras = gltfMaterial.userData?.jewel_mirror ?? {};
  const nD = Number(extras.ior ?? gltfMaterial.ior ?? 1.5);
  let iors = [nD, nD, nD];
  if (dispersive) {
    if (Array.isArray(extras.iors) && extras.iors.length === 3) iors = extras.iors.map(Number);
    else if (extras.dispersion_bg) iors = channelIors(nD, Number(extras.dispersion_bg));
  }
  const count = Math.min(backgrounds, MAX_BACKGROUNDS);
  const att = gltfMaterial.attenuationColor ?? new THREE.Color(1, 1, 1);
  const attDist = Number.isFinite(gltfMaterial.attenuationDistance) && gltfMaterial.attenuationDistance > 0
    ? gltfMaterial.attenuationDistance : Infinity;
  const uniforms = {
    envMap: { value: null },
    iors: { value: new THREE.Vector3(...iors.map((n) => Math.max(n, 1.0))) },
    thickness: { value: Math.max(Number(gltfMaterial.thickness ?? 0.001), 0) },
    // Beer-Lambert: transmittance attColor^(d / attDist) = exp(-sigma d)
    sigma: { value: new THREE.Vector3(...[att.r, att.g, att.b].map((c) => (Number.isFinite(attDist) ? -Math.log(Math.max(c, 1e-6)) / attDist : 0))) },
    backgrounds: { value: new Array(Math.max(count, 1)).fill(null) },
    screen: { value: new THREE.Vector2(1, 1) },
  };
  // back to front (the last input is the nearest): unrolled, sampler arrays take constant indices
  const unrolled = Array.from({ length: count }, (_, k) => count - 1 - k)
    .map((i) => `  acc += (1.0 - acc.a) * texture(backgrounds[${i}], uv);`).join('\n');
  const fragment = /* glsl */ `
${PART_FRAGMENT}uniform mat4 projectionMatrix;
uniform samplerCube envMap;
uniform vec3 iors;
uniform float thickness;
uniform vec3 sigma;
uniform vec2 screen;
#if BACKGROUNDS > 0
uniform sampler2D backgrounds[BACKGROUNDS];
#endif
${FRESNEL}
// what the refracted ray sees where it leaves: the background inputs back to front
// (premultiplied, 'over'), then the cube map where they do not cover
vec3 behind(vec3 P, vec3 T) {
  vec3 exitP = P + T * thickness;
  vec4 clip = projectionMatrix * vec4(exitP, 1.0);
  vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
  vec3 env = textureLod(envMap, T, 0.0).rgb;
  vec4 acc = vec4(0.0);
${unrolled}
  return acc.rgb + (1.0 - acc.a) * env;
}
void main() {
  vec3 V = toCamera();
  vec3 N = facingNormal();
  float c = clamp(dot(N, V), 0.0, 1.0);
  vec3 R = reflect(-V, N);
  vec3 envR = textureLod(envMap, R, 0.0).rgb;
  vec3 absorb = exp(-sigma * thickness);
  vec3 colour;
#ifdef DISPERSIVE
  for (int ch = 0; ch < 3; ch++) {
    float n = iors[ch];
    float F = fresnelDielectric(c, n);
    vec3 T = refract(-V, N, 1.0 / n);
    colour[ch] = F * envR[ch] + (1.0 - F) * behind(vWorldPos, T)[ch] * absorb[ch];
  }
#else
  float n = iors.g;
  float F = fresnelDielectric(c, n);
  vec3 T = refract(-V, N, 1.0 / n);
  colour = F * envR + (1.0 - F) * behind(vWorldPos, T) * absorb;
#endif
  outColor = vec4(colour, 1.0);
}
`;
  const defines = { BACKGROUNDS: count };
  if (dispersive) defines.DISPERSIVE = '';
  const material = new THREE.ShaderMaterial({
    name: `${dispersive ? 'jm_colour_refractive_dispersive' : 'jm_colour_refractive'}:${gltfMaterial.name}`,
    glslVersion: THREE.GLSL3,
    vertexShader: PART_VERTEX,
    fragmentShader: fragment,
    uniforms,
    defines,
    side: gltfMaterial.side ?? THREE.FrontSide,
  });
  const notes = [];
  if (backgrounds > MAX_BACKGROUNDS) notes.push(`${gltfMaterial.name}: ${backgrounds} background inputs, the nearest ${MAX_BACKGROUNDS} refracted`);
  return {
    material,
    note: notes.join('; ') || null,
    bind({ env, backgrounds: textures, screen }) {
      uniforms.envMap.value = env;
      // the nearest (last, front-most) background inputs when there are more than fit
      const kept = (textures || []).slice(-Math.max(count, 1));
      for (let i = 0; i < uniforms.backgrounds.value.length; i++) uniforms.backgrounds.value[i] = kept[i] ?? null;
      uniforms.screen.value.set(screen[0], screen[1]);
    },
  };
}
