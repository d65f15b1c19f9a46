// SPDX-License-Identifier: GPL-3.0-or-later
// A jewel's export, loaded: NAME.glb through three.js's GLTFLoader, the pass graph beside it
// (the name the glb's extras give), and the static textures the graph reads (fixed environment
// shots, an image-based jewel's view strip). docs/export.md says what the runtime reads.
//
// Frames: the glTF holds the jewel's model frame (Blender Z up, exported +Y up). Worn in the
// mirror, a modelled jewel's Blender axes are its anchor's (its front, +Z, towards the camera at
// rest): the glTF scene is turned by Rx(+90 deg) back to Blender's axes. An image-based jewel's
// reconstruction stands as the turntable camera saw it, turned by Rx(-90 deg) in Blender's
// axes, which is its glTF frame: no turn. The glTF's top node's own transform is ignored (the
// preview puts the jewel's root at its anchor).
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { boxCorners } from './camera.js';
import { exportInfo, glbJson, MirrorInputError, parseJson, readPassGraph } from './formats.js';

/** Turn of a modelled jewel's glTF scene into its anchor frame (Blender's axes). */
const MODELLED_FRAME = new THREE.Matrix4().makeRotationX(Math.PI / 2);

/**
 * A direction in which the half-spaces n . x <= d leave the polytope open (no plane faces it),
 * or null: checked on 2000 directions spread over the sphere and along every plane's normal.
 */
export function unboundedDirection(planes) {
  const dirs = [];
  const n = 2000;
  for (let i = 0; i < n; i++) { // a Fibonacci sphere
    const z = 1 - (2 * i + 1) / n;
    const r = Math.sqrt(1 - z * z);
    const a = i * Math.PI * (3 - Math.sqrt(5));
    dirs.push([r * Math.cos(a), r * Math.sin(a), z]);
  }
  for (const p of planes) dirs.push([-p[0], -p[1], -p[2]]);
  for (const d of dirs) {
    if (!planes.some((p) => p[0] * d[0] + p[1] * d[1] + p[2] * d[2] > 1e-3)) return d;
  }
  return null;
}

/** The folder URL of a file URL (with its trailing slash). */
export function baseOf(url) {
  const u = String(url);
  const q = u.split('?')[0];
  return q.slice(0, q.lastIndexOf('/') + 1);
}

export function fileName(url) {
  return decodeURIComponent(String(url).split('?')[0].split('/').pop());
}

/**
 * Load a jewel's export from `url` (NAME.glb). `fetchBytes(url, label)` returns an ArrayBuffer
 * or throws MirrorInputError naming the file; `resolve(name, base)` the URL of a file beside the
 * glb (a dropped folder maps names to object URLs).
 */
export async function loadJewel(url, { fetchBytes, resolve = (name, base) => base + name, label = fileName(url) }) {
  const bytes = await fetchBytes(url, label);
  const json = glbJson(bytes, label);
  const info = exportInfo(json, label);
  const base = baseOf(url);
  const graphUrl = resolve(info.passgraph, base);
  let graphText;
  try {
    graphText = new TextDecoder().decode(await fetchBytes(graphUrl, info.passgraph));
  } catch (e) {
    if (e instanceof MirrorInputError && e.field === '(file)') {
      throw new MirrorInputError(label, 'extras.jewel_mirror.passgraph', info.passgraph,
        'its pass graph beside it (an export writes NAME.glb and NAME.passgraph.json together)');
    }
    throw e;
  }
  const graph = readPassGraph(parseJson(graphText, info.passgraph), info.passgraph);
  const gltf = await new Promise((ok, fail) => new GLTFLoader().parse(bytes, base, ok, (e) => fail(
    new MirrorInputError(label, '(file)', String(e?.message ?? e), 'a glTF that three.js\'s GLTFLoader reads'))));
  const jewel = new Jewel(url, label, info, graph, gltf, resolve, base);
  await jewel.loadTextures(fetchBytes);
  return jewel;
}

export class Jewel {
  constructor(url, file, info, graph, gltf, resolve, base) {
    this.url = url;
    this.file = file;
    this.info = info;
    this.name = info.jewel || graph.branches?.[0]?.jewels?.[0] || file;
    this.graph = graph;
    this.gltf = gltf;
    this.resolve = resolve;
    this.base = base;
    this.textures = new Map();
    this.notes = [];
    this.frame = info.kind === 'image_based' ? new THREE.Matrix4() : MODELLED_FRAME.clone();
    // the top nodes at the anchor: their own transforms are not the wearer's
    for (const top of gltf.scene.children) {
      top.position.set(0, 0, 0);
      top.quaternion.identity();
      top.scale.set(1, 1, 1);
    }
    gltf.scene.updateMatrixWorld(true);
    this.nodes = new Map();
    gltf.scene.traverse((o) => {
      const id = o.userData?.jewel_mirror?.id;
      if (id) this.nodes.set(id, o);
    });
    this.shading = new Map(graph.nodes.map((n) => [n.id, n.shading]));
    for (const n of graph.nodes) {
      if (!this.nodes.has(n.id)) {
        throw new MirrorInputError(file, 'nodes', n.id, `a glTF node with extras.jewel_mirror.id '${n.id}' (the pass graph draws it)`);
      }
    }
    const box = new THREE.Box3();
    for (const part of this.meshesOf([...this.nodes.keys()])) box.union(part.box);
    this.bounds = box;
    /** The larger side of the jewel in its anchor frame's x and y (the preview's size). */
    this.size = box.isEmpty() ? 1e-4 : Math.max(box.max.x - box.min.x, box.max.y - box.min.y, 1e-4);
  }

  /**
   * The meshes that draw these node ids (a node's own mesh, or its primitives), each with its
   * matrix in the anchor frame and its box there: [{id, mesh, matrix, box}].
   */
  meshesOf(ids) {
    const out = [];
    for (const id of ids) {
      const node = this.nodes.get(id);
      if (!node) continue;
      const meshes = node.isMesh ? [node] : node.children.filter((c) => c.isMesh && !c.userData?.jewel_mirror);
      for (const mesh of meshes) {
        const matrix = this.frame.clone().multiply(mesh.matrixWorld);
        if (!mesh.geometry.boundingBox) mesh.geometry.computeBoundingBox();
        const box = mesh.geometry.boundingBox.clone().applyMatrix4(matrix);
        out.push({ id, mesh, matrix, box });
      }
    }
    return out;
  }

  /**
   * The facet planes of a stone mesh from its glTF mesh's extras (docs/export.md), checked
   * against its triangles: {planes} ([[nx, ny, nz, d]], the mesh's frame), or {planes: null,
   * why} when the export gives none (not convex, a designer's own mesh, an older export). Planes
   * that do not bound the triangles are a mistake in the file, named.
   */
  planesOf(mesh) {
    const index = this.gltf.parser.associations.get(mesh)?.meshes;
    const def = this.gltf.parser.json.meshes?.[index];
    const info = def?.extras?.jewel_mirror;
    const where = `meshes[${index}] (${def?.name ?? mesh.name}).extras.jewel_mirror.planes`;
    if (!info || !('planes' in info)) return { planes: null, why: 'the export gives no facet planes' };
    if (info.planes === null) return { planes: null, why: info.planes_refused || 'no facet planes' };
    const planes = info.planes;
    if (!Array.isArray(planes) || planes.length < 4 || !planes.every((p) => Array.isArray(p) && p.length === 4 && p.every(Number.isFinite))) {
      throw new MirrorInputError(this.file, where, Array.isArray(planes) ? `${planes.length} planes` : planes,
        'at least four planes [nx, ny, nz, d] that bound the stone');
    }
    for (const [k, p] of planes.entries()) {
      if (Math.abs(Math.hypot(p[0], p[1], p[2]) - 1) > 1e-4) {
        throw new MirrorInputError(this.file, `${where}[${k}]`, p, 'a unit normal and an offset');
      }
    }
    const pos = mesh.geometry.attributes.position;
    const box = mesh.geometry.boundingBox ?? (mesh.geometry.computeBoundingBox(), mesh.geometry.boundingBox);
    const tol = 1e-4 * Math.max(box.max.x - box.min.x, box.max.y - box.min.y, box.max.z - box.min.z, 1e-9);
    let worst = 0;
    for (let i = 0; i < pos.count; i++) {
      const x = pos.getX(i); const y = pos.getY(i); const z = pos.getZ(i);
      for (const p of planes) worst = Math.max(worst, p[0] * x + p[1] * y + p[2] * z - p[3]);
    }
    if (worst > tol) {
      throw new MirrorInputError(this.file, where, `a vertex ${worst.toExponential(2)} m outside a plane`,
        "planes that bound the stone's triangles (its facets)");
    }
    const open = unboundedDirection(planes);
    if (open) {
      throw new MirrorInputError(this.file, where, `open towards ${open.map((x) => x.toFixed(2)).join(', ')}`,
        'planes that bound a volume (a ray inside leaves through one of them)');
    }
    // every triangle on one of the planes (its facet)
    const order = mesh.geometry.index;
    const tri = (k, c) => (order ? order.getX(3 * k + c) : 3 * k + c);
    for (let k = 0; k < (order ? order.count : pos.count) / 3; k++) {
      const on = planes.some((p) => [0, 1, 2].every((c) => {
        const v = tri(k, c);
        return Math.abs(p[0] * pos.getX(v) + p[1] * pos.getY(v) + p[2] * pos.getZ(v) - p[3]) <= tol;
      }));
      if (!on) {
        throw new MirrorInputError(this.file, where, `triangle ${k} on none of the ${planes.length} planes`,
          "a plane for each facet of the stone's mesh");
      }
    }
    return { planes, why: '' };
  }

  /** The 8 corners (anchor frame) of the box of what these node ids draw. */
  cornersOf(ids) {
    const box = new THREE.Box3();
    for (const part of this.meshesOf(ids)) box.union(part.box);
    return box.isEmpty() ? null : boxCorners(box.min.toArray(), box.max.toArray());
  }

  /** Static textures of the graph: the view strip of an image-based jewel. */
  async loadTextures(fetchBytes) {
    for (const r of this.graph.resources) {
      if (r.kind !== 'texture' || r.id.startsWith('env.shot.')) continue;
      this.textures.set(r.id, await loadImageTexture(this.resolve(r.uri, this.base), r.uri, fetchBytes, `${this.file}: resources[${r.id}].uri`));
    }
  }
}

/**
 * An equirectangular environment: a PNG/JPEG (sRGB, 8 bits) or a radiance HDR (.hdr) or OpenEXR
 * (.exr) image (linear), top row first, wrapping round.
 */
export async function loadEnvironmentMap(url, label, fetchBytes) {
  const kind = label.toLowerCase().split('.').pop();
  let tex;
  if (kind === 'hdr' || kind === 'exr') {
    const bytes = await fetchBytes(url, label);
    const { RGBELoader } = await import('three/addons/loaders/RGBELoader.js');
    const { EXRLoader } = await import('three/addons/loaders/EXRLoader.js');
    const loader = kind === 'hdr' ? new RGBELoader() : new EXRLoader();
    loader.setDataType(THREE.HalfFloatType);
    let data;
    try {
      data = loader.parse(bytes);
    } catch (e) {
      throw new MirrorInputError(label, '(file)', String(e.message || e), `a ${kind.toUpperCase()} image`);
    }
    tex = new THREE.DataTexture(data.data, data.width, data.height, THREE.RGBAFormat, data.type);
    tex.colorSpace = THREE.LinearSRGBColorSpace;
    tex.flipY = false;
    // three.js's EXRLoader gives the bottom row first (its RGBELoader the file's top row): turn it
    const row = data.width * 4;
    const a = data.data;
    const tmp = a.slice(0, row);
    for (let y = 0; kind === 'exr' && y < Math.floor(data.height / 2); y++) {
      const top = y * row;
      const bottom = (data.height - 1 - y) * row;
      tmp.set(a.subarray(top, top + row));
      a.copyWithin(top, bottom, bottom + row);
      a.set(tmp, bottom);
    }
  } else {
    tex = await loadImageTexture(url, label, fetchBytes, 'environment');
  }
  tex.wrapS = THREE.RepeatWrapping;
  tex.wrapT = THREE.ClampToEdgeWrapping;
  tex.minFilter = THREE.LinearFilter;
  tex.magFilter = THREE.LinearFilter;
  tex.generateMipmaps = false;
  tex.needsUpdate = true;
  return tex;
}

/** An 8-bit image as an sRGB texture, top row first (as every picture the runtime reads). */
export async function loadImageTexture(url, label, fetchBytes, field = 'uri') {
  let bytes;
  try {
    bytes = await fetchBytes(url, label);
  } catch (e) {
    if (e instanceof MirrorInputError) throw new MirrorInputError(null, field, label, 'an image file beside the export');
    throw e;
  }
  let bitmap;
  try {
    bitmap = await createImageBitmap(new Blob([bytes]), { imageOrientation: 'from-image', premultiplyAlpha: 'none', colorSpaceConversion: 'none' });
  } catch (e) {
    throw new MirrorInputError(null, field, label, `an image the browser decodes (${e.message})`);
  }
  const tex = new THREE.Texture(bitmap);
  tex.flipY = false;
  tex.colorSpace = THREE.SRGBColorSpace;
  tex.minFilter = THREE.LinearFilter;
  tex.magFilter = THREE.LinearFilter;
  tex.generateMipmaps = false;
  tex.wrapS = tex.wrapT = THREE.ClampToEdgeWrapping;
  tex.needsUpdate = true;
  return tex;
}
