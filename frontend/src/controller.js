// A playback controller drives one `.motion-player` or a synchronised `.motion-grid` of them: one
// clock, one camera orbit (ViewState), one control bar, keyboard shortcuts, and the page recorder.
import { decodeClip, ClipError } from "./clipformat.js";
import { Clock, SPEEDS } from "./clock.js";
import { pageRecorder } from "./events.js";
import { el } from "./dom.js";
import { hooks, publishHooks } from "./hooks.js";
import { Surface } from "./surface.js";
import { SkeletonView, ViewState, webglAvailable, clipBounds, frameHalfFor, defaultAzimuth, travelsFar } from "./view.js";

const controllers = [];
let loopRunning = false;

export function prefersReducedMotion() {
  return !!window.matchMedia?.("(prefers-reduced-motion: reduce)").matches;
}

async function fetchClip(url) {
  if (!url) throw new ClipError("the player has no data-clip-url");
  let response;
  try {
    response = await fetch(url);
  } catch (e) {
    throw new ClipError(`the clip could not be downloaded (${e.message})`);
  }
  if (!response.ok) {
    const type = response.headers.get("Content-Type") || "";
    let detail = "";
    if (type.startsWith("text/plain")) detail = (await response.text()).slice(0, 300).trim().replace(/\.$/, "");
    throw new ClipError(`the server answered ${response.status}${detail ? `: ${detail}` : ""}`);
  }
  return decodeClip(await response.arrayBuffer());
}

function startLoop() {
  if (loopRunning) return;
  loopRunning = true;
  const step = (now) => {
    for (const c of controllers) c.tick(now);
    requestAnimationFrame(step);
  };
  requestAnimationFrame(step);
}

// What the no-WebGL path says when the clip has no pre-rendered video (data-preview, set by the server).
const NO_VIDEO = {
  queued: "and the pre-rendered video of this motion is still being made: reload the page in a minute.",
  failed: "and no pre-rendered video of this motion could be made.",
  none: "and no pre-rendered video of this motion has been made yet.",
};

class Slot {
  // One clip element inside a controller.
  constructor(controller, element, key) {
    this.controller = controller;
    this.element = element;
    this.key = key;
    this.clip = null;
    this.view = null;
    this.error = null;
    this.fallback = false;
    element.classList.add("mp-player", "mp-loading");
    this.stage = el("div", { class: "mp-stage" });
    element.prepend(this.stage);
    if (element.dataset.label !== undefined && controller.isGrid) {
      this.stage.append(el("span", { class: "mp-label", "aria-hidden": "true", text: element.dataset.label }));
      element.setAttribute("role", "group");
      element.setAttribute("aria-label", `Motion ${element.dataset.label}`);
    }
  }

  showError(message) {
    this.error = message;
    this.element.classList.remove("mp-loading");
    this.element.classList.add("mp-has-error");
    this.stage.append(el("div", { class: "mp-error", role: "alert", text: `This motion cannot be played: ${message}.` }));
  }

  showFallback() {
    this.fallback = true;
    this.element.classList.remove("mp-loading");
    this.element.classList.add("mp-fallback");
    const { fallbackVideo: url, poster, preview } = this.element.dataset;
    const note = el("div", { class: "mp-note", role: "status" });
    this.stage.append(note);
    if (!url) {
      note.textContent = `3D playback needs WebGL, which this browser does not provide, ${NO_VIDEO[preview] || NO_VIDEO.none}`;
      return;
    }
    note.textContent = "3D playback needs WebGL, which this browser does not provide: showing a pre-rendered video instead.";
    const attrs = { class: "mp-video", src: url, controls: "", muted: "", playsinline: "", preload: "auto" };
    if (poster) attrs.poster = poster;
    const video = el("video", attrs);
    video.muted = true;
    video.loop = false; // loop by hand, so reaching the end is seen
    this.video = video;
    const fps = Number(this.element.dataset.fps) || 20;
    const rec = this.controller.recorder;
    let last = -1;
    video.addEventListener("loadedmetadata", () => {
      this.nFrames = Math.max(1, Math.round(video.duration * fps));
      rec.register(this.key, this.nFrames);
      if (!prefersReducedMotion()) video.play().catch(() => {});
    });
    video.addEventListener("timeupdate", () => {
      if (!this.nFrames || video.paused) return;
      const f = Math.min(this.nFrames - 1, Math.floor(video.currentTime * fps));
      if (f > last) rec.markPlayed(this.key, last, f, this.nFrames, last < 0 ? 0 : null);
      last = f;
    });
    video.addEventListener("ended", () => {
      if (this.nFrames) rec.markPlayed(this.key, last, this.nFrames - 1, this.nFrames);
      last = -1;
      if (this.controller.loop) video.play().catch(() => {});
    });
    video.addEventListener("seeked", () => {
      // jumping ahead in the video does not count as watching what was skipped
      last = Math.floor(video.currentTime * fps) - 1;
      rec.record("scrub", this.key, last + 1);
    });
    for (const type of ["play", "pause"]) video.addEventListener(type, () => rec.record(type, this.key, Math.floor(video.currentTime * fps)));
    video.addEventListener("error", () => {
      video.remove();
      note.textContent = "3D playback needs WebGL, which this browser does not provide, and the pre-rendered video could not be loaded.";
    });
    this.stage.append(video);
  }

  state() {
    const c = this.controller;
    return {
      key: this.key,
      ready: !!this.view,
      error: this.error,
      fallback: this.fallback,
      frame: this.view ? this.view.frame : -1,
      nFrames: this.clip ? this.clip.nFrames : 0,
      fps: this.clip ? this.clip.fps : null,
      playing: c.clock ? c.clock.playing : false,
      speed: c.clock ? c.clock.speed : 1,
      loop: c.loop,
      renders: c.renders,
      ticks: c.ticks,
    };
  }
}

export class Controller {
  constructor(root, playerElements, { grid = false } = {}) {
    this.root = root;
    this.isGrid = grid;
    this.recorder = pageRecorder();
    this.viewState = new ViewState();
    this.viewState.listeners.add(() => (this.dirty = true));
    this.loop = true;
    this.renders = 0;
    this.ticks = 0;
    this.clock = null;
    this.slots = playerElements.map((e, i) => new Slot(this, e, e.dataset.label ?? (grid ? String(i) : "main")));
    for (const s of this.slots) {
      hooks.players.push({
        element: s.element,
        controller: this,
        get state() { return s.state(); },
        get frame() { return s.state().frame; },
        get playing() { return s.state().playing; },
        get speed() { return s.state().speed; },
        jointOnPage: (j) => s.view?.jointOnPage(j),
        displayedJoint: (j) => s.view?.displayedJoint(j).toArray(),
      });
    }
    root.classList.add(grid ? "mp-grid" : "mp-single");
    if (!root.hasAttribute("tabindex")) root.tabIndex = 0;
    // A tab stop needs a role and a name: say what it is and which keys work here.
    if (!root.hasAttribute("role")) root.setAttribute("role", "group");
    if (!root.hasAttribute("aria-label")) {
      root.setAttribute("aria-label", `${grid ? "Synchronised motions" : "Motion player"}: Space plays or pauses, ` +
        "arrow keys step through frames");
    }
    root.addEventListener("keydown", (e) => this.onKey(e));
    controllers.push(this);
    this.ready = this.load();
  }

  async load() {
    if (!webglAvailable()) {
      for (const s of this.slots) s.showFallback();
      return;
    }
    const loaded = await Promise.all(this.slots.map(async (s) => {
      try {
        s.clip = await fetchClip(s.element.dataset.clipUrl);
      } catch (e) {
        s.showError(e instanceof ClipError ? e.message : `unexpected error (${e.message})`);
      }
      return s;
    }));
    const ok = loaded.filter((s) => s.clip);
    if (!ok.length) return;
    this.viewState.defaultAzimuth = defaultAzimuth(ok[0].clip);
    this.viewState.follow = ok.some((s) => travelsFar(s.clip));
    this.viewState.reset();
    // a grid frames every view at the same scale, so sizes compare
    const halves = ok.map((s) => frameHalfFor(clipBounds(s.clip)));
    const half = [0, 1, 2].map((a) => Math.max(...halves.map((h) => h[a])));
    try {
      this.surface = new Surface(this.root);
    } catch {
      // WebGL was there but this context could not be made (too many, lost GPU)
      for (const s of ok) {
        s.clip = null;
        s.showFallback();
      }
      return;
    }
    // a view off screen is not drawn; scrolling it back in draws it again
    const seen = new IntersectionObserver((entries) => {
      for (const e of entries) e.target.motionView.onScreen = e.isIntersecting;
      this.dirty = true;
    });
    for (const s of ok) {
      s.view = new SkeletonView(s.stage, s.clip, this.viewState, { frameHalf: this.isGrid ? half : null, small: this.isGrid });
      this.surface.add(s.view);
      s.stage.classList.add("mp-view");
      s.stage.motionView = s.view;
      seen.observe(s.stage);
      s.element.classList.remove("mp-loading");
      this.recorder.register(s.key, s.clip.nFrames);
      this.attachOrbit(s.stage);
    }
    const live = this.slots.filter((s) => s.view);
    const nFrames = Math.max(...live.map((s) => s.clip.nFrames));
    const fps = live[0].clip.fps;
    const now = performance.now();
    this.clock = new Clock({ fps, nFrames, loop: this.loop, now });
    this.buildControls(nFrames, fps);
    const sized = new ResizeObserver(() => {
      this.surface.resize();
      this.dirty = true;
    });
    for (const e of [this.root, ...live.map((s) => s.stage)]) sized.observe(e);
    if (!prefersReducedMotion()) this.play(now);
    // a hidden page shows nothing: pause, so "played" never counts frames nobody could see
    document.addEventListener("visibilitychange", () => {
      if (document.hidden && this.clock.playing) {
        this.pause();
        this.resumeOnShow = true;
      } else if (!document.hidden && this.resumeOnShow) {
        this.resumeOnShow = false;
        this.play();
      }
    });
    this.dirty = true;
    startLoop();
  }

  buildControls(nFrames, fps) {
    const b = (cls, text, label) => el("button", { type: "button", class: cls, "aria-label": label, title: label, text });
    this.playBtn = b("mp-play", "▶", "Play (Space)");
    this.scrub = el("input", { type: "range", class: "mp-scrub", min: "0", max: String(nFrames - 1), step: "1", value: "0", "aria-label": "Frame" });
    this.timeLabel = el("span", { class: "mp-time", "aria-live": "off" });
    this.speedBtns = SPEEDS.map((s, i) => {
      const btn = b("mp-speed", `${s}×`, `Speed ${s}× (${i + 1})`);
      btn.dataset.speed = String(s);
      btn.addEventListener("click", () => this.setSpeed(s));
      return btn;
    });
    this.loopBtn = b("mp-loop", "Loop", "Loop (L)");
    this.followBtn = b("mp-follow", "Follow", "Follow the root with the camera");
    this.traceBtn = b("mp-trace", "Trace", "Trace the root trajectory");
    const reset = b("mp-reset", "Reset view", "Reset view (R)");
    this.controls = el("div", { class: "mp-controls", role: "group", "aria-label": "Playback" },
      this.playBtn, this.scrub, this.timeLabel, el("span", { class: "mp-speeds" }, ...this.speedBtns),
      this.loopBtn, this.followBtn, this.traceBtn, reset);
    this.root.append(this.controls);
    this.playBtn.addEventListener("click", () => this.toggle());
    this.scrub.addEventListener("input", () => this.seek(Number(this.scrub.value), false));
    this.scrub.addEventListener("change", () => this.recorder.record("scrub", this.clipKey(), Number(this.scrub.value)));
    this.loopBtn.addEventListener("click", () => this.setLoop(!this.loop));
    this.followBtn.addEventListener("click", () => this.viewState.set({ follow: !this.viewState.follow }));
    this.traceBtn.addEventListener("click", () => this.viewState.set({ trace: !this.viewState.trace }));
    reset.addEventListener("click", () => this.viewState.reset());
    this.fps = fps;
    this.nFrames = nFrames;
    this.shownFlags = {}; // what the buttons show now: compared field by field, no string per frame
    this.syncControls(0);
  }

  clipKey() {
    return this.isGrid ? null : this.slots[0].key; // null: the whole grid
  }

  syncControls(frame) {
    if (!this.controls) return;
    // Called on every drawn frame: touch the DOM only where something changed (style and layout work
    // per frame would cost the renderer its time).
    const playing = this.clock.playing;
    const shown = this.shownFlags;
    const v = this.viewState;
    if (shown.playing !== playing || shown.speed !== this.clock.speed || shown.loop !== this.loop ||
        shown.follow !== v.follow || shown.trace !== v.trace) {
      Object.assign(shown, { playing, speed: this.clock.speed, loop: this.loop, follow: v.follow, trace: v.trace });
      this.playBtn.textContent = playing ? "❚❚" : "▶";
      this.playBtn.setAttribute("aria-label", playing ? "Pause (Space)" : "Play (Space)");
      for (const btn of this.speedBtns) btn.setAttribute("aria-pressed", String(Number(btn.dataset.speed) === this.clock.speed));
      this.loopBtn.setAttribute("aria-pressed", String(this.loop));
      this.followBtn.setAttribute("aria-pressed", String(this.viewState.follow));
      this.traceBtn.setAttribute("aria-pressed", String(this.viewState.trace));
    }
    if (frame !== this.shownFrame) {
      this.shownFrame = frame;
      this.scrub.value = String(frame);
      this.timeLabel.textContent = `frame ${frame + 1} / ${this.nFrames} · ${(frame / this.fps).toFixed(2)} s`;
    }
  }

  // --- actions (also used by the keyboard) -------------------------------------------------------
  play(now = performance.now()) {
    if (!this.clock || this.clock.playing) return;
    this.clock.play(now);
    const f = this.clock.frame(now);
    for (const s of this.live()) this.recorder.markPlayed(s.key, f, f, this.clock.nFrames, f);
    this.recorder.record("play", this.clipKey(), f);
    this.dirty = true;
  }
  pause(now = performance.now()) {
    if (!this.clock?.playing) return;
    this.tick(now); // count the frames up to now before stopping
    this.clock.pause(now);
    this.recorder.record("pause", this.clipKey(), this.clock.frame(now));
    this.dirty = true;
  }
  toggle() {
    this.clock?.playing ? this.pause() : this.play();
  }
  seek(frame, log = true) {
    if (!this.clock) return;
    this.clock.seek(frame, performance.now());
    if (log) this.recorder.record("scrub", this.clipKey(), this.clock.frame(performance.now()));
    this.dirty = true;
  }
  step(delta) {
    if (!this.clock) return;
    this.pause();
    this.clock.step(delta, performance.now());
    this.recorder.record("scrub", this.clipKey(), this.clock.frame(performance.now()));
    this.dirty = true;
  }
  setSpeed(speed) {
    if (!this.clock) return;
    this.clock.setSpeed(speed, performance.now());
    this.recorder.record("speed", this.clipKey(), speed);
    this.dirty = true;
  }
  setLoop(loop) {
    this.loop = loop;
    this.clock?.setLoop(loop, performance.now());
    this.recorder.record("loop", this.clipKey(), loop ? 1 : 0);
    this.dirty = true;
  }

  live() {
    // fixed once the views are made: cached, so a tick allocates no array
    if (!this.liveSlots || !this.clock) this.liveSlots = this.slots.filter((s) => s.view);
    return this.liveSlots;
  }

  tick(now) {
    if (!this.clock) return;
    this.ticks++;
    const wasPlaying = this.clock.playing;
    const { frame, from, to, ended } = this.clock.tick(now);
    if (wasPlaying && to > from) for (const s of this.live()) this.recorder.markPlayed(s.key, from, to, this.clock.nFrames);
    if (ended) this.recorder.record("pause", this.clipKey(), frame);
    let changed = this.dirty;
    for (const s of this.live()) changed = s.view.showFrame(Math.min(frame, s.clip.nFrames - 1)) || changed;
    if (changed || (this.viewState.follow && wasPlaying)) {
      this.surface.draw();
      this.renders++;
      this.syncControls(frame);
    }
    this.dirty = false;
  }

  attachOrbit(canvas) {
    let drag = null;
    canvas.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, y: e.clientY, az: this.viewState.azimuth, el: this.viewState.elevation };
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener("pointermove", (e) => {
      if (!drag) return;
      this.viewState.set({ azimuth: drag.az - (e.clientX - drag.x) * 0.01, elevation: drag.el + (e.clientY - drag.y) * 0.01 });
    });
    const end = () => (drag = null);
    canvas.addEventListener("pointerup", end);
    canvas.addEventListener("pointercancel", end);
    canvas.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.viewState.set({ zoom: this.viewState.zoom * Math.exp(e.deltaY * 0.001) });
    }, { passive: false });
  }

  onKey(e) {
    if (e.defaultPrevented || e.ctrlKey || e.metaKey || e.altKey || !this.clock) return;
    const t = e.target;
    if (t.closest?.("input, textarea, select, [data-ranking-form]") && t !== this.scrub) return;
    const keys = {
      " ": () => this.toggle(),
      ArrowLeft: () => this.step(-1),
      ArrowRight: () => this.step(1),
      l: () => this.setLoop(!this.loop),
      r: () => this.viewState.reset(),
      1: () => this.setSpeed(SPEEDS[0]),
      2: () => this.setSpeed(SPEEDS[1]),
      3: () => this.setSpeed(SPEEDS[2]),
    };
    const action = keys[e.key.length === 1 ? e.key.toLowerCase() : e.key];
    if (!action) return;
    if (t.tagName === "BUTTON" && (e.key === " " || e.key === "Enter")) return; // the button's own click
    e.preventDefault();
    action();
  }
}

/** Keyboard shortcuts anywhere on a page with a single player or grid (not while typing). */
export function installPageShortcuts() {
  document.addEventListener("keydown", (e) => {
    if (controllers.length !== 1 || e.defaultPrevented) return;
    const c = controllers[0];
    if (c.root.contains(e.target)) return; // handled there
    if (e.target.closest?.("input, textarea, select, button, a, [data-ranking-form], [contenteditable]")) return;
    c.onKey(e);
  });
}

export function mountPlayers(root = document) {
  const made = [];
  for (const grid of root.querySelectorAll(".motion-grid:not(.mp-grid)")) {
    made.push(new Controller(grid, [...grid.querySelectorAll(".motion-player")], { grid: true }));
  }
  for (const p of root.querySelectorAll(".motion-player:not(.mp-player)")) {
    if (!p.closest(".motion-grid")) made.push(new Controller(p, [p]));
  }
  publishHooks(pageRecorder());
  return made;
}
