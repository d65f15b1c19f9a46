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
