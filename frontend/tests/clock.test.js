import { describe, expect, it } from "vitest";
import { Clock, frameForTime, frameAtPosition } from "../src/clock.js";

describe("frameForTime", () => {
  it.each([
    // ms, fps, speed, nFrames, loop, frame
    [0, 20, 1, 196, true, 0],
    [49, 20, 1, 196, true, 0],
    [50, 20, 1, 196, true, 1],
    [1000, 20, 1, 196, true, 20],
    [1000, 20, 0.5, 196, true, 10],
    [1000, 20, 2, 196, true, 40],
    [9800, 20, 1, 196, true, 0], // wrapped
    [10050, 20, 1, 196, true, 5],
    [10050, 20, 1, 196, false, 195], // held on the last frame
    [1000, 12.5, 1, 100, true, 12],
    [1000, 12.5, 2, 100, true, 25],
    [-30, 20, 1, 196, true, 0],
  ])("%d ms at %d fps ×%d (%d frames, loop %s) -> %d", (ms, fps, speed, n, loop, frame) => {
    expect(frameForTime(ms, fps, speed, n, loop)).toBe(frame);
  });

  it("never drifts from the exact rate over long plays", () => {
    // 2 hours at 20 fps: floating error must not lose a frame
    expect(frameAtPosition((7200 * 1000 / 1000) * 20, 1e9, true)).toBe(144000);
  });
});

describe("Clock", () => {
  it("plays from timestamps, whatever the tick rate", () => {
    const c = new Clock({ fps: 20, nFrames: 196, playing: true, now: 1000 });
    expect(c.frame(1000)).toBe(0);
    // a 144 Hz display and a 20 Hz one agree on the frame at any time
    expect(c.frame(1000 + 2500)).toBe(50);
    const c2 = new Clock({ fps: 20, nFrames: 196, playing: true, now: 1000 });
    for (let k = 0; k <= 360; k++) {
      const t = 1000 + (k * 1000) / 144;
      expect(c.tick(t).frame).toBe(Math.floor((t - 1000) / 50 + 1e-9));
      if (k % 7 === 0) expect(c2.tick(t).frame).toBe(c.frame(t)); // a slower display, same frames
    }
    expect(c.frame(3500)).toBe(50);
  });

  it("pauses, seeks and steps", () => {
    const c = new Clock({ fps: 20, nFrames: 100, playing: true, now: 0 });
    c.pause(1000);
    expect(c.frame(5000)).toBe(20);
    c.seek(70.4, 5000);
    expect(c.frame(9000)).toBe(70);
    c.step(1, 9000);
    expect(c.frame(9000)).toBe(71);
    c.step(-5, 9000);
    expect(c.frame(9000)).toBe(66);
    c.seek(500, 9000);
    expect(c.frame(9000)).toBe(99);
    c.play(10000);
    expect(c.frame(10050)).toBe(0); // looped past the end
  });

  it("changes speed mid-play without jumping", () => {
    const c = new Clock({ fps: 20, nFrames: 1000, playing: true, now: 0 });
    expect(c.frame(1000)).toBe(20);
    c.setSpeed(2, 1000);
    expect(c.frame(1000)).toBe(20);
    expect(c.frame(2000)).toBe(60);
    c.setSpeed(0.5, 2000);
    expect(c.frame(4000)).toBe(80);
  });

  it("stops on the last frame without loop and restarts on play", () => {
    const c = new Clock({ fps: 10, nFrames: 10, loop: false, playing: true, now: 0 });
    expect(c.tick(500)).toMatchObject({ frame: 5, ended: false });
    const end = c.tick(5000);
    expect(end).toMatchObject({ frame: 9, ended: true, to: 9 });
    expect(c.playing).toBe(false);
    c.play(6000);
    expect(c.frame(6000)).toBe(0);
  });

  it("never runs backwards for a timestamp older than the anchor", () => {
    const c = new Clock({ fps: 20, nFrames: 50, playing: true, now: 1000 });
    expect(c.tick(650)).toMatchObject({ frame: 0, from: 0, to: 0 });
    expect(c.tick(1100).from).toBe(0);
  });

  it("reports the positions passed between ticks", () => {
    const c = new Clock({ fps: 20, nFrames: 50, playing: true, now: 0 });
    c.tick(0);
    const t = c.tick(260);
    expect(t.from).toBe(0);
    expect(t.to).toBeCloseTo(5.2);
    c.seek(30, 300);
    expect(c.tick(300)).toMatchObject({ from: 30, to: 30 });
  });
});
