"""Loading, validating and saving motion arrays (``.npy`` / ``.npz``), safely.

Uploads come from researchers' machines, so nothing here ever unpickles: object arrays and raw pickles
are refused with a message, headers are checked against the data actually present (truncated files),
sizes are capped before anything is decompressed, and shapes / values / scales are validated with an
error that names the problem and, when known, the file.
"""
from __future__ import annotations

import ast
import io
import os
import zipfile
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .skeleton import HUMANML3D, KIT, Skeleton, get_skeleton

__all__ = [
    "MotionFormatError",
    "body_height",
    "load_array",
    "load_features",
    "load_joints",
    "save_features",
    "save_joints",
    "validate_features",
    "validate_joints",
]

DEFAULT_MAX_BYTES = 50 * 2 ** 20
_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = b"PK\x03\x04"
_PREFERRED_NPZ_KEYS = ("joints", "positions", "features", "motion", "data", "arr_0")


class MotionFormatError(ValueError):
    """A motion file or array that cannot be used; the message says what is wrong (and where)."""

    def __init__(self, message: str, *, name: str | None = None):
        self.name = name
        self.problem = message
        super().__init__(f"{name}: {message}" if name else message)


def _read_source(src, max_bytes: int, name: str | None) -> tuple[bytes, str | None]:
    if isinstance(src, (bytes, bytearray, memoryview)):
        data = bytes(src)
    elif isinstance(src, (str, os.PathLike)):
        path = Path(src)
        name = name or path.name
        if not path.is_file():
            raise MotionFormatError("file not found", name=str(path))
        size = path.stat().st_size
        if size > max_bytes:
            raise MotionFormatError(f"file is {size} bytes, larger than the {max_bytes}-byte limit", name=name)
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    elif hasattr(src, "read"):
        fh: BinaryIO = src
        name = name or getattr(fh, "name", None)
        if isinstance(name, int):
            name = None
        if name is not None:
            name = os.path.basename(str(name))
        data = fh.read(max_bytes + 1)
        if isinstance(data, str):
            raise MotionFormatError("file object is open in text mode; open it in binary mode ('rb')", name=name)
    else:
        raise TypeError(f"load_array needs a path, bytes or a binary file object, not {type(src).__name__}")
    if len(data) > max_bytes:
        raise MotionFormatError(f"file is larger than the {max_bytes}-byte limit", name=name)
    return data, name


def _parse_npy(data: bytes, name: str | None, what: str = "file") -> np.ndarray:
    if not data.startswith(_NPY_MAGIC):
        raise MotionFormatError(f"{what} is not a NumPy .npy array", name=name)
    if len(data) < 10:
        raise MotionFormatError(f"{what} is truncated (incomplete .npy header)", name=name)
    major = data[6]
    if major == 1:
        hlen = int.from_bytes(data[8:10], "little")
        start = 10
    elif major in (2, 3):
        if len(data) < 12:
            raise MotionFormatError(f"{what} is truncated (incomplete .npy header)", name=name)
        hlen = int.from_bytes(data[8:12], "little")
        start = 12
    else:
        raise MotionFormatError(f"{what} has an unknown .npy format version {major}", name=name)
    if len(data) < start + hlen:
        raise MotionFormatError(f"{what} is truncated (incomplete .npy header)", name=name)
    try:
        header = ast.literal_eval(data[start:start + hlen].decode("latin1"))
        descr, fortran, shape = header["descr"], bool(header["fortran_order"]), tuple(header["shape"])
        dtype = np.dtype(np.lib.format.descr_to_dtype(descr))
    except (ValueError, SyntaxError, KeyError, TypeError) as exc:  # malformed header
        raise MotionFormatError(f"{what} has a malformed .npy header ({exc})", name=name) from None
    if dtype.hasobject:
        raise MotionFormatError(
            f"{what} holds a pickled object array; only numeric arrays are accepted (pickles are never loaded)",
            name=name)
    if dtype.kind not in "biuf":
        raise MotionFormatError(f"{what} has dtype {dtype}; a numeric (float or integer) array is needed", name=name)
    if any((not isinstance(s, int)) or s < 0 for s in shape):
        raise MotionFormatError(f"{what} has an invalid shape {shape}", name=name)
    count = int(np.prod(shape, dtype=np.int64)) if shape else 1
    need = count * dtype.itemsize
    body = data[start + hlen:]
    if len(body) < need:
        raise MotionFormatError(
            f"{what} is truncated: its header promises shape {shape} {dtype} ({need} bytes) but only "
            f"{len(body)} bytes of data follow", name=name)
    arr = np.frombuffer(body, dtype=dtype, count=count)
    arr = arr.reshape(shape, order="F" if fortran else "C")
    return np.array(arr)  # own, writable, native layout


def load_array(src, *, max_bytes: int = DEFAULT_MAX_BYTES, name: str | None = None) -> np.ndarray:
    """Load one numeric array from a ``.npy`` or ``.npz`` (path, bytes or binary file object).

    Never unpickles. A ``.npz`` with several arrays must have one named joints/positions/features/motion/
    data/arr_0. Raises :class:`MotionFormatError` for pickles, object arrays, truncated files,
    non-NumPy files and files over ``max_bytes`` (the uncompressed size of ``.npz`` members counts)."""
    data, name = _read_source(src, max_bytes, name)
    if not data:
        raise MotionFormatError("file is empty", name=name)
    if data.startswith(_NPY_MAGIC):
        return _parse_npy(data, name)
    if data.startswith((_ZIP_MAGIC, b"PK\x05\x06")):
        try:
            zf = zipfile.ZipFile(io.BytesIO(data))
            infos = [i for i in zf.infolist() if not i.is_dir()]
        except (zipfile.BadZipFile, EOFError, OSError):
            raise MotionFormatError("file is a truncated or corrupt .npz archive", name=name) from None
        if not infos:
            raise MotionFormatError(".npz archive holds no arrays", name=name)
        total = sum(i.file_size for i in infos)
        if total > max_bytes:
            raise MotionFormatError(
                f".npz archive unpacks to {total} bytes, larger than the {max_bytes}-byte limit", name=name)
        members = {i.filename.removesuffix(".npy"): i for i in infos}
        if len(members) == 1:
            key = next(iter(members))
        else:
            key = next((k for k in _PREFERRED_NPZ_KEYS if k in members), None)
            if key is None:
                raise MotionFormatError(
                    f".npz archive holds several arrays ({', '.join(sorted(members))}); name the motion "
                    f"'joints' or 'features'", name=name)
        try:
            blob = zf.read(members[key])
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as exc:
            raise MotionFormatError(f".npz member {key!r} is corrupt or truncated ({exc})", name=name) from None
        return _parse_npy(blob, name, what=f".npz member {key!r}")
    if data[:1] == b"\x80" or data[:2] in (b"(l", b"(d", b"(i", b"cn", b"]q", b"}q"):
        raise MotionFormatError("file is a Python pickle; pickled payloads are refused, save with numpy.save",
                                name=name)
    head = data[:16]
    hint = ""
    try:
        text = head.decode("utf-8")
        if text.strip().startswith(("{", "[")):
            hint = " (looks like JSON)"
        elif text.isprintable():
            hint = " (looks like text, e.g. CSV)"
    except UnicodeDecodeError:
        pass
    raise MotionFormatError(f"not a NumPy .npy/.npz file{hint}", name=name)


def body_height(joints: np.ndarray, skeleton: Skeleton) -> float:
    """Pose-independent body size: median (over frames) length of the foot-to-head path through the
    skeleton (leg chain + spine chain), in the array's units."""
    joints = np.asarray(joints, dtype=np.float64)
    bones = np.linalg.norm(joints[:, 1:] - joints[:, skeleton.parents[1:]], axis=-1)  # (T, J-1)
    med = np.concatenate([[0.0], np.median(bones, axis=0)])
    leg, spine = skeleton.kinematic_chain[0], skeleton.kinematic_chain[2]
    return float(sum(med[j] for j in leg[1:]) + sum(med[j] for j in spine[1:]))


def _as_float_array(arr, name: str | None) -> np.ndarray:
    if isinstance(arr, np.ndarray) and arr.dtype.hasobject:
        raise MotionFormatError("array holds Python objects; a numeric array is needed", name=name)
    try:
        a = np.asarray(arr)
    except (ValueError, TypeError) as exc:
        raise MotionFormatError(f"cannot be read as an array ({exc})", name=name) from None
    if a.dtype.kind not in "biuf":
        raise MotionFormatError(f"array has dtype {a.dtype}; a numeric array is needed", name=name)
    return a


def validate_joints(arr, *, name: str | None = None) -> tuple[np.ndarray, Skeleton]:
    """Check a joints clip: shape (T,J,3) (or (T,J*3)) with J = 22 (HumanML3D) or 21 (KIT-ML), T >= 2,
    finite values, and a body 0.3-3 m tall (metres, y up). Returns (float32 (T,J,3), skeleton)."""
    a = _as_float_array(arr, name)
    if a.ndim == 2 and a.shape[1] in (66, 63):
        a = a.reshape(a.shape[0], -1, 3)
    if a.ndim != 3 or a.shape[-1] != 3:
        extra = ""
        if a.ndim == 2 and a.shape[1] in (HUMANML3D.feature_dim, KIT.feature_dim):
            extra = f" ((T,{a.shape[1]}) looks like a features array, not joints)"
        raise MotionFormatError(f"joints must have shape (T, J, 3); got {a.shape}{extra}", name=name)
    t, j, _ = a.shape
    if j not in (22, 21):
        hint = " (SMPL-H/SMPL-X joints: keep the first 22)" if j in (24, 52, 55, 127) else ""
        raise MotionFormatError(f"joints must have 22 (HumanML3D) or 21 (KIT-ML) joints; got {j}{hint}", name=name)
    if t < 2:
        raise MotionFormatError(f"a clip needs at least 2 frames; got {t}", name=name)
    a = a.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        frame = int(np.argwhere(bad)[0][0])
        kind = "NaN" if np.isnan(a).any() else "infinite"
        raise MotionFormatError(f"joints contain {kind} values (first at frame {frame})", name=name)
    sk = get_skeleton(j)
    h = body_height(a, sk)
    if h > 3.0:
        if 30.0 <= h <= 300.0:
            unit = "centimetres: divide by 100"
        elif 300.0 < h <= 3000.0:
            unit = "millimetres" + (" (KIT-ML's own unit)" if j == 21 else "") + ": divide by 1000"
        else:
            unit = "an unknown unit"
        raise MotionFormatError(
            f"the body is {h:.3g} units tall, more than 3 m: metres are expected; this looks like {unit}", name=name)
    if h < 0.3:
        raise MotionFormatError(
            f"the body is {h:.3g} units tall, less than 0.3 m: metres are expected (normalised or wrongly scaled "
            f"joints?)", name=name)
    return a.astype(np.float32), sk


def validate_features(arr, *, name: str | None = None) -> tuple[np.ndarray, Skeleton]:
    """Check a features clip: shape (T,D) with D = 263 (HumanML3D) or 251 (KIT-ML), T >= 1, finite.
    Returns (float32 (T,D), skeleton)."""
    a = _as_float_array(arr, name)
    if a.ndim != 2:
        extra = " (looks like joints, not features)" if a.ndim == 3 and a.shape[-1] == 3 else ""
        raise MotionFormatError(f"features must have shape (T, 263) or (T, 251); got {a.shape}{extra}", name=name)
    t, d = a.shape
    if d not in (HUMANML3D.feature_dim, KIT.feature_dim):
        raise MotionFormatError(
            f"features must have 263 (HumanML3D) or 251 (KIT-ML) dimensions; got {d}", name=name)
    if t < 1:
        raise MotionFormatError("features have no frames", name=name)
    a = a.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        frame, dim = (int(x) for x in np.argwhere(bad)[0])
        raise MotionFormatError(f"features contain NaN or infinite values (first at frame {frame}, dim {dim})",
                                name=name)
    return a.astype(np.float32), get_skeleton(d)


def load_joints(src, *, max_bytes: int = DEFAULT_MAX_BYTES, name: str | None = None):
    """load_array + validate_joints."""
    if name is None and isinstance(src, (str, os.PathLike)):
        name = Path(src).name
    return validate_joints(load_array(src, max_bytes=max_bytes, name=name), name=name)


def load_features(src, *, max_bytes: int = DEFAULT_MAX_BYTES, name: str | None = None):
    """load_array + validate_features."""
    if name is None and isinstance(src, (str, os.PathLike)):
        name = Path(src).name
    return validate_features(load_array(src, max_bytes=max_bytes, name=name), name=name)


def _save(path, arr: np.ndarray, key: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".npz":
        np.savez_compressed(path, **{key: arr})
    else:
        with open(path, "wb") as fh:  # exact name (np.save would append .npy)
            np.save(fh, arr, allow_pickle=False)


def save_joints(path, joints) -> None:
    """Validate and save a joints clip as float32 ``.npy`` (or ``.npz`` with key 'joints')."""
    arr, _ = validate_joints(joints, name=os.path.basename(str(path)))
    _save(path, arr, "joints")


def save_features(path, features) -> None:
    """Validate and save a features clip as float32 ``.npy`` (or ``.npz`` with key 'features')."""
    arr, _ = validate_features(features, name=os.path.basename(str(path)))
    _save(path, arr, "features")
