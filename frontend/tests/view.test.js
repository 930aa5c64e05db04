// @vitest-environment happy-dom
import { describe, it, expect, beforeAll } from "vitest";
import * as THREE from "three";
import { SkeletonView, ViewState } from "../src/view.js";

beforeAll(() => {
  // happy-dom has no canvas: the shadow's gradient is painted on a 2D context nobody reads here, and no
  // WebGL context makes the view take the GPU branch (its geometry does not matter to these tests).
  const ctx2d = { createRadialGradient: () => ({ addColorStop() {} }), fillRect() {} };
  HTMLCanvasElement.prototype.getContext = function (kind) {
    return kind === "2d" ? ctx2d : null;
  };
});

function view() {
  // three joints walking 8 m along x: follow and fit both come into play
  const nFrames = 40, nJoints = 3, positions = new Float32Array(nFrames * nJoints * 3);
  for (let f = 0; f < nFrames; f++) for (let j = 0; j < nJoints; j++) positions.set([f * 0.2, 0.5 * j, 0], (f * nJoints + j) * 3);
  const clip = { nFrames, nJoints, fps: 20, skeleton: "custom", positions };
  const v = new SkeletonView(document.createElement("div"), clip, new ViewState());
  v.showFrame(10);
  return v;
}

describe("SkeletonView camera", () => {
  it("clips at the fog's far end, past which everything already is the backdrop's colour", () => {
    const v = view();
    for (const set of [{}, { follow: true }, { zoom: 3, elevation: 0 }]) {
      v.viewState.set(set);
      v.updateCamera();
      expect(v.camera.far).toBe(v.scene.fog.far);
      expect(v.scene.fog.near).toBeLessThan(v.scene.fog.far);
      // the figure itself sits well inside the unfogged range
      expect(v.camera.position.distanceTo(v.target)).toBeLessThan(v.scene.fog.near);
    }
    expect(v.scene.fog.color.getHex()).toBe(v.scene.background.getHex());
    // three.js's fog reaches its full colour at fogFar and stays there: nothing beyond can show
    expect(THREE.ShaderChunk.fog_fragment).toMatch(/smoothstep\( fogNear, fogFar, vFogDepth \)/);
    expect(THREE.ShaderChunk.fog_fragment).toMatch(/mix\( gl_FragColor\.rgb, fogColor, fogFactor \)/);
  });
});
