// One WebGL renderer for every view of a player or grid (the pattern of three.js's "multiple elements"
// example): a single canvas laid over the views' stages draws each view into the rectangle of its stage
// through a scissored viewport, so a grid of six presents one canvas a frame, not six. A software renderer
// (SwiftShader, llvmpipe) pays per context and, above all, per presented pixel: the canvas covers only the
// stages (not the control bar under them) and is opaque, so the compositor copies it without blending it
// over the page. The gaps between the stages of a grid are painted in the page's background colour.
import * as THREE from "three";
import { gpuInfo } from "./view.js";

/** The colour a transparent element shows: the first ancestor's opaque background, white when none. */
export function backdropColour(element) {
  for (let e = element; e && e.nodeType === 1; e = e.parentElement) {
    const c = getComputedStyle(e).backgroundColor;
    const m = c.match(/rgba?\(([\d.]+)[ ,]+([\d.]+)[ ,]+([\d.]+)(?:[ ,/]+([\d.]+))?\)/);
    if (m && (m[4] === undefined || Number(m[4]) > 0)) return new THREE.Color(`rgb(${m[1]}, ${m[2]}, ${m[3]})`);
  }
  return new THREE.Color(0xffffff);
}

/** The rectangle {left, top, width, height} enclosing `rects` (DOMRects), or null for none. */
export function enclosing(rects) {
  if (!rects.length) return null;
  const left = Math.min(...rects.map((r) => r.left));
  const top = Math.min(...rects.map((r) => r.top));
  const right = Math.max(...rects.map((r) => r.right));
  const bottom = Math.max(...rects.map((r) => r.bottom));
  return { left, top, width: right - left, height: bottom - top };
}

export class Surface {
  constructor(host) {
    this.host = host;
    this.canvas = document.createElement("canvas");
    this.canvas.className = "mp-surface";
    this.canvas.setAttribute("aria-hidden", "true"); // the stages carry the names; this only paints
    host.append(this.canvas);
    // The context is made here: three.js asks for an alpha channel whatever its `alpha` option says.
    const context = this.canvas.getContext("webgl2", {
      alpha: false, depth: true, stencil: false, antialias: !gpuInfo().software, premultipliedAlpha: true,
      preserveDrawingBuffer: false,
    });
    if (!context) throw new Error("no WebGL2 context for this canvas");
    this.renderer = new THREE.WebGLRenderer({ canvas: this.canvas, context });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setScissorTest(true);
    this.backdrop = new THREE.Color(0xffffff);
    this.full = new THREE.Vector4();
    this.views = [];
    this.resize();
  }

  /** Place the canvas over the stages and measure every view's rectangle in it (called on resize, never
   * per frame: reading layout after the control bar's text changed would force a layout each frame). */
  resize() {
    const host = this.host.getBoundingClientRect();
    const stages = this.views.map((v) => v.element.getBoundingClientRect());
    const box = enclosing(stages) ?? { left: host.left, top: host.top, width: 1, height: 1 };
    const width = Math.max(1, box.width);
    const height = Math.max(1, box.height);
    // Offsets from the host's padding box, which positions the canvas (the host is position: relative), in
    // percent of it: when the page narrows, the canvas narrows with the host at once instead of overflowing
    // it until the resize observer has measured again.
    const w = Math.max(1, this.host.clientWidth);
    const h = Math.max(1, this.host.clientHeight);
    const pc = (v, of) => `${(100 * v) / of}%`;
    Object.assign(this.canvas.style, {
      left: pc(box.left - host.left - this.host.clientLeft, w),
      top: pc(box.top - host.top - this.host.clientTop, h),
      width: pc(width, w),
      height: pc(height, h),
    });
    this.renderer.setSize(width, height, false);
    this.full.set(0, 0, width, height);
    this.backdrop = backdropColour(this.host);
    this.views.forEach((v, i) => {
      const r = stages[i];
      // three.js viewports count from the bottom left, in CSS pixels
      v.rect.set(r.left - box.left, box.top + height - r.bottom, Math.max(1, r.width), Math.max(1, r.height));
      v.resize();
    });
  }

  add(view) {
    view.rect = new THREE.Vector4();
    this.views.push(view);
    this.resize();
  }

  /** Draw every view that is on screen. The canvas is opaque and its buffer is not kept between frames, so
   * the gaps between stages are cleared each frame; a view off screen keeps nothing (the next draw after it
   * comes back fills it). */
  draw() {
    const r = this.renderer;
    if (this.views.length > 1) {
      r.setViewport(this.full);
      r.setScissor(this.full);
      r.setClearColor(this.backdrop, 1);
      r.clear(true, false, false);
    }
    for (const v of this.views) {
      if (!v.onScreen) continue;
      r.setViewport(v.rect);
      r.setScissor(v.rect);
      v.render(r);
    }
  }
}
