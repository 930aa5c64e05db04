// What the rater did, sent with the ranking in the hidden `events` field (format in docs/platform.md, "Playback events"):
// whether the ranking was touched and how, how much of each clip was played, and a capped event log.

export const LOG_CAP = 500;

export class PlaybackRecorder {
  constructor(now = () => performance.now()) {
    this.now = now;
    this.t0 = now();
    this.touched = false;
    this.input = "none";
    this.clips = new Map(); // key -> {seen: Uint8Array, count, completed}
    this.log = [];
    this.dropped = 0;
    this.listeners = new Set();
  }

  register(key, nFrames) {
    if (!this.clips.has(key)) this.clips.set(key, { seen: new Uint8Array(nFrames), count: 0, completed: false });
    this._changed();
  }

  /** Frames the clock played over: absolute positions (from, to] on a clock of `clockFrames` frames
   * (the longest clip of a grid); a shorter clip holds its last frame. `startFrame` marks the frame
   * playback started on. */
  markPlayed(key, from, to, clockFrames, startFrame = null) {
    const clip = this.clips.get(key);
    if (!clip) return;
    const n = clip.seen.length;
    const mark = (f) => {
      const idx = Math.min(f, n - 1);
      if (!clip.seen[idx]) {
        clip.seen[idx] = 1;
        clip.count++;
      }
      if (idx === n - 1) clip.completed = true;
    };
    if (startFrame !== null) mark(startFrame);
    const a = Math.floor(from + 1e-9) + 1;
    const b = Math.floor(to + 1e-9);
    if (b < a) return;
    if (b - a + 1 >= clockFrames) {
      for (let f = 0; f < clockFrames; f++) mark(f);
    } else {
      for (let p = a; p <= b; p++) mark(((p % clockFrames) + clockFrames) % clockFrames);
    }
    this._changed();
  }

  record(type, key, value) {
    if (this.log.length >= LOG_CAP) this.dropped++;
    else this.log.push([Math.round(this.now() - this.t0), type, key, value]);
    this._changed();
  }

  rankingChanged(input, value) {
    this.touched = true;
    this.input = input;
    this.record("rank", null, value);
  }

  played() {
    const out = {};
    for (const [key, c] of this.clips) {
      out[key] = { fraction: Math.round((c.count / c.seen.length) * 1000) / 1000, completed: c.completed };
    }
    return out;
  }

  toJSON() {
    const out = { touched: this.touched, input: this.input, played: this.played(), log: this.log };
    if (this.dropped) out.log_dropped = this.dropped;
    return out;
  }

  onChange(fn) {
    this.listeners.add(fn);
    return () => this.listeners.delete(fn);
  }

  _changed() {
    for (const fn of this.listeners) fn(this);
  }
}

let recorder = null;
/** One recorder per page, shared by every player and the ranking form (tests read it through
 * window.motionEvalHooks, hooks.js). */
export function pageRecorder() {
  if (!recorder) recorder = new PlaybackRecorder();
  return recorder;
}
