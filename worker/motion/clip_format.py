"""The `.mclip` binary clip format: what browsers download to play a motion (pure NumPy).

Layout (little-endian), version 1:

    offset size  field
    0      4     magic b"MCLP"
    4      1     version (1)
    5      1     skeleton id (0 custom, 1 humanml3d, 2 kit)
    6      2     flags (0; reserved)
    8      4     n_frames  (uint32, >= 1)
    12     2     n_joints  (uint16, >= 1)
    14     2     reserved (0)
    16     4     fps       (float32, > 0)
    20     4     scale     (float32, metres per unit; 0.001 = millimetres)
    24     12    origin    (3 x float32, metres)
    36     4     CRC-32 of the payload (zlib.crc32)
    40     ...   payload: int16[n_frames][n_joints][3], position = origin + value * scale

The origin is the centre of the clip's bounding box, so millimetres fit int16 for any clip up to 65 m
across; larger clips get a coarser scale. -32768 never encodes a position: it marks a missing
(non-finite) value, which decoders refuse. A 196-frame HumanML3D clip is 25,912 bytes.
"""
import struct
import zlib

import numpy as np

MAGIC = b"MCLP"
VERSION = 1
HEADER = struct.Struct("<4sBBHIHHff3fI")
HEADER_SIZE = HEADER.size  # 40
SKELETON_IDS = {"custom": 0, "humanml3d": 1, "kit": 2}
SKELETON_NAMES = {v: k for k, v in SKELETON_IDS.items()}
INVALID = -32768
_LIMIT = 32767
DEFAULT_SCALE = 0.001
MEDIA_TYPE = "application/vnd.motioneval.mclip"


class ClipFormatError(ValueError):
    """The bytes are not a valid clip, or the joints cannot be encoded; the message says why."""


def encode(joints, skeleton: str, fps: float, *, invalid: str = "raise") -> bytes:
    """(T, J, 3) positions in metres -> .mclip bytes.

    invalid="raise" refuses NaN/inf; invalid="mark" writes them as the missing-value marker (only for
    producing broken test files: every decoder refuses such a clip)."""
    a = np.asarray(joints, dtype=np.float64)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ClipFormatError(f"joints must have shape (frames, joints, 3), got {a.shape}")
    t, j, _ = a.shape
    if t == 0:
        raise ClipFormatError("the clip has no frames")
    if j == 0 or j > 0xFFFF:
        raise ClipFormatError(f"unsupported number of joints: {j}")
    if skeleton not in SKELETON_IDS:
        raise ClipFormatError(f"unknown skeleton {skeleton!r}; expected one of {sorted(SKELETON_IDS)}")
    if not (np.isfinite(fps) and fps > 0):
        raise ClipFormatError(f"fps must be a positive number, got {fps!r}")
    finite = np.isfinite(a).all(axis=2)
    if not finite.all():
        if invalid != "mark":
            frame = int(np.argwhere(~finite)[0][0])
            raise ClipFormatError(f"the clip contains NaN or infinite positions (first at frame {frame})")
        if not finite.any():
            raise ClipFormatError("the clip contains no finite position")
    good = a[finite]
    lo, hi = good.min(axis=0), good.max(axis=0)
    origin = ((lo + hi) / 2).astype(np.float32)
    half_extent = float(np.max(hi - lo)) / 2
    scale = np.float32(max(DEFAULT_SCALE, half_extent / (_LIMIT - 1)))
    q = np.rint((np.where(finite[..., None], a, 0.0) - origin.astype(np.float64)) / np.float64(scale))
    q = np.clip(q, -_LIMIT, _LIMIT).astype("<i2")
    q[~finite] = INVALID
    payload = q.tobytes()
    header = HEADER.pack(MAGIC, VERSION, SKELETON_IDS[skeleton], 0, t, j, 0, float(fps), float(scale),
                         *origin.tolist(), zlib.crc32(payload))
    return header + payload


def decode(data: bytes) -> dict:
    """.mclip bytes -> {"skeleton", "fps", "n_frames", "n_joints", "scale", "joints": (T, J, 3) float32}."""
    data = bytes(data)
    if len(data) < HEADER_SIZE:
        raise ClipFormatError(f"the clip file is truncated: {len(data)} bytes is shorter than the {HEADER_SIZE}-byte header")
    magic, version, skel, _flags, t, j, _res, fps, scale, ox, oy, oz, crc = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ClipFormatError("not a MotionEval clip (bad magic number)")
    if version != VERSION:
        raise ClipFormatError(f"unsupported clip format version {version} (this reader knows {VERSION})")
    if skel not in SKELETON_NAMES:
        raise ClipFormatError(f"unknown skeleton id {skel}")
    if t == 0:
        raise ClipFormatError("the clip has no frames")
    if j == 0:
        raise ClipFormatError("the clip has no joints")
    if not (np.isfinite(fps) and fps > 0) or not (np.isfinite(scale) and scale > 0):
        raise ClipFormatError("the clip header is corrupted (fps or scale is not a positive number)")
    expected = HEADER_SIZE + t * j * 3 * 2
    if len(data) != expected:
        what = "truncated" if len(data) < expected else "longer than its header says"
        raise ClipFormatError(f"the clip file is {what}: expected {expected} bytes, got {len(data)}")
    payload = data[HEADER_SIZE:]
    if zlib.crc32(payload) != crc:
        raise ClipFormatError("the clip file is corrupted (checksum mismatch)")
    q = np.frombuffer(payload, dtype="<i2").reshape(t, j, 3)
    if (q == INVALID).any():
        frame = int(np.argwhere((q == INVALID).any(axis=(1, 2)))[0][0])
        raise ClipFormatError(f"the clip contains missing (NaN) positions (first at frame {frame})")
    joints = (np.array([ox, oy, oz], np.float32) + q.astype(np.float32) * np.float32(scale)).astype(np.float32)
    return {"skeleton": SKELETON_NAMES[skel], "fps": float(fps), "n_frames": int(t), "n_joints": int(j),
            "scale": float(scale), "joints": joints}
