// SPDX-License-Identifier: GPL-3.0-or-later
// GLSL shared by the runtime's shaders (GLSL ES 3.00, WebGL 2).

/**
 * Vertex stage of every drawn part: world (= camera) position and normal, instancing aware. The
 * normal is transformed by the inverse transpose only where a part is scaled unevenly
 * (NONUNIFORM_SCALE): a rotation with an even scale keeps normals normal.
 */
export const PART_VERTEX = /* glsl */ `
out vec3 vWorldPos;
out vec3 vWorldNormal;
out vec2 vUv;
void main() {
  // matrix times vector throughout (a matrix product per vertex costs a software renderer)
#ifdef USE_INSTANCING
  vec4 wp = modelMatrix * (instanceMatrix * vec4(position, 1.0));
#ifdef NONUNIFORM_SCALE
  vWorldNormal = normalize(transpose(inverse(mat3(modelMatrix) * mat3(instanceMatrix))) * normal);
#else
  vWorldNormal = normalize(mat3(modelMatrix) * (mat3(instanceMatrix) * normal));
#endif
#else
  vec4 wp = modelMatrix * vec4(position, 1.0);
#ifdef NONUNIFORM_SCALE
  vWorldNormal = normalize(transpose(inverse(mat3(modelMatrix))) * normal);
#else
  vWorldNormal = normalize(mat3(modelMatrix) * normal);
#endif
#endif
  vWorldPos = wp.xyz;
  vUv = uv;
  gl_Position = projectionMatrix * (viewMatrix * wp);
}
`;

/** What the fragment stage of a drawn part receives and writes; its view geometry. */
export const PART_FRAGMENT = /* glsl */ `
precision highp float;
in vec3 vWorldPos;
in vec3 vWorldNormal;
in vec2 vUv;
out vec4 outColor;
vec3 toCamera() { return normalize(cameraPosition - vWorldPos); }  // the mirror's camera sits at the origin; a stone's probe at the stone
vec3 facingNormal() { vec3 N = normalize(vWorldNormal); return gl_FrontFacing ? N : -N; }
`;

/** Colour helpers: exact sRGB transfer, Rec. 709 luminance. */
export const COLOUR = /* glsl */ `
vec3 srgbToLinear(vec3 c) {
  return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), step(vec3(0.04045), c));
}
vec3 linearToSrgb(vec3 c) {
  c = clamp(c, 0.0, 1.0);
  return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
float lum709(vec3 c) { return dot(c, vec3(0.2126, 0.7152, 0.0722)); }
`;

/** Exact Fresnel reflectance: a conductor n + ik (per channel) and a dielectric, seen from air. */
export const FRESNEL = /* glsl */ `
vec3 fresnelConductor(float cosi, vec3 eta, vec3 k) {
  cosi = clamp(cosi, 0.0, 1.0);
  float c2 = cosi * cosi;
  float s2 = 1.0 - c2;
  vec3 eta2 = eta * eta;
  vec3 k2 = k * k;
  vec3 t0 = eta2 - k2 - s2;
  vec3 a2b2 = sqrt(max(t0 * t0 + 4.0 * eta2 * k2, 0.0));
  vec3 t1 = a2b2 + c2;
  vec3 a = sqrt(max(0.5 * (a2b2 + t0), 0.0));
  vec3 t2 = 2.0 * cosi * a;
  vec3 rs = (t1 - t2) / max(t1 + t2, 1e-9);
  vec3 t3 = c2 * a2b2 + s2 * s2;
  vec3 t4 = t2 * s2;
  vec3 rp = rs * (t3 - t4) / max(t3 + t4, 1e-9);
  return clamp(0.5 * (rp + rs), 0.0, 1.0);
}
float fresnelDielectric(float cosi, float eta) {
  cosi = clamp(cosi, 0.0, 1.0);
  float s2t = (1.0 - cosi * cosi) / (eta * eta);
  if (s2t >= 1.0) return 1.0;
  float cost = sqrt(1.0 - s2t);
  float rs = (cosi - eta * cost) / (cosi + eta * cost);
  float rp = (eta * cosi - cost) / (eta * cosi + cost);
  return 0.5 * (rs * rs + rp * rp);
}
`;

/** Fullscreen triangle: the vertex stage of every screen pass. */
export const SCREEN_VERTEX = /* glsl */ `
void main() { gl_Position = vec4(position.xy, 0.0, 1.0); }
`;
