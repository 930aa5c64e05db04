"""Motion arrays inside JSON Celery messages: compact, typed, never pickled.

A clip travels as ``{"shape": [T, J, 3], "dtype": "int16", "unit": "mm", "b64": "<base64>"}`` (little-endian,
C order): int16 millimetres are 2 bytes per value and exact to 0.5 mm, which is far below what a skeleton
player shows. ``"dtype": "float16", "unit": "m"`` is accepted too (for motions that leave ±32 m). Both ends
(the torch worker and the Django backend) use these two functions, so the format has one definition.
"""
from __future__ import annotations

import base64

import numpy as np

INT16_MM = ("int16", "mm")
FLOAT16_M = ("float16", "m")
_FORMATS = {INT16_MM: ("<i2", 1000.0), FLOAT16_M: ("<f2", 1.0)}
MAX_VALUES = 20_000_000  # 40 MB of int16: far more than any clip (10 min at 20 fps is 0.8 M values)


class WireError(ValueError):
    """An encoded array that cannot be decoded; the message says which field is wrong."""


def encode_joints(joints, fmt: tuple[str, str] = INT16_MM) -> dict:
    """Joints in metres (any shape, finite) → the JSON-able dict above."""
    arr = np.asarray(joints, dtype=np.float64)
    if not np.isfinite(arr).all():
        raise WireError("joints contain NaN or infinite values")
    dtype, scale = _FORMATS[fmt]
    scaled = arr * scale
    if fmt == INT16_MM and np.abs(scaled).max(initial=0) > 32767:
        fmt, (dtype, scale) = FLOAT16_M, _FORMATS[FLOAT16_M]  # beyond ±32.7 m: keep the range, lose precision
        scaled = arr
    data = np.ascontiguousarray(np.rint(scaled) if fmt == INT16_MM else scaled).astype(dtype).tobytes()
    return {"shape": list(arr.shape), "dtype": fmt[0], "unit": fmt[1], "b64": base64.b64encode(data).decode("ascii")}


def decode_joints(obj, *, name: str = "array") -> np.ndarray:
    """The dict above → float32 metres; every malformed field is refused with a message naming it."""
    if not isinstance(obj, dict):
        raise WireError(f"{name}: expected an object with shape, dtype, unit and b64, got {type(obj).__name__}")
    missing = [k for k in ("shape", "dtype", "unit", "b64") if k not in obj]
    if missing:
        raise WireError(f"{name}: missing {', '.join(missing)}")
    fmt = (obj["dtype"], obj["unit"])
    if fmt not in _FORMATS:
        raise WireError(f"{name}: dtype/unit {fmt[0]}/{fmt[1]} not supported (use int16/mm or float16/m)")
    shape = obj["shape"]
    if not isinstance(shape, list) or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                              for s in shape):
        raise WireError(f"{name}: shape must be a list of non-negative integers, got {shape!r}")
    n = int(np.prod(shape)) if shape else 1
    if n > MAX_VALUES:
        raise WireError(f"{name}: {n} values is more than the {MAX_VALUES} a message may carry")
    if not isinstance(obj["b64"], str):
        raise WireError(f"{name}: b64 must be a base64 string")
    try:
        raw = base64.b64decode(obj["b64"].encode("ascii"), validate=True)
    except (ValueError, UnicodeEncodeError) as exc:
        raise WireError(f"{name}: b64 is not valid base64 ({exc})") from exc
    dtype, scale = _FORMATS[fmt]
    if len(raw) != n * 2:
        raise WireError(f"{name}: {len(raw)} bytes of data, but shape {shape} of {fmt[0]} needs {n * 2}")
    arr = np.frombuffer(raw, dtype=dtype).reshape(shape).astype(np.float32)
    if not np.isfinite(arr).all():
        raise WireError(f"{name}: contains NaN or infinite values")
    return arr / np.float32(scale) if scale != 1.0 else arr
