// SPDX-License-Identifier: GPL-3.0-or-later
// The runtime's GLSL evaluated on the GPU, for tests: `body` defines `vec4 probe(float i)`, run
// for i = 0 .. count - 1 with the shared chunks (Fresnel, colour) in scope; the values come
// back as floats (RGBA32F). Checks of a shader's functions against their physics need no picture.
import * as THREE from 'three';
import { COLOUR, FRESNEL, SCREEN_VERTEX } from './glsl.js';

export function probeGlsl(body, count) {
  const canvas = document.createElement('canvas');
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: false });
  try {
    const target = new THREE.WebGLRenderTarget(count, 1, { type: THREE.FloatType, depthBuffer: false });
    const material = new THREE.ShaderMaterial({
      glslVersion: THREE.GLSL3,
      vertexShader: SCREEN_VERTEX,
      fragmentShader: `precision highp float;\nout vec4 outColor;\n${FRESNEL}\n${COLOUR}\n${body}\nvoid main() { outColor = probe(floor(gl_FragCoord.x)); }`,
      depthTest: false,
    });
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.Float32BufferAttribute([-1, -1, 0, 3, -1, 0, -1, 3, 0], 3));
    const mesh = new THREE.Mesh(geometry, material);
    mesh.frustumCulled = false;
    renderer.setRenderTarget(target);
    renderer.render(mesh, new THREE.OrthographicCamera(-1, 1, 1, -1, 0, 1));
    const out = new Float32Array(count * 4);
    renderer.readRenderTargetPixels(target, 0, 0, count, 1, out);
    target.dispose();
    return Array.from(out);
  } finally {
    renderer.dispose();
  }
}
