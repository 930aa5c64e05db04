// One skeleton drawn with three.js: bones as cylinders capped by joint spheres (so they read as
// capsules), left/right/centre colours, a ground grid with a soft shadow, an optional root trace.
// The view knows nothing about time: the controller tells it which frame to show.
import * as THREE from "three";
import data from "./generated/skeletons.json";

export const STYLE = data.style;
export const SKELETONS = data.skeletons;
const DEG = Math.PI / 180;

let gpu = null;
/** {webgl2, software}: software renderers (SwiftShader, llvmpipe) get no MSAA, which costs them most. */
export function gpuInfo() {
  if (gpu) return gpu;
  gpu = { webgl2: false, software: false };
  try {
    const gl = window.WebGL2RenderingContext && document.createElement("canvas").getContext("webgl2");
    if (gl) {
      const ext = gl.getExtension("WEBGL_debug_renderer_info");
      const name = String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
      gpu = { webgl2: true, software: /swiftshader|llvmpipe|software/i.test(name), renderer: name };
      gl.getExtension("WEBGL_lose_context")?.loseContext();
    }
  } catch {
    // no WebGL at all
  }
  return gpu;
}

export function webglAvailable() {
  return gpuInfo().webgl2;
}

/** A ground grid of one-cell segments: long lines reaching behind the camera were dropped by
 * software rasterisers after clipping. */
function gridLines(half, cell, colour) {
  const n = Math.round((2 * half) / cell);
  const pts = [];
  for (let i = 0; i <= n; i++) {
    const u = -half + i * cell;
    for (let k = 0; k < n; k++) {
      const a = -half + k * cell;
      pts.push(u, 0, a, u, 0, a + cell, a, 0, u, a + cell, 0, u);
    }
  }
  const geom = new THREE.BufferGeometry();
  geom.setAttribute("position", new THREE.Float32BufferAttribute(pts, 3));
  return new THREE.LineSegments(geom, new THREE.LineBasicMaterial({ color: colour }));
}

let blobTexture = null;
function softShadowTexture() {
  // a radial falloff: overlapping blobs under the joints and bones make a soft contact shadow
  if (blobTexture) return blobTexture;
  const c = document.createElement("canvas");
  c.width = c.height = 64;
  const g = c.getContext("2d");
  const grad = g.createRadialGradient(32, 32, 0, 32, 32, 32);
  grad.addColorStop(0, "rgba(0,0,0,1)");
  grad.addColorStop(0.5, "rgba(0,0,0,0.45)");
  grad.addColorStop(1, "rgba(0,0,0,0)");
  g.fillStyle = grad;
  g.fillRect(0, 0, 64, 64);
  blobTexture = new THREE.CanvasTexture(c);
  return blobTexture;
}

/** Bones for a clip: the skeleton's table, or (custom skeletons) none, only joints. */
export function bonesFor(skeleton, nJoints) {
  const table = SKELETONS[skeleton];
  if (!table || table.n_joints !== nJoints) return [];
  return table.bones;
}

export function sidesFor(skeleton, nJoints) {
  const table = SKELETONS[skeleton];
  if (!table || table.n_joints !== nJoints) return new Array(nJoints).fill("centre");
  return table.joint_sides;
}

/** Bounding box of every frame: {min, max, floor} in metres. */
export function clipBounds(clip) {
  const min = [Infinity, Infinity, Infinity];
  const max = [-Infinity, -Infinity, -Infinity];
  const p = clip.positions;
  for (let i = 0; i < p.length; i += 3) {
    for (let a = 0; a < 3; a++) {
      if (p[i + a] < min[a]) min[a] = p[i + a];
      if (p[i + a] > max[a]) max[a] = p[i + a];
    }
  }
  return { min, max };
}

/** Half extents of the box to frame: the clip's bounds, padded so a figure standing still is not
 * framed too tightly. */
export function frameHalfFor(bounds) {
  return bounds.max.map((v, a) => Math.max(0.45, (v - bounds.min[a]) / 2 + 0.15));
}

/** Distance along `dir` (unit, target -> camera) at which a box of half extents `half` around the
 * target fits a camera with vertical half-angle `vHalf` and aspect `aspect`. */
export function fitDistance(half, dir, vHalf, aspect) {
  const d = new THREE.Vector3(...dir).normalize();
  const worldUp = Math.abs(d.y) > 0.999 ? new THREE.Vector3(0, 0, 1) : new THREE.Vector3(0, 1, 0);
  const right = new THREE.Vector3().crossVectors(worldUp, d).normalize();
  const up = new THREE.Vector3().crossVectors(d, right);
  const tv = Math.tan(vHalf);
  const th = tv * aspect;
  let dist = 0;
  for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) {
    const c = new THREE.Vector3(sx * half[0], sy * half[1], sz * half[2]);
    const z = c.dot(d);
    dist = Math.max(dist, z + Math.abs(c.dot(right)) / th, z + Math.abs(c.dot(up)) / tv);
  }
  return dist;
}

/** Default camera azimuth for a clip: a three-quarter view from the side the root travels past, so a
 * long walk spreads across the picture instead of into its depth; the fixed default when the root
 * stays put. Azimuth 0 looks from +z (the direction the figure faces at rest). */
export function defaultAzimuth(clip) {
  const n = clip.nFrames;
  const step = clip.nJoints * 3;
  const p = clip.positions;
  const dx = p[(n - 1) * step] - p[0];
  const dz = p[(n - 1) * step + 2] - p[2];
  if (Math.hypot(dx, dz) < 0.75) return STYLE.azimuth_deg * DEG;
  return Math.atan2(dx, dz) + 65 * DEG;
}

/** Follow the root by default when the motion travels so far that framing all of it would make the
 * figure small. */
export function travelsFar(clip) {
  const b = clipBounds(clip);
  return Math.max(b.max[0] - b.min[0], b.max[2] - b.min[2]) > 6;
}

/** The shared camera state of a player or a grid: orbit angles, zoom, follow-root and trace toggles. */
export class ViewState {
  constructor() {
    this.listeners = new Set();
    this.follow = false;
    this.trace = false;
    this.reset();
  }
  reset() {
    this.azimuth = this.defaultAzimuth ?? STYLE.azimuth_deg * DEG;
    this.elevation = STYLE.elevation_deg * DEG;
    this.zoom = 1;
    this.changed();
  }
  set(props) {
    Object.assign(this, props);
    this.elevation = Math.min(Math.max(this.elevation, -5 * DEG), 85 * DEG);
    this.zoom = Math.min(Math.max(this.zoom, 0.15), 4);
    this.changed();
  }
  changed() {
    for (const fn of this.listeners) fn();
  }
}

let parts = null;
/** Geometry and materials every view shares (one copy on the GPU however many players a page has). */
function sharedParts() {
  if (parts) return parts;
  const soft = gpuInfo().software; // fewer triangles where the CPU rasterises them
  parts = {
    material: new THREE.MeshStandardMaterial({ roughness: 0.55, metalness: 0.05 }),
    sphere: new THREE.SphereGeometry(1, soft ? 12 : 16, soft ? 8 : 12),
    cylinder: new THREE.CylinderGeometry(1, 1, 1, soft ? 8 : 12),
    // soft shadow: a blurred blob on the ground under every joint and bone middle (a shadow map
    // costs a software renderer more than the whole rest of the frame)
    blobGeom: new THREE.PlaneGeometry(1, 1).rotateX(-Math.PI / 2),
    blobMat: new THREE.MeshBasicMaterial({
      map: softShadowTexture(), transparent: true, opacity: STYLE.shadow_opacity / 6, depthWrite: false, color: 0x000000,
    }),
  };
  return parts;
}

const UP = new THREE.Vector3(0, 1, 0);
const SCRATCH = {
  m: new THREE.Matrix4(), q: new THREE.Quaternion(), pa: new THREE.Vector3(), pb: new THREE.Vector3(),
  dir: new THREE.Vector3(), scale: new THREE.Vector3(),
};

export class SkeletonView {
  /** `frameHalf`: half extents (m) of the box the camera frames around the clip's centre; a grid
   * passes the largest of its clips so every view has the same scale. */
  constructor(host, clip, viewState, { frameHalf = null } = {}) {
    this.clip = clip;
    this.viewState = viewState;
    this.nJ = clip.nJoints;
    this.frame = -1;
    const bounds = clipBounds(clip);
    this.floor = bounds.min[1];
    this.centre = bounds.min.map((v, a) => (v + bounds.max[a]) / 2);
    this.half = frameHalf ?? frameHalfFor(bounds);
    this.radius = Math.hypot(...this.half);

    this.element = host; // the stage: a Surface draws this view into its rectangle
    this.onScreen = true;
    this.target = new THREE.Vector3();
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(STYLE.background);
    this.scene.fog = new THREE.Fog(STYLE.background, 10, 100);
    this.camera = new THREE.PerspectiveCamera(STYLE.fov_deg, 4 / 3, 0.05, 500);
    this._buildScene(clip);
  }

  _buildScene(clip) {
    const s = this.scene;
    s.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.8);
    this.sun = sun;
    s.add(sun, sun.target);

    const [cx, , cz] = this.centre;
    const size = Math.ceil(Math.max(4, 2.4 * this.radius) / 0.5) * 0.5;
    const ground = new THREE.Mesh(
      new THREE.PlaneGeometry(size * 2, size * 2),
      // Unlit: a flat floor under these two lights is one colour (hemisphere 1.6 + sun 1.8 x cos 32 deg,
      // over pi, is 0.995 of its albedo), and it covers most pixels, which a software renderer shades
      // one by one. Pushed back in depth so the grid lines and shadow on it never z-fight with it.
      new THREE.MeshBasicMaterial({ color: STYLE.ground, polygonOffset: true, polygonOffsetFactor: 2, polygonOffsetUnits: 2 }),
    );
    ground.rotation.x = -Math.PI / 2;
    ground.position.set(cx, this.floor, cz);
    s.add(ground);
    // 0.5 m cells, coarser on big grounds so far lines do not shimmer; fog fades the horizon
    const cell = [0.5, 1, 2, 5, 10].find((c) => (size * 2) / c <= 48) ?? 20;
    const grid = gridLines(size, cell, STYLE.grid);
    grid.position.set(cx, this.floor + 0.001, cz);
    s.add(grid);

    const colour = (side) => new THREE.Color(STYLE[side] ?? STYLE.centre);
    const sides = sidesFor(clip.skeleton, this.nJ);
    const { material, sphere, cylinder, blobGeom, blobMat } = sharedParts();
    this.joints = new THREE.InstancedMesh(sphere, material, this.nJ);
    for (let j = 0; j < this.nJ; j++) this.joints.setColorAt(j, colour(sides[j]));
    this.bones = bonesFor(clip.skeleton, this.nJ);
    this.boneMesh = new THREE.InstancedMesh(cylinder, material, Math.max(1, this.bones.length));
    this.boneMesh.count = this.bones.length;
    this.bones.forEach(([, , side], b) => this.boneMesh.setColorAt(b, colour(side)));
    this.blobs = new THREE.InstancedMesh(blobGeom, blobMat, this.nJ + this.bones.length);
    this.blobs.renderOrder = 1;
    for (const m of [this.joints, this.boneMesh, this.blobs]) {
      m.frustumCulled = false;
      m.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
      s.add(m);
    }

    const n = clip.nFrames;
    const trace = new Float32Array(n * 3);
    for (let f = 0; f < n; f++) {
      const o = f * this.nJ * 3;
      trace.set([clip.positions[o], this.floor + 0.004, clip.positions[o + 2]], f * 3);
    }
    const geom = new THREE.BufferGeometry();
    geom.setAttribute("position", new THREE.BufferAttribute(trace, 3));
    this.trace = new THREE.Line(geom, new THREE.LineBasicMaterial({ color: STYLE.trace }));
    this.trace.visible = false;
    s.add(this.trace);
  }

  /** The position of joint j in frame f, from the decoded clip (into `out` when given: no allocation). */
  jointAt(f, j, out = new THREE.Vector3()) {
    const o = (f * this.nJ + j) * 3;
    return out.set(this.clip.positions[o], this.clip.positions[o + 1], this.clip.positions[o + 2]);
  }

  // Per-frame work writes into these scratch objects: a new frame allocates nothing (a software renderer's
  // frame budget is small, and garbage collection pauses show as dropped frames in a grid of six).
  showFrame(f) {
    if (f === this.frame) return false;
    this.frame = f;
    const { m, q, pa, pb, dir, scale } = SCRATCH;
    const jr = STYLE.joint_radius;
    scale.set(jr, jr, jr);
    q.identity();
    for (let j = 0; j < this.nJ; j++) {
      m.compose(this.jointAt(f, j, pa), q, scale);
      this.joints.setMatrixAt(j, m);
    }
    const br = STYLE.bone_radius;
    for (let i = 0; i < this.bones.length; i++) {
      const [a, b] = this.bones[i];
      this.jointAt(f, a, pa);
      this.jointAt(f, b, pb);
      dir.subVectors(pb, pa);
      const len = dir.length();
      q.setFromUnitVectors(UP, len > 1e-9 ? dir.divideScalar(len) : UP);
      scale.set(br, Math.max(len, 1e-6), br);
      m.compose(pa.add(pb).multiplyScalar(0.5), q, scale);
      this.boneMesh.setMatrixAt(i, m);
    }
    this.placeShadow(f);
    this.joints.instanceMatrix.needsUpdate = true;
    this.boneMesh.instanceMatrix.needsUpdate = true;
    this.blobs.instanceMatrix.needsUpdate = true;
    return true;
  }

  placeShadow(f) {
    const { m, q, pa, pb, scale } = SCRATCH;
    q.identity();
    const put = (i, p) => {
      const h = Math.max(0, p.y - this.floor);
      const size = 0.22 + 0.3 * Math.min(h, 1.8); // higher parts cast wider, fainter blobs
      p.y = this.floor + 0.002;
      scale.set(size, 1, size);
      m.compose(p, q, scale);
      this.blobs.setMatrixAt(i, m);
    };
    for (let j = 0; j < this.nJ; j++) put(j, this.jointAt(f, j, pa));
    for (let i = 0; i < this.bones.length; i++) {
      const [a, b] = this.bones[i];
      put(this.nJ + i, this.jointAt(f, a, pa).add(this.jointAt(f, b, pb)).multiplyScalar(0.5));
    }
  }

  /** Displayed (instance) position of joint j: what is on screen, for tests. */
  displayedJoint(j) {
    const m = new THREE.Matrix4();
    this.joints.getMatrixAt(j, m);
    return new THREE.Vector3().setFromMatrixPosition(m);
  }

  updateCamera() {
    const v = this.viewState;
    const target = this.target.set(...this.centre);
    if (v.follow && this.frame >= 0) {
      const root = this.jointAt(this.frame, 0, SCRATCH.pa);
      target.set(root.x, this.centre[1], root.z);
    }
    // the fitted distance depends only on the orbit, the aspect and follow: recomputed when they change
    const key = `${v.azimuth}|${v.elevation}|${v.follow}|${this.camera.aspect}`;
    if (key !== this.fitKey) {
      this.fitKey = key;
      const ce = Math.cos(v.elevation);
      this.dir = [ce * Math.sin(v.azimuth), Math.sin(v.elevation), ce * Math.cos(v.azimuth)];
      const half = v.follow ? [1.1, Math.max(1, this.half[1]), 1.1] : this.half;
      this.fit = fitDistance(half, this.dir, (this.camera.fov * DEG) / 2, this.camera.aspect) * 1.04;
    }
    const dir = this.dir;
    const dist = this.fit * v.zoom;
    this.camera.position.set(target.x + dist * dir[0], target.y + dist * dir[1], target.z + dist * dir[2]);
    this.camera.lookAt(target);
    this.scene.fog.near = dist * 1.2;
    this.scene.fog.far = dist * 3.5;
    this.camera.near = Math.max(0.02, dist / 100);
    this.camera.far = dist * 10 + 50;
    this.camera.updateProjectionMatrix();
    this.sun.position.set(target.x + 3, target.y + 8, target.z + 4);
    this.sun.target.position.copy(target);
    this.trace.visible = v.trace;
  }

  render(renderer) {
    this.updateCamera();
    renderer.render(this.scene, this.camera);
  }

  resize() {
    this.camera.aspect = Math.max(1, this.element.clientWidth) / Math.max(1, this.element.clientHeight);
  }

  /** Page coordinates of joint j as drawn now (tests read the pixel there). */
  jointOnPage(j) {
    this.updateCamera();
    const p = this.displayedJoint(j).project(this.camera);
    const r = this.element.getBoundingClientRect();
    return { x: r.left + ((p.x + 1) / 2) * r.width, y: r.top + ((1 - p.y) / 2) * r.height };
  }

}
