import io
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worker.motion import quaternion as Q
from worker.motion.io import (
    MotionFormatError,
    load_array,
    load_joints,
    save_features,
    save_joints,
    validate_features,
    validate_joints,
)
from worker.motion.skeleton import HUMANML3D, KIT


def _clip(sk=HUMANML3D, t=10, scale=1.0):
    quats = np.tile(Q.IDENTITY, (t, sk.n_joints, 1))
    root = np.tile([0, 0.95, 0], (t, 1)) + np.linspace(0, 1, t)[:, None] * [0, 0, 1]
    return (Q.forward_kinematics(sk, quats, root) * scale).astype(np.float32)


def _npy_bytes(arr, allow_pickle=False):
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=allow_pickle)
    return buf.getvalue()


def test_load_npy_path_fileobj_bytes(tmp_path):
    j = _clip()
    p = tmp_path / "clip.npy"
    np.save(p, j)
    np.testing.assert_array_equal(load_array(p), j)
    with open(p, "rb") as fh:
        np.testing.assert_array_equal(load_array(fh), j)
    np.testing.assert_array_equal(load_array(p.read_bytes()), j)
    # fortran order, float64, npz
    np.testing.assert_array_equal(load_array(_npy_bytes(np.asfortranarray(j.astype(np.float64)))), j)
    np.savez(tmp_path / "c.npz", joints=j, other=np.zeros(3))
    np.testing.assert_array_equal(load_array(tmp_path / "c.npz"), j)
    np.savez_compressed(tmp_path / "one.npz", whatever=j)
    np.testing.assert_array_equal(load_array(tmp_path / "one.npz"), j)


def test_load_refuses_pickles_and_objects(tmp_path):
    obj = np.array([{"a": 1}, None], dtype=object)
    with pytest.raises(MotionFormatError, match="pickled object array"):
        load_array(_npy_bytes(obj, allow_pickle=True), name="evil.npy")
    with pytest.raises(MotionFormatError, match="Python pickle"):
        load_array(pickle.dumps({"x": 1}), name="evil.pkl")
    buf = io.BytesIO()
    np.savez(buf, joints=obj, allow_pickle=True)
    with pytest.raises(MotionFormatError, match="pickled object array"):
        load_array(buf.getvalue())


def test_load_truncated_wrong_oversized(tmp_path):
    data = _npy_bytes(_clip())
    with pytest.raises(MotionFormatError, match=r"clip\.npy: .*truncated"):
        load_array(data[:-7], name="clip.npy")
    with pytest.raises(MotionFormatError, match="truncated"):
        load_array(data[:8])
    with pytest.raises(MotionFormatError, match="not a NumPy"):
        load_array(b"1,2,3\n4,5,6\n", name="x.csv")
    with pytest.raises(MotionFormatError, match="empty"):
        load_array(b"")
    with pytest.raises(MotionFormatError, match="larger than"):
        load_array(data, max_bytes=100)
    p = tmp_path / "big.npy"
    p.write_bytes(data)
    with pytest.raises(MotionFormatError, match="big.npy: .*larger than"):
        load_array(p, max_bytes=100)
    buf = io.BytesIO()
    np.savez(buf, joints=_clip())
    with pytest.raises(MotionFormatError, match="npz"):
        load_array(buf.getvalue()[:200])
    buf = io.BytesIO()
    np.savez_compressed(buf, joints=np.zeros((1000, 1000), np.float32))
    with pytest.raises(MotionFormatError, match="unpacks to"):
        load_array(buf.getvalue(), max_bytes=len(buf.getvalue()) + 10)
    with pytest.raises(MotionFormatError, match="file not found"):
        load_array(tmp_path / "nope.npy")
    with pytest.raises(MotionFormatError, match="dtype"):
        load_array(_npy_bytes(np.array(["a", "b"])))


def test_validate_joints_ok_and_flattened():
    j, sk = validate_joints(_clip())
    assert j.dtype == np.float32 and sk is HUMANML3D
    j, sk = validate_joints(_clip(KIT).reshape(10, -1))
    assert j.shape == (10, 21, 3) and sk is KIT


@pytest.mark.parametrize("arr, msg", [
    (np.zeros((10, 23, 3)), "22 .*or 21"),
    (np.zeros((10, 52, 3)), "first 22"),
    (np.zeros((10, 263)), "features"),
    (np.zeros((10, 22)), r"\(T, J, 3\)"),
    (_clip()[:1], "at least 2 frames"),
])
def test_validate_joints_bad_shapes(arr, msg):
    with pytest.raises(MotionFormatError, match=msg):
        validate_joints(arr, name="up.npy")


def test_validate_joints_values_and_scale():
    j = _clip()
    j[3, 4, 1] = np.nan
    with pytest.raises(MotionFormatError, match="NaN.*frame 3"):
        validate_joints(j)
    j = _clip()
    j[2, 0, 0] = np.inf
    with pytest.raises(MotionFormatError, match="infinite"):
        validate_joints(j)
    with pytest.raises(MotionFormatError, match="centimetres"):
        validate_joints(_clip(scale=100.0), name="cm.npy")
    with pytest.raises(MotionFormatError, match="millimetres"):
        validate_joints(_clip(scale=1000.0))
    with pytest.raises(MotionFormatError, match="KIT-ML's own unit"):
        validate_joints(_clip(KIT, scale=1000.0))
    with pytest.raises(MotionFormatError, match="less than 0.3 m"):
        validate_joints(_clip(scale=0.1))
    with pytest.raises(MotionFormatError, match="numeric"):
        validate_joints(np.array([[["a"] * 3] * 22] * 3))


def test_validate_features():
    f, sk = validate_features(np.zeros((5, 263)))
    assert sk is HUMANML3D and f.dtype == np.float32
    assert validate_features(np.zeros((5, 251)))[1] is KIT
    with pytest.raises(MotionFormatError, match="263 .*or 251"):
        validate_features(np.zeros((5, 262)), name="f.npy")
    with pytest.raises(MotionFormatError, match="looks like joints"):
        validate_features(np.zeros((5, 22, 3)))
    bad = np.zeros((5, 263))
    bad[2, 100] = np.nan
    with pytest.raises(MotionFormatError, match="frame 2, dim 100"):
        validate_features(bad)
    with pytest.raises(MotionFormatError, match="no frames"):
        validate_features(np.zeros((0, 263)))


def test_save_and_load(tmp_path):
    j = _clip()
    save_joints(tmp_path / "a.npy", j.astype(np.float64))
    back, _sk = load_joints(tmp_path / "a.npy")
    np.testing.assert_array_equal(back, j)
    save_joints(tmp_path / "b.npz", j)
    np.testing.assert_array_equal(np.load(tmp_path / "b.npz")["joints"], j)
    with pytest.raises(MotionFormatError):
        save_joints(tmp_path / "c.npy", j * 100)
    assert not (tmp_path / "c.npy").exists()
    save_features(tmp_path / "f.npy", np.ones((3, 263)))
    assert np.load(tmp_path / "f.npy").dtype == np.float32


@settings(max_examples=150, deadline=None)
@given(data=st.binary(max_size=400), cut=st.integers(0, 2000), which=st.sampled_from(["raw", "npy", "npz"]))
def test_load_array_fuzz_only_raises_motion_format_error(data, cut, which):
    if which == "npy":
        data = _npy_bytes(_clip(t=3))[:cut] + data[:3]
    elif which == "npz":
        buf = io.BytesIO()
        np.savez_compressed(buf, joints=_clip(t=3))
        data = buf.getvalue()[:cut]
    try:
        arr = load_array(data)
    except MotionFormatError:
        return
    assert isinstance(arr, np.ndarray) and arr.dtype.kind in "biuf"
