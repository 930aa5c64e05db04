// A skeleton's joints (spheres) and bones (open cylinders) as one merged mesh, and its soft shadow (one
// blurred quad under each joint) as another: two draw calls a view however many joints. Instanced meshes
// were three draws a view, and SwiftShader runs an instanced draw once per instance, so a grid of six
// paid ~400 small draws a frame. Each pose is written into buffers made once (no allocation per frame).
import * as THREE from "three";

/** Unit template of a geometry: its positions, normals and triangle indices as flat arrays. */
function template(geometry) {
  return {
    position: geometry.getAttribute("position").array,
    normal: geometry.getAttribute("normal").array,
    index: geometry.getIndex().array,
    count: geometry.getAttribute("position").count,
  };
}

function indexArray(nVertices, nIndices) {
  return nVertices > 65535 ? new Uint32Array(nIndices) : new Uint16Array(nIndices);
}

/** Copies of `t` one after the other, each k-th with its indices offset by k times its vertex count. */
function repeatedIndex(t, copies, into, at, vertexBase) {
  for (let k = 0; k < copies; k++) {
    const off = vertexBase + k * t.count;
    for (let i = 0; i < t.index.length; i++) into[at + k * t.index.length + i] = t.index[i] + off;
  }
}

/** Lambert shading of one vertex: the linear RGB a unit normal (nx, ny, nz) reflects of albedo 1 under a
 * hemisphere light and a directional light, as three.js's MeshLambertMaterial computes it per pixel. */
export function lambertAt(nx, ny, nz, light, out) {
  const w = 0.5 * ny + 0.5; // the hemisphere's sky weight
  const d = Math.max(0, nx * light.dir[0] + ny * light.dir[1] + nz * light.dir[2]) * light.sun;
  for (let c = 0; c < 3; c++) {
    out[c] = ((light.ground[c] + (light.sky[c] - light.ground[c]) * w) * light.hemisphere + light.sunColour[c] * d) / Math.PI;
  }
  return out;
}

export class FigureMesh {
  /** `bones`: [[a, b, side], …]; `colourOf(side)`: a THREE.Color; `sides[j]`: joint j's side. With `light`
   * ({sky, ground, sunColour: linear RGB arrays, hemisphere, sun: intensities, dir: unit vector towards the
   * sun}) the mesh shades its own vertices (Gouraud) for an unlit material: a software renderer then pays
   * for lighting per vertex, not per pixel; without it the material lights the vertex colours. */
  constructor({ nJoints, bones, sides, colourOf, sphere, cylinder, material, jointRadius, boneRadius, light = null }) {
    this.light = light;
    this.shade = [0, 0, 0];
    this.nJ = nJoints;
    this.bones = bones;
    this.jr = jointRadius;
    this.br = boneRadius;
    this.sphere = template(sphere);
    this.cylinder = template(cylinder);
    const nS = this.sphere.count;
    const nC = this.cylinder.count;
    this.boneBase = nJoints * nS; // first vertex of the bones
    const nV = this.boneBase + bones.length * nC;
    const index = indexArray(nV, nJoints * this.sphere.index.length + bones.length * this.cylinder.index.length);
    repeatedIndex(this.sphere, nJoints, index, 0, 0);
    repeatedIndex(this.cylinder, bones.length, index, nJoints * this.sphere.index.length, this.boneBase);
    const colour = new Float32Array(nV * 3);
    for (let j = 0; j < nJoints; j++) {
      const c = colourOf(sides[j]);
      for (let v = 0; v < nS; v++) c.toArray(colour, (j * nS + v) * 3);
    }
    bones.forEach(([, , side], b) => {
      const c = colourOf(side);
      for (let v = 0; v < nC; v++) c.toArray(colour, (this.boneBase + b * nC + v) * 3);
    });
    const geometry = new THREE.BufferGeometry();
    this.position = new THREE.BufferAttribute(new Float32Array(nV * 3), 3).setUsage(THREE.DynamicDrawUsage);
    this.normal = new THREE.BufferAttribute(new Float32Array(nV * 3), 3).setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute("position", this.position);
    geometry.setAttribute("normal", this.normal);
    this.albedo = colour;
    this.colour = new THREE.BufferAttribute(light ? new Float32Array(nV * 3) : colour, 3);
    if (light) this.colour.setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute("color", this.colour);
    geometry.setIndex(new THREE.BufferAttribute(index, 1));
    this.mesh = new THREE.Mesh(geometry, material);
    this.mesh.frustumCulled = false; // the pose moves every frame; the camera always frames it
  }

  /** Write the pose whose joint positions start at `positions[offset]` (x, y, z per joint). */
  setPose(positions, offset) {
    const P = this.position.array;
    const N = this.normal.array;
    const { position: sp, normal: sn, count: nS } = this.sphere;
    const jr = this.jr;
    for (let j = 0; j < this.nJ; j++) {
      const o = offset + j * 3;
      const x = positions[o], y = positions[o + 1], z = positions[o + 2];
      for (let v = 0, w = j * nS * 3; v < nS * 3; v += 3, w += 3) {
        P[w] = x + jr * sp[v];
        P[w + 1] = y + jr * sp[v + 1];
        P[w + 2] = z + jr * sp[v + 2];
        N[w] = sn[v];
        N[w + 1] = sn[v + 1];
        N[w + 2] = sn[v + 2];
      }
    }
    const { position: cp, normal: cn, count: nC } = this.cylinder;
    const br = this.br;
    for (let b = 0; b < this.bones.length; b++) {
      const pa = offset + this.bones[b][0] * 3;
      const pb = offset + this.bones[b][1] * 3;
      let dx = positions[pb] - positions[pa], dy = positions[pb + 1] - positions[pa + 1], dz = positions[pb + 2] - positions[pa + 2];
      const len = Math.hypot(dx, dy, dz);
      if (len > 1e-9) { dx /= len; dy /= len; dz /= len; } else { dx = 0; dy = 1; dz = 0; }
      // a basis (u, d, w) with d along the bone; its twist about d does not show on a cylinder
      let ux, uy, uz;
      if (Math.abs(dx) < 0.9) { ux = 0; uy = dz; uz = -dy; } else { ux = -dz; uy = 0; uz = dx; } // d × x or z × d
      const ul = Math.hypot(ux, uy, uz);
      ux /= ul; uy /= ul; uz /= ul;
      const wx = uy * dz - uz * dy, wy = uz * dx - ux * dz, wz = ux * dy - uy * dx; // u × d
      const mx = (positions[pa] + positions[pb]) / 2, my = (positions[pa + 1] + positions[pb + 1]) / 2,
        mz = (positions[pa + 2] + positions[pb + 2]) / 2;
      for (let v = 0, w = (this.boneBase + b * nC) * 3; v < nC * 3; v += 3, w += 3) {
        const tx = br * cp[v], ty = len * cp[v + 1], tz = br * cp[v + 2];
        P[w] = mx + tx * ux + ty * dx + tz * wx;
        P[w + 1] = my + tx * uy + ty * dy + tz * wy;
        P[w + 2] = mz + tx * uz + ty * dz + tz * wz;
        N[w] = cn[v] * ux + cn[v + 1] * dx + cn[v + 2] * wx;
        N[w + 1] = cn[v] * uy + cn[v + 1] * dy + cn[v + 2] * wy;
        N[w + 2] = cn[v] * uz + cn[v + 1] * dz + cn[v + 2] * wz;
      }
    }
    this.position.needsUpdate = true;
    this.normal.needsUpdate = true;
    if (this.light) this.shadeVertices();
  }

  /** Vertex colour = albedo x Lambert shading at the vertex's normal (the lights are fixed in the world). */
  shadeVertices() {
    const N = this.normal.array;
    const A = this.albedo;
    const C = this.colour.array;
    const s = this.shade;
    for (let i = 0; i < N.length; i += 3) {
      lambertAt(N[i], N[i + 1], N[i + 2], this.light, s);
      C[i] = A[i] * s[0];
      C[i + 1] = A[i + 1] * s[1];
      C[i + 2] = A[i + 2] * s[2];
    }
    this.colour.needsUpdate = true;
  }

  /** Centre of joint j as drawn (read back from the vertex buffer, for tests). */
  jointCentre(j, out = new THREE.Vector3()) {
    const w = j * this.sphere.count * 3;
    const P = this.position.array;
    const t = this.sphere.position;
    return out.set(P[w] - this.jr * t[0], P[w + 1] - this.jr * t[1], P[w + 2] - this.jr * t[2]);
  }
}

/** The soft contact shadow: one textured quad on the floor under each joint, wider for higher joints. */
export class ShadowMesh {
  constructor(nJoints, floor, material) {
    this.nJ = nJoints;
    this.floor = floor;
    const uv = new Float32Array(nJoints * 8);
    const index = indexArray(nJoints * 4, nJoints * 6);
    for (let j = 0; j < nJoints; j++) {
      uv.set([0, 0, 1, 0, 1, 1, 0, 1], j * 8);
      index.set([0, 2, 1, 0, 3, 2].map((i) => i + j * 4), j * 6); // facing up (+y)
    }
    const geometry = new THREE.BufferGeometry();
    this.position = new THREE.BufferAttribute(new Float32Array(nJoints * 12), 3).setUsage(THREE.DynamicDrawUsage);
    geometry.setAttribute("position", this.position);
    geometry.setAttribute("uv", new THREE.BufferAttribute(uv, 2));
    geometry.setIndex(new THREE.BufferAttribute(index, 1));
    this.mesh = new THREE.Mesh(geometry, material);
    this.mesh.frustumCulled = false;
    this.mesh.renderOrder = 1; // after the opaque figure and grid: it blends over them
  }

  setPose(positions, offset) {
    const P = this.position.array;
    const y = this.floor + 0.002;
    for (let j = 0; j < this.nJ; j++) {
      const o = offset + j * 3;
      const h = Math.max(0, positions[o + 1] - this.floor);
      const r = (0.22 + 0.3 * Math.min(h, 1.8)) / 2; // higher parts cast wider, fainter blobs
      const x = positions[o], z = positions[o + 2], w = j * 12;
      P[w] = x - r; P[w + 1] = y; P[w + 2] = z - r;
      P[w + 3] = x + r; P[w + 4] = y; P[w + 5] = z - r;
      P[w + 6] = x + r; P[w + 7] = y; P[w + 8] = z + r;
      P[w + 9] = x - r; P[w + 10] = y; P[w + 11] = z + r;
    }
    this.position.needsUpdate = true;
  }
}
