// One skeleton drawn with three.js: bones as cylinders capped by joint spheres (so they read as
// capsules), left/right/centre colours, a ground grid with a soft shadow, an optional root trace.
// The view knows nothing about time: the controller tells it which frame to show.
import * as THREE from "three";
import data from "./generated/skeletons.json";
import { FigureMesh, ShadowMesh } from "./figure.js";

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

/** A ground grid of two-cell segments: long lines reaching behind the camera were dropped by software
 * rasterisers after clipping, and one-cell segments cost them twice the line set-ups. */
function gridLines(half, cell, colour) {
  const n = Math.round((2 * half) / cell);
  const pts = [];
  for (let i = 0; i <= n; i++) {
    const u = -half + i * cell;
    for (let k = 0; k < n; k += 2) {
      const a = -half + k * cell;
      const b = -half + Math.min(k + 2, n) * cell;
      pts.push(u, 0, a, u, 0, b, a, 0, u, b, 0, u);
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
  // Bilinear, no mipmaps: the blobs are never drawn much smaller than the 64 px gradient, which is smooth
  // enough not to alias, and a software renderer pays for each texel fetched (trilinear: twice bilinear)
  // on every one of the overlapping blobs' pixels.
  blobTexture.minFilter = THREE.LinearFilter;
  blobTexture.generateMipmaps = false;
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

const EXACT_SRGB_OUTPUT = /vec4 sRGBTransferOETF\( in vec4 value \) \{[^}]*\}/;
// Ian Taylor's fit of the sRGB curve from three square roots (within 0.5/255 of it), linear near black as
// the curve itself is.
const FAST_SRGB_OUTPUT = `vec4 sRGBTransferOETF( in vec4 value ) {
	vec3 a = sqrt( max( value.rgb, 0.0 ) ), b = sqrt( a ), c = sqrt( b );
	vec3 fit = 0.585122381 * a + 0.783140355 * b - 0.368262736 * c;
	return vec4( mix( fit, value.rgb * 12.92, vec3( lessThanEqual( value.rgb, vec3( 0.0031308 ) ) ) ), value.a );
}`;

/** Software renderers evaluate pow() per pixel in software: the sRGB output curve was a third of a frame
 * there. Swap three.js's shader chunk for a square-root fit before the first program is compiled; returns
 * whether the chunk had the expected form (a vitest test pins it, so an upgrade of three.js that changes
 * it is seen). */
export function useFastSrgbOutput(chunks = THREE.ShaderChunk) {
  if (!EXACT_SRGB_OUTPUT.test(chunks.colorspace_pars_fragment)) return false;
  chunks.colorspace_pars_fragment = chunks.colorspace_pars_fragment.replace(EXACT_SRGB_OUTPUT, FAST_SRGB_OUTPUT);
  return true;
}

// The scene's two lights; the sun keeps this offset from the camera's target, so its direction is fixed.
const LIGHT = { sky: 0xffffff, ground: 0x8a8f99, sunColour: 0xffffff, hemisphere: 1.6, sun: 1.8, sunOffset: [3, 8, 4] };

/** LIGHT in the form figure.js shades vertices with: linear RGB, the unit direction towards the sun. */
function vertexLight() {
  const rgb = (hex) => new THREE.Color(hex).toArray();
  const dir = new THREE.Vector3(...LIGHT.sunOffset).normalize().toArray();
  return { sky: rgb(LIGHT.sky), ground: rgb(LIGHT.ground), sunColour: rgb(LIGHT.sunColour),
    hemisphere: LIGHT.hemisphere, sun: LIGHT.sun, dir };
}

let parts = null;
/** Geometry and materials every view shares (one copy on the GPU however many players a page has). */
function sharedParts() {
  if (parts) return parts;
  const soft = gpuInfo().software; // fewer triangles and cheaper shading where the CPU rasterises them
  if (soft) useFastSrgbOutput();
  parts = {
    // Where the CPU shades each pixel, the figure is Lambert-shaded per vertex by figure.js under an unlit
    // material: the physically based material's per-pixel lighting cost a software renderer twice what
    // the unlit figure does, for a highlight these matte capsules barely show.
    material: soft ? new THREE.MeshBasicMaterial({ vertexColors: true })
      : new THREE.MeshStandardMaterial({ roughness: 0.55, metalness: 0.05, vertexColors: true }),
    light: soft ? vertexLight() : null,
    // a software renderer's time goes with the triangle count: a joint is 5-10 pixels across there
    sphere: new THREE.SphereGeometry(1, soft ? 8 : 16, soft ? 6 : 12),
    // open ended: the joint spheres, wider than the bones, cover the ends
    cylinder: new THREE.CylinderGeometry(1, 1, 1, soft ? 8 : 12, 1, true),
    // A grid's views (about 300x225) show a joint 5-7 px across: there a software renderer gets spheres of
    // 36 triangles instead of 80 and six-sided bones, half the figure's triangles, which were most of a
    // grid's drawing (the figure 5 of 11 ms for six views, bench/player.py --parts), for no visible change.
    smallSphere: soft ? new THREE.SphereGeometry(1, 6, 4) : null,
    smallCylinder: soft ? new THREE.CylinderGeometry(1, 1, 1, 6, 1, true) : null,
    // soft shadow: a blurred blob on the ground under every joint (a shadow map costs a software
    // renderer more than the whole rest of the frame)
    blobMat: new THREE.MeshBasicMaterial({
      map: softShadowTexture(), transparent: true, opacity: STYLE.shadow_opacity / 4, depthWrite: false, color: 0x000000,
    }),
  };
  return parts;
}

const SCRATCH = { pa: new THREE.Vector3() };

export class SkeletonView {
  /** `frameHalf`: half extents (m) of the box the camera frames around the clip's centre; a grid
   * passes the largest of its clips so every view has the same scale. `small`: a grid's view, drawn
   * small (fewer triangles per joint and bone on a software renderer). */
  constructor(host, clip, viewState, { frameHalf = null, small = false } = {}) {
    this.small = small;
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
    this.fitKey = {}; // the orbit and aspect the camera distance was fitted for
    this.scene = new THREE.Scene();
    // The floor is the backdrop itself: no ground plane, whose pixels (most of a view) cost a software
    // renderer more than the figure; the grid and the shadow show where the floor is, fog fades them out.
    this.scene.background = new THREE.Color(STYLE.ground);
    this.scene.fog = new THREE.Fog(STYLE.ground, 10, 100);
    this.camera = new THREE.PerspectiveCamera(STYLE.fov_deg, 4 / 3, 0.05, 500);
    this._buildScene(clip);
  }

  _buildScene(clip) {
    const s = this.scene;
    s.add(new THREE.HemisphereLight(LIGHT.sky, LIGHT.ground, LIGHT.hemisphere));
    const sun = new THREE.DirectionalLight(LIGHT.sunColour, LIGHT.sun);
    this.sun = sun;
    s.add(sun, sun.target);

    const [cx, , cz] = this.centre;
    const size = Math.ceil(Math.max(4, 2.4 * this.radius) / 0.5) * 0.5;
    // 0.5 m cells, coarser on big grounds so far lines do not shimmer; fog fades the horizon
    const cell = [0.5, 1, 2, 5, 10].find((c) => (size * 2) / c <= 48) ?? 20;
    const grid = gridLines(size, cell, STYLE.grid);
    grid.position.set(cx, this.floor + 0.001, cz);
    s.add(grid);

    const shared = sharedParts();
    const { material, blobMat, light } = shared;
    const sphere = (this.small && shared.smallSphere) || shared.sphere;
    const cylinder = (this.small && shared.smallCylinder) || shared.cylinder;
    this.bones = bonesFor(clip.skeleton, this.nJ);
    this.figure = new FigureMesh({
      nJoints: this.nJ, bones: this.bones, sides: sidesFor(clip.skeleton, this.nJ),
      colourOf: (side) => new THREE.Color(STYLE[side] ?? STYLE.centre),
      sphere, cylinder, material, jointRadius: STYLE.joint_radius, boneRadius: STYLE.bone_radius, light,
    });
    this.shadow = new ShadowMesh(this.nJ, this.floor, blobMat);
    s.add(this.figure.mesh, this.shadow.mesh);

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

  // A new frame writes into buffers made once: it allocates nothing (a software renderer's frame budget is
  // small, and garbage collection pauses show as dropped frames in a grid of six).
  showFrame(f) {
    if (f === this.frame) return false;
    this.frame = f;
    const offset = f * this.nJ * 3;
    this.figure.setPose(this.clip.positions, offset);
    this.shadow.setPose(this.clip.positions, offset);
    return true;
  }

  /** Displayed position of joint j (read back from the drawn mesh): what is on screen, for tests. */
  displayedJoint(j) {
    return this.figure.jointCentre(j);
  }

  updateCamera() {
    const v = this.viewState;
    const target = this.target.set(...this.centre);
    if (v.follow && this.frame >= 0) {
      const root = this.jointAt(this.frame, 0, SCRATCH.pa);
      target.set(root.x, this.centre[1], root.z);
    }
    // the fitted distance depends only on the orbit, the aspect and follow: recomputed when they change
    const k = this.fitKey;
    if (k.azimuth !== v.azimuth || k.elevation !== v.elevation || k.follow !== v.follow || k.aspect !== this.camera.aspect) {
      Object.assign(k, { azimuth: v.azimuth, elevation: v.elevation, follow: v.follow, aspect: this.camera.aspect });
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
    // Nothing shows past the fog's far end: everything there (grid, trace, figure) is fogged to the
    // backdrop's colour. Clipping there instead of at 10x the distance spares a software rasteriser the
    // far grid lines (most of a ground's segments, a few pixels each) at no change in the picture.
    this.camera.far = this.scene.fog.far;
    this.camera.updateProjectionMatrix();
    this.sun.position.set(target.x + LIGHT.sunOffset[0], target.y + LIGHT.sunOffset[1], target.z + LIGHT.sunOffset[2]);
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
