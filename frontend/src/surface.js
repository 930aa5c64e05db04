// One WebGL renderer for every view of a player or grid (the pattern of three.js's "multiple elements"
// example): a single canvas laid over the controller's root draws each view into the rectangle of its
// stage through a scissored viewport. A software renderer (SwiftShader, llvmpipe) pays per context and
// per composited canvas, so six contexts cost far more than six rectangles of one.
import * as THREE from "three";
import { gpuInfo } from "./view.js";

export class Surface {
  constructor(host) {
    this.host = host;
    this.canvas = document.createElement("canvas");
    this.canvas.className = "mp-surface";
    this.canvas.setAttribute("aria-hidden", "true"); // the stages carry the names; this only paints
    host.append(this.canvas);
    // alpha: everything outside the views stays transparent, so the controls under it show through
    this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, antialias: !gpuInfo().software, alpha: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setScissorTest(true);
    this.views = [];
    this.resize();
  }

  /** Measure the canvas and every view's stage (called on resize, never per frame: reading layout after
   * the control bar's text changed would force a layout each frame). */
  resize() {
    const c = this.canvas.getBoundingClientRect();
    this.renderer.setSize(Math.max(1, c.width), Math.max(1, c.height), false);
    for (const v of this.views) {
      const r = v.element.getBoundingClientRect();
      // three.js viewports count from the bottom left, in CSS pixels
      v.rect.set(r.left - c.left, c.bottom - r.bottom, Math.max(1, r.width), Math.max(1, r.height));
      v.resize();
    }
  }

  add(view) {
    view.rect = new THREE.Vector4();
    this.views.push(view);
    this.resize();
  }

  /** Draw every view that is on screen; one left off screen keeps nothing (the next draw after it
   * comes back fills it). */
  draw() {
    for (const v of this.views) {
      if (!v.onScreen) continue;
      this.renderer.setViewport(v.rect);
      this.renderer.setScissor(v.rect);
      v.render(this.renderer);
    }
  }
}
