// SPDX-License-Identifier: GPL-3.0-or-later
// The runtime mirror's Blender-free modules under node, for the tests to compare with the
// Python implementation: reads one JSON request on stdin, writes the answers on stdout.
//   {"align": [{doc, fps, frames}], "poses": [{rec, doc, distance}], "graphs": [doc],
//    "anchors": [doc], "projections": [{K, W, H, near, far, points}]}
import { alignAnchors, readAnchors, readPassGraph } from '../../runtime/src/formats.js';
import { anchorPose, projectionFromK } from '../../runtime/src/camera.js';

const chunks = [];
for await (const c of process.stdin) chunks.push(c);
const req = JSON.parse(Buffer.concat(chunks).toString('utf8'));
const attempt = (f) => {
  try {
    return { value: f() };
  } catch (e) {
    return { error: e.message, field: e.field ?? null };
  }
};
const project = ({ K, W, H, near, far, points }) => {
  const P = projectionFromK(K, W, H, near, far);
  return points.map(([x, y, z]) => {
    const c = [0, 1, 2, 3].map((r) => P[4 * r] * x + P[4 * r + 1] * y + P[4 * r + 2] * z + P[4 * r + 3]);
    return [((c[0] / c[3]) * 0.5 + 0.5) * W - 0.5, (0.5 - (c[1] / c[3]) * 0.5) * H - 0.5];
  });
};
const out = {
  align: (req.align || []).map(({ doc, fps, frames }) => attempt(() => alignAnchors(doc, fps, frames, 'a.json'))),
  poses: (req.poses || []).map(({ rec, doc, distance }) => anchorPose(rec, doc, distance)),
  graphs: (req.graphs || []).map((doc) => attempt(() => { readPassGraph(doc, 'g.json'); return 'ok'; })),
  anchors: (req.anchors || []).map((doc) => attempt(() => { readAnchors(doc, 'a.json'); return 'ok'; })),
  projections: (req.projections || []).map(project),
};
process.stdout.write(JSON.stringify(out));
