import { describe, expect, it } from "vitest";
import { readFileSync } from "node:fs";
import { decodeClip, ClipError, HEADER_SIZE, crc32 } from "../src/clipformat.js";

// Written by worker/motion/clip_format.py (tests/unit/clipformat/test_frontend_fixture.py checks it).
const bytes = new Uint8Array(readFileSync(new URL("./fixtures/kit_walk_6.mclip", import.meta.url)));
const expected = JSON.parse(readFileSync(new URL("./fixtures/kit_walk_6.json", import.meta.url), "utf8"));

function withHeader(patch) {
  const copy = bytes.slice();
  const view = new DataView(copy.buffer);
  patch(view, copy);
  view.setUint32(36, crc32(copy.subarray(HEADER_SIZE)), true);
  return copy;
}

describe("decodeClip", () => {
  it("decodes what the Python encoder wrote", () => {
    const clip = decodeClip(bytes.buffer.slice(bytes.byteOffset, bytes.byteOffset + bytes.byteLength));
    expect([clip.skeleton, clip.fps, clip.nFrames, clip.nJoints]).toEqual(["kit", 12.5, 6, 21]);
    expect(clip.positions.length).toBe(6 * 21 * 3);
    const worst = Math.max(...clip.positions.map((v, i) => Math.abs(v - expected.positions[i])));
    expect(worst).toBeLessThan(1e-5);
  });

  it("accepts a Uint8Array view into a larger buffer", () => {
    const big = new Uint8Array(bytes.length + 8);
    big.set(bytes, 8);
    expect(decodeClip(big.subarray(8)).nFrames).toBe(6);
  });

  it("names a truncated file", () => {
    expect(() => decodeClip(bytes.slice(0, 500))).toThrow(/truncated: expected 796 bytes, got 500/);
    expect(() => decodeClip(bytes.slice(0, 10))).toThrow(/shorter than the 40-byte header/);
  });

  it("refuses extra bytes, bad magic, unknown version and corruption", () => {
    const longer = new Uint8Array(bytes.length + 2);
    longer.set(bytes);
    expect(() => decodeClip(longer)).toThrow(/longer than its header says/);
    const wrongMagic = bytes.slice();
    wrongMagic[0] = 0x50;
    expect(() => decodeClip(wrongMagic)).toThrow(/bad magic/);
    expect(() => decodeClip(withHeader((v) => v.setUint8(4, 7)))).toThrow(/version 7/);
    const flipped = bytes.slice();
    flipped[300] ^= 0xff;
    expect(() => decodeClip(flipped)).toThrow(/checksum/);
  });

  it("refuses a clip with 0 frames or a broken header", () => {
    const empty = withHeader((v) => v.setUint32(8, 0, true)).slice(0, HEADER_SIZE);
    expect(() => decodeClip(empty)).toThrow(/no frames/);
    expect(() => decodeClip(withHeader((v) => v.setFloat32(16, NaN, true)))).toThrow(/fps or scale/);
  });

  it("refuses the NaN marker and says where", () => {
    const marked = withHeader((v) => v.setInt16(HEADER_SIZE + 2 * (3 * 21 * 3 + 4), -32768, true));
    expect(() => decodeClip(marked)).toThrow(ClipError);
    expect(() => decodeClip(marked)).toThrow(/NaN\) positions \(first at frame 3\)/);
  });
});
