"""Helpers for building deliberately wrong .mclip files in tests."""
import zlib

from worker.motion import clip_format

HEADER_FIELDS = ["magic", "version", "skeleton", "flags", "t", "j", "res", "fps", "scale", "ox", "oy", "oz", "crc"]


def patched_header(data: bytes, **fields) -> bytes:
    """Rewrite header fields and fix the checksum, as a buggy (not a corrupting) writer would."""
    values = dict(zip(HEADER_FIELDS, clip_format.HEADER.unpack_from(data)))
    values.update(fields)
    payload = data[clip_format.HEADER_SIZE:]
    values["crc"] = zlib.crc32(payload)
    return clip_format.HEADER.pack(*[values[k] for k in HEADER_FIELDS]) + payload
