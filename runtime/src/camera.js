// SPDX-License-Identifier: GPL-3.0-or-later
// The mirror camera and the jewels' poses, from ANCHORS.json (plain math, no three.js).
//
// Conventions (the same as the Blender preview's, docs/anchors.md):
// * ANCHORS.json holds pixels of the video as recorded; the mirror shows it flipped, so an anchor
//   x becomes (W - 1) - x, the principal point likewise, the skew changes sign and rotations are
//   conjugated by the reflection F = diag(-1, 1, 1). Nothing else flips.
// * Pixel coordinates: the centre of the top-left pixel is (0, 0), x right, y down.
// * Camera axes: OpenCV (x right, y down, z forward) become the GL camera's (x right, y up,
//   z backward) by C = diag(1, -1, -1). The camera sits at the origin of the world; a jewel's
//   anchor frame at rest is the camera's (the cloth's normal points back at the camera).
// * A cloth anchor lies on its pixel's ray at the jewel's distance; a rigid anchor at its
//   tracked position_mm.

/** Fraction of the tracked region's width the jewel's larger side spans (the preview's FILL). */
export const FILL = 0.5;

/** The camera matrix of the mirrored video. */
export function mirroredK(doc, mirror = true) {
  const K = doc.intrinsics.map((row) => row.slice());
  if (mirror) {
    const W = doc.frame_size[0];
    K[0][2] = (W - 1) - K[0][2];
    K[0][1] = -K[0][1];
  }
  return K;
}

/** K for pictures scaled by (sx, sy): pixel centres stay pixel centres. */
export function scaleK(K, sx, sy) {
  return [
    [K[0][0] * sx, K[0][1] * sx, (K[0][2] + 0.5) * sx - 0.5],
    [0, K[1][1] * sy, (K[1][2] + 0.5) * sy - 0.5],
    [0, 0, 1],
  ];
}

/** A point in video pixels (centre convention) at another picture size. */
export function scalePixel([x, y], sx, sy) {
  return [(x + 0.5) * sx - 0.5, (y + 0.5) * sy - 0.5];
}

/**
 * The GL projection of camera matrix K for a W x H picture, row-major 4x4 (x_clip from camera
 * space x right, y up, z backward): a point projecting to pixel (u, v) by K lands on the centre
 * of that pixel.
 */
export function projectionFromK(K, W, H, near, far) {
  const [[fx, s, cx], [, fy, cy]] = K;
  return [
    2 * fx / W, -2 * s / W, 1 - 2 * (cx + 0.5) / W, 0,
    0, 2 * fy / H, 2 * (cy + 0.5) / H - 1, 0,
    0, 0, -(far + near) / (far - near), -2 * far * near / (far - near),
    0, 0, -1, 0,
  ];
}

/** Pixel (u, v) of a camera-space point (GL axes) by K, or null behind the camera. */
export function projectPoint(K, p) {
  const z = -p[2];
  if (!(z > 1e-9)) return null;
  const xc = p[0] / z;
  const yc = -p[1] / z;
  return [K[0][0] * xc + K[0][1] * yc + K[0][2], K[1][1] * yc + K[1][2]];
}

function solve3(A, b) {
  const [a, bb, c] = A[0];
  const [d, e, f] = A[1];
  const [g, h, i] = A[2];
  const det = a * (e * i - f * h) - bb * (d * i - f * g) + c * (d * h - e * g);
  const inv = [
    [(e * i - f * h) / det, (c * h - bb * i) / det, (bb * f - c * e) / det],
    [(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det],
    [(d * h - e * g) / det, (bb * g - a * h) / det, (a * e - bb * d) / det],
  ];
  return inv.map((row) => row[0] * b[0] + row[1] * b[1] + row[2] * b[2]);
}

const F = [-1, 1, 1];
const C = [1, -1, -1];

/**
 * The pose of an anchor record in the GL camera's axes: {position: [x, y, z] (metres),
 * rotation: row-major 3x3}. `distance`: depth of a cloth anchor (metres).
 */
export function anchorPose(rec, doc, distance, mirror = true) {
  const K = mirroredK(doc, mirror);
  let [x, y] = rec.anchor;
  if (mirror) x = (doc.frame_size[0] - 1) - x;
  let X;
  if (rec.position_mm != null) {
    X = rec.position_mm.map((v) => v / 1000);
    if (mirror) X[0] = -X[0];
  } else {
    const ray = solve3(K, [x, y, 1]);
    const n = Math.hypot(ray[0], ray[1], ray[2]);
    X = ray.map((v) => distance * v / n);
  }
  let R = rec.rotation?.matrix ?? [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  if (mirror) R = R.map((row, i) => row.map((v, j) => F[i] * v * F[j]));
  return {
    position: X.map((v, i) => C[i] * v),
    rotation: R.map((row, i) => row.map((v, j) => C[i] * v * C[j])),
  };
}

/**
 * The depth (metres) at which a jewel whose larger side (x or y in its anchor frame) is `size`
 * metres spans FILL of the tracked region's width, as the preview places it.
 */
export function jewelDistance(size, doc, fill = FILL) {
  const fx = doc.intrinsics[0][0];
  const regionW = doc.region ? doc.region[2] - doc.region[0] : doc.frame_size[0] / 3;
  return fx * Math.max(size, 1e-4) / Math.max(fill * regionW, 1);
}

/** Camera-space corners of a box (8 points, anchor frame) under a pose. */
export function transformCorners(corners, pose) {
  const { position: t, rotation: R } = pose;
  return corners.map(([x, y, z]) => [
    R[0][0] * x + R[0][1] * y + R[0][2] * z + t[0],
    R[1][0] * x + R[1][1] * y + R[1][2] * z + t[1],
    R[2][0] * x + R[2][1] * y + R[2][2] * z + t[2],
  ]);
}

/**
 * The pixel box [x0, y0, x1, y1] (inclusive-exclusive, clamped to the picture) that the
 * camera-space points cover, grown by `margin` pixels; null when nothing of it is in the
 * picture. A point behind the camera makes the box the whole picture (clipped by the GPU).
 */
export function screenBox(K, points, W, H, margin = 0) {
  let x0 = Infinity; let y0 = Infinity; let x1 = -Infinity; let y1 = -Infinity;
  for (const p of points) {
    const uv = projectPoint(K, p);
    if (uv === null) {
      if (points.every((q) => -q[2] <= 1e-9)) return null;
      return [0, 0, W, H];
    }
    x0 = Math.min(x0, uv[0]); x1 = Math.max(x1, uv[0]);
    y0 = Math.min(y0, uv[1]); y1 = Math.max(y1, uv[1]);
  }
  const box = [Math.floor(x0 - margin), Math.floor(y0 - margin), Math.ceil(x1 + margin) + 1, Math.ceil(y1 + margin) + 1];
  return clipBox(box, W, H);
}

/** [x0, y0, x1, y1]: the extent of the points' pixels (centre convention), or null. */
export function projectedExtent(K, points) {
  const uv = points.map((p) => projectPoint(K, p));
  if (uv.some((q) => q === null)) return null;
  return [Math.min(...uv.map((q) => q[0])), Math.min(...uv.map((q) => q[1])),
    Math.max(...uv.map((q) => q[0])), Math.max(...uv.map((q) => q[1]))];
}

export function clipBox(box, W, H) {
  if (!box) return null;
  const b = [Math.max(0, box[0]), Math.max(0, box[1]), Math.min(W, box[2]), Math.min(H, box[3])];
  return b[2] > b[0] && b[3] > b[1] ? b : null;
}

export function growBox(box, by, W, H) {
  return box ? clipBox([box[0] - by, box[1] - by, box[2] + by, box[3] + by], W, H) : null;
}

export function unionBox(a, b) {
  if (!a) return b;
  if (!b) return a;
  return [Math.min(a[0], b[0]), Math.min(a[1], b[1]), Math.max(a[2], b[2]), Math.max(a[3], b[3])];
}

/** The 8 corners of an axis-aligned box [min, max]. */
export function boxCorners(min, max) {
  const out = [];
  for (const x of [min[0], max[0]]) for (const y of [min[1], max[1]]) for (const z of [min[2], max[2]]) out.push([x, y, z]);
  return out;
}
