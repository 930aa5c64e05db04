// Decoder of the `.mclip` binary clip format (layout documented in worker/motion/clip_format.py).

export const HEADER_SIZE = 40;
export const VERSION = 1;
const SKELETONS = { 0: "custom", 1: "humanml3d", 2: "kit" };
const INVALID = -32768;

export class ClipError extends Error {
  constructor(message) {
    super(message);
    this.name = "ClipError";
  }
}

let crcTable = null;
export function crc32(bytes) {
  if (!crcTable) {
    crcTable = new Uint32Array(256);
    for (let n = 0; n < 256; n++) {
      let c = n;
      for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
      crcTable[n] = c >>> 0;
    }
  }
  let crc = 0xffffffff;
  for (let i = 0; i < bytes.length; i++) crc = crcTable[(crc ^ bytes[i]) & 0xff] ^ (crc >>> 8);
  return (crc ^ 0xffffffff) >>> 0;
}

/** ArrayBuffer -> {skeleton, fps, nFrames, nJoints, scale, positions: Float32Array(nFrames*nJoints*3)}. */
export function decodeClip(buffer) {
  const bytes = buffer instanceof Uint8Array ? buffer : new Uint8Array(buffer);
  if (bytes.length < HEADER_SIZE) {
    throw new ClipError(`the clip file is truncated: ${bytes.length} bytes is shorter than the ${HEADER_SIZE}-byte header`);
  }
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const magic = String.fromCharCode(bytes[0], bytes[1], bytes[2], bytes[3]);
  if (magic !== "MCLP") throw new ClipError("not a MotionEval clip (bad magic number)");
  const version = view.getUint8(4);
  if (version !== VERSION) throw new ClipError(`unsupported clip format version ${version} (this player knows ${VERSION})`);
  const skeleton = SKELETONS[view.getUint8(5)];
  if (!skeleton) throw new ClipError(`unknown skeleton id ${view.getUint8(5)}`);
  const nFrames = view.getUint32(8, true);
  const nJoints = view.getUint16(12, true);
  const fps = view.getFloat32(16, true);
  const scale = view.getFloat32(20, true);
  const origin = [view.getFloat32(24, true), view.getFloat32(28, true), view.getFloat32(32, true)];
  const crc = view.getUint32(36, true);
  if (nFrames === 0) throw new ClipError("the clip has no frames");
  if (nJoints === 0) throw new ClipError("the clip has no joints");
  if (!(fps > 0 && Number.isFinite(fps)) || !(scale > 0 && Number.isFinite(scale))) {
    throw new ClipError("the clip header is corrupted (fps or scale is not a positive number)");
  }
  const expected = HEADER_SIZE + nFrames * nJoints * 3 * 2;
  if (bytes.length !== expected) {
    const what = bytes.length < expected ? "truncated" : "longer than its header says";
    throw new ClipError(`the clip file is ${what}: expected ${expected} bytes, got ${bytes.length}`);
  }
  const payload = bytes.subarray(HEADER_SIZE);
  if (crc32(payload) !== crc) throw new ClipError("the clip file is corrupted (checksum mismatch)");
  const count = nFrames * nJoints * 3;
  const positions = new Float32Array(count);
  for (let i = 0; i < count; i++) {
    const q = view.getInt16(HEADER_SIZE + 2 * i, true);
    if (q === INVALID) {
      const frame = Math.floor(i / (nJoints * 3));
      throw new ClipError(`the clip contains missing (NaN) positions (first at frame ${frame})`);
    }
    positions[i] = origin[i % 3] + q * scale;
  }
  return { skeleton, fps, nFrames, nJoints, scale, positions };
}
