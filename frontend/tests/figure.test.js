import { describe, it, expect } from "vitest";
import * as THREE from "three";
import { FigureMesh, ShadowMesh, lambertAt } from "../src/figure.js";
import { useFastSrgbOutput } from "../src/view.js";

const POSE = new Float32Array([0, 1, 0, 0.3, 0.5, 0.1, -0.2, 0.2, 0.4, /* frame 1 */ 1, 1, 1, 1.3, 0.5, 1.1, 0.8, 0.2, 1.4]);
const BONES = [[0, 1, "left"], [1, 2, "right"]];

function figure() {
  return new FigureMesh({
    nJoints: 3, bones: BONES, sides: ["centre", "left", "right"], colourOf: () => new THREE.Color(1, 0, 0),
    sphere: new THREE.SphereGeometry(1, 8, 6), cylinder: new THREE.CylinderGeometry(1, 1, 1, 8, 1, true),
    material: new THREE.MeshBasicMaterial(), jointRadius: 0.03, boneRadius: 0.02,
  });
}

const at = (arr, i) => new THREE.Vector3(arr[i * 3], arr[i * 3 + 1], arr[i * 3 + 2]);

describe("FigureMesh", () => {
  it("puts each joint's sphere at the joint, radius jointRadius", () => {
    const f = figure();
    f.setPose(POSE, 9); // frame 1
    for (let j = 0; j < 3; j++) {
      const c = new THREE.Vector3(POSE[9 + j * 3], POSE[10 + j * 3], POSE[11 + j * 3]);
      expect(f.jointCentre(j).distanceTo(c)).toBeLessThan(1e-6);
      for (let v = 0; v < f.sphere.count; v++) {
        expect(at(f.position.array, j * f.sphere.count + v).distanceTo(c)).toBeCloseTo(0.03, 6);
      }
    }
  });

  it("wraps each bone in a cylinder of boneRadius from joint to joint, normals out of its axis", () => {
    const f = figure();
    f.setPose(POSE, 0);
    BONES.forEach(([a, b], k) => {
      const pa = at(POSE, a), pb = at(POSE, b);
      const axis = pb.clone().sub(pa);
      const len = axis.length();
      axis.normalize();
      for (let v = 0; v < f.cylinder.count; v++) {
        const i = f.boneBase + k * f.cylinder.count + v;
        const rel = at(f.position.array, i).sub(pa);
        const along = rel.dot(axis);
        const radial = rel.clone().sub(axis.clone().multiplyScalar(along));
        expect(along).toBeGreaterThan(-1e-6);
        expect(along).toBeLessThan(len + 1e-6);
        expect(radial.length()).toBeCloseTo(0.02, 6);
        const n = at(f.normal.array, i);
        expect(n.length()).toBeCloseTo(1, 5);
        expect(n.dot(axis)).toBeCloseTo(0, 5);
        expect(n.dot(radial.normalize())).toBeCloseTo(1, 5);
      }
    });
  });

  it("keeps its triangles facing out (the winding survives the bone's rotation)", () => {
    const f = figure();
    f.setPose(POSE, 0);
    const index = f.mesh.geometry.getIndex().array;
    const P = f.position.array;
    for (let t = 0; t < index.length; t += 3) {
      const [a, b, c] = [index[t], index[t + 1], index[t + 2]].map((i) => at(P, i));
      const face = b.clone().sub(a).cross(c.clone().sub(a));
      if (face.length() < 1e-12) continue; // the sphere's poles have degenerate triangles
      const outward = at(f.normal.array, index[t]).add(at(f.normal.array, index[t + 1])).add(at(f.normal.array, index[t + 2]));
      expect(face.dot(outward)).toBeGreaterThan(0);
    }
  });

  it("writes a new pose into the same buffers", () => {
    const f = figure();
    const before = f.position.array;
    f.setPose(POSE, 0);
    f.setPose(POSE, 9);
    expect(f.position.array).toBe(before);
  });
});

describe("ShadowMesh", () => {
  it("lays one upward quad on the floor under each joint, wider for higher joints", () => {
    const s = new ShadowMesh(3, 0.1, new THREE.MeshBasicMaterial());
    s.setPose(POSE, 0);
    const P = s.position.array;
    const widths = [];
    for (let j = 0; j < 3; j++) {
      const corners = [0, 1, 2, 3].map((k) => at(P, j * 4 + k));
      const centre = corners.reduce((m, c) => m.add(c), new THREE.Vector3()).multiplyScalar(0.25);
      expect(centre.x).toBeCloseTo(POSE[j * 3], 6);
      expect(centre.z).toBeCloseTo(POSE[j * 3 + 2], 6);
      for (const c of corners) expect(c.y).toBeCloseTo(0.102, 6);
      widths.push(corners[1].x - corners[0].x);
    }
    expect(widths[0]).toBeGreaterThan(widths[1]); // joint 0 is the highest
    const index = s.mesh.geometry.getIndex().array;
    const face = at(P, index[1]).sub(at(P, index[0])).cross(at(P, index[2]).sub(at(P, index[0])));
    expect(face.y).toBeGreaterThan(0);
  });
});

describe("useFastSrgbOutput", () => {
  it("finds three.js's sRGB output curve and replaces its pow() with square roots", () => {
    const chunks = { colorspace_pars_fragment: THREE.ShaderChunk.colorspace_pars_fragment };
    expect(useFastSrgbOutput(chunks)).toBe(true);
    const oetf = chunks.colorspace_pars_fragment.split("sRGBTransferOETF")[1];
    expect(oetf).not.toMatch(/pow/);
    expect(oetf).toMatch(/sqrt/);
    expect(chunks.colorspace_pars_fragment).toMatch(/sRGBTransferEOTF/); // the rest of the chunk stays
  });
});

describe("lambertAt (the figure's per-vertex shading on software renderers)", () => {
  const light = { sky: [1, 1, 1], ground: [0.2, 0.3, 0.4], sunColour: [1, 0.9, 0.8], hemisphere: 1.6, sun: 1.8, dir: [0, 0.6, 0.8] };

  it("adds the sky and the sun for a normal facing the sun, as three.js's Lambert does", () => {
    const out = lambertAt(0, 0.6, 0.8, light, [0, 0, 0]);
    const w = 0.5 * 0.6 + 0.5;
    for (let c = 0; c < 3; c++) {
      const hemi = (light.ground[c] + (light.sky[c] - light.ground[c]) * w) * 1.6;
      expect(out[c]).toBeCloseTo((hemi + light.sunColour[c] * 1.8) / Math.PI, 9);
    }
  });

  it("gives a downward normal only the hemisphere's ground colour, never negative sun", () => {
    const out = lambertAt(0, -1, 0, light, [0, 0, 0]);
    for (let c = 0; c < 3; c++) expect(out[c]).toBeCloseTo((light.ground[c] * 1.6) / Math.PI, 9);
  });

  it("colours each vertex albedo x shading when the figure is given the lights", () => {
    const f = new FigureMesh({
      nJoints: 3, bones: BONES, sides: ["centre", "left", "right"], colourOf: () => new THREE.Color(0.5, 0.25, 1),
      sphere: new THREE.SphereGeometry(1, 8, 6), cylinder: new THREE.CylinderGeometry(1, 1, 1, 8, 1, true),
      material: new THREE.MeshBasicMaterial(), jointRadius: 0.03, boneRadius: 0.02, light,
    });
    f.setPose(POSE, 0);
    const C = f.colour.array;
    const N = f.normal.array;
    for (const i of [0, 30, f.boneBase * 3 + 6]) {
      const s = lambertAt(N[i], N[i + 1], N[i + 2], light, [0, 0, 0]);
      expect(C[i]).toBeCloseTo(0.5 * s[0], 6);
      expect(C[i + 1]).toBeCloseTo(0.25 * s[1], 6);
      expect(C[i + 2]).toBeCloseTo(1 * s[2], 6);
    }
  });
});
