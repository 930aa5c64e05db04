// The playback clock: frame from timestamps (never from counting display frames), so playback runs at
// the clip's rate whatever the display refresh. Positions are in (fractional) frames since frame 0.

export const SPEEDS = [0.5, 1, 2];

/** Frame shown `elapsedMs` after playing from frame 0 at `speed`. */
export function frameForTime(elapsedMs, fps, speed, nFrames, loop) {
  return frameAtPosition((Math.max(0, elapsedMs) / 1000) * fps * speed, nFrames, loop);
}

export function frameAtPosition(position, nFrames, loop) {
  const f = Math.floor(position + 1e-9);
  if (loop) return ((f % nFrames) + nFrames) % nFrames;
  return Math.min(Math.max(f, 0), nFrames - 1);
}

export class Clock {
  constructor({ fps, nFrames, speed = 1, loop = true, playing = false, now = 0 }) {
    this.fps = fps;
    this.nFrames = nFrames;
    this.speed = speed;
    this.loop = loop;
    this.playing = false;
    this.anchorPos = 0;
    this.anchorTime = now;
    this.ticked = { frame: 0, from: 0, to: 0, ended: false };
    if (playing) this.play(now);
  }

  position(now) {
    if (!this.playing) return this.anchorPos;
    // a rAF timestamp can be older than the performance.now() the clock was anchored at
    return this.anchorPos + (Math.max(0, now - this.anchorTime) / 1000) * this.fps * this.speed;
  }

  frame(now) {
    return frameAtPosition(this.position(now), this.nFrames, this.loop);
  }

  /** Advance to `now`: stops at the last frame when not looping. Returns {frame, from, to, ended}:
   * the absolute positions passed since the previous tick are (from, to]. The same object each time
   * (overwritten by the next tick), so a display frame allocates nothing. */
  tick(now) {
    const from = this.lastPos ?? this.position(now);
    let to = this.position(now);
    let ended = false;
    if (this.playing && !this.loop && to >= this.nFrames - 1) {
      to = this.nFrames - 1;
      this._reanchor(to, now);
      this.playing = false;
      ended = true;
    }
    this.lastPos = to;
    const t = this.ticked;
    t.frame = frameAtPosition(to, this.nFrames, this.loop);
    t.from = from;
    t.to = to;
    t.ended = ended;
    return t;
  }

  _reanchor(pos, now) {
    this.anchorPos = pos;
    this.anchorTime = now;
    this.lastPos = pos;
  }

  play(now) {
    if (this.playing) return;
    let pos = this.frame(now);
    if (!this.loop && pos >= this.nFrames - 1) pos = 0; // play again from the start
    this._reanchor(pos, now);
    this.playing = true;
  }

  pause(now) {
    if (!this.playing) return;
    this._reanchor(this.frame(now), now);
    this.playing = false;
  }

  toggle(now) {
    this.playing ? this.pause(now) : this.play(now);
  }

  seek(frame, now) {
    const f = Math.min(Math.max(Math.round(frame), 0), this.nFrames - 1);
    this._reanchor(f, now);
  }

  step(delta, now) {
    this.pause(now);
    const f = this.frame(now) + delta;
    this.seek(this.loop ? ((f % this.nFrames) + this.nFrames) % this.nFrames : f, now);
  }

  setSpeed(speed, now) {
    const pos = this.position(now);
    this.speed = speed;
    this.anchorPos = pos;
    this.anchorTime = now;
  }

  setLoop(loop, now) {
    const f = this.frame(now);
    this.loop = loop;
    this._reanchor(f, now);
  }
}
