// SPDX-License-Identifier: GPL-3.0-or-later
// Studio renders: a jewel alone, no video, in a constant or an equirectangular environment,
// seen from a yaw and a pitch (plain math: the camera, the jewel's pose, what docs/runtime.md
// says of them; the Blender reference, jewel_mirror.preview.studio, builds the same).
//
// The world is the jewel's own frame (Blender's axes for a modelled jewel: Z up, its front
// towards -Y). The camera looks at the centre of the jewel's bounds from yaw degrees about +Z
// (0: from the front, -Y; counter-clockwise seen from above) and pitch degrees above the horizon
// (90: from above, a loose stone face up), at a distance that frames the bounds (or the one
// given), with a horizontal field of view of `fov` degrees and square pixels centred.

/** Camera-to-world rotation (columns: right, up, back) of the orbit camera. */
export function orbitRotation(yawDeg, pitchDeg) {
  const y = (yawDeg * Math.PI) / 180;
  const p = (-pitchDeg * Math.PI) / 180;
  const Rz = [[Math.cos(y), -Math.sin(y), 0], [Math.sin(y), Math.cos(y), 0], [0, 0, 1]];
  const Rx = [[1, 0, 0], [0, Math.cos(p), -Math.sin(p)], [0, Math.sin(p), Math.cos(p)]];
  const M0 = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]; // right +X, up +Z, back -Y (columns)
  return mul(mul(Rz, Rx), M0);
}

function mul(A, B) {
  return A.map((row) => [0, 1, 2].map((j) => row[0] * B[0][j] + row[1] * B[1][j] + row[2] * B[2][j]));
}

/**
 * The studio camera for a jewel whose bounds are `min`, `max` (its frame, metres): {K, pose,
 * camToWorld, position, distance}. `pose` places the jewel's frame in the camera's (GL axes),
 * the form anchorPose gives.
 */
export function studioCamera({ yaw = 0, pitch = 0, distanceMm = null, fov = 30 }, [W, H], min, max) {
  const fx = W / (2 * Math.tan((fov * Math.PI) / 360));
  const K = [[fx, 0, (W - 1) / 2], [0, fx, (H - 1) / 2], [0, 0, 1]];
  const centre = [0, 1, 2].map((k) => (min[k] + max[k]) / 2);
  const radius = Math.max(Math.hypot(max[0] - min[0], max[1] - min[1], max[2] - min[2]) / 2, 1e-5);
  const half = Math.atan(Math.min(W, H) / (2 * fx));
  const distance = distanceMm != null ? distanceMm / 1000 : (1.1 * radius) / Math.sin(half);
  const M = orbitRotation(yaw, pitch);
  const back = [M[0][2], M[1][2], M[2][2]];
  const position = centre.map((c, k) => c + distance * back[k]);
  // world -> camera: M^T (x - position)
  const R = [0, 1, 2].map((i) => [M[0][i], M[1][i], M[2][i]]);
  const t = R.map((row) => -(row[0] * position[0] + row[1] * position[1] + row[2] * position[2]));
  return { K, pose: { position: t, rotation: R }, camToWorld: M, position, distance, radius };
}

/** 'R,G,B' (linear radiance) -> [r, g, b], or null for an image. */
export function constantColour(text) {
  const parts = String(text).split(',').map(Number);
  return parts.length === 3 && parts.every((x) => Number.isFinite(x) && x >= 0) ? parts : null;
}
