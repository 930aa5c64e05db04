"""The JSON motion format of the generation messages (worker/motion/wire.py)."""
import base64

import numpy as np
import pytest

from worker.motion.wire import WireError, decode_joints, encode_joints


def test_int16_millimetres_round_trip_within_half_a_millimetre():
    joints = np.random.default_rng(0).normal(size=(30, 22, 3)).astype(np.float32)
    enc = encode_joints(joints)
    assert enc["dtype"] == "int16" and enc["unit"] == "mm" and enc["shape"] == [30, 22, 3]
    assert len(base64.b64decode(enc["b64"])) == 30 * 22 * 3 * 2
    out = decode_joints(enc)
    assert out.dtype == np.float32 and np.abs(out - joints).max() <= 0.0005 + 1e-7


def test_motions_beyond_int16_range_fall_back_to_float16_metres():
    joints = np.full((2, 22, 3), 40.0, np.float32)
    enc = encode_joints(joints)
    assert (enc["dtype"], enc["unit"]) == ("float16", "m")
    assert np.allclose(decode_joints(enc), 40.0)


@pytest.mark.parametrize("change, message", [
    ({"dtype": "float64"}, "not supported"),
    ({"shape": [30, 22]}, "needs"),
    ({"shape": "30"}, "shape must be"),
    ({"b64": "###"}, "not valid base64"),
    ({"shape": [10 ** 5, 22, 30]}, "more than"),
])
def test_malformed_arrays_are_refused_with_the_field(change, message):
    enc = {**encode_joints(np.zeros((30, 22, 3))), **change}
    with pytest.raises(WireError, match=message):
        decode_joints(enc, name="clip")


def test_missing_fields_and_non_finite_values_are_refused():
    with pytest.raises(WireError, match="missing b64"):
        decode_joints({"shape": [1], "dtype": "int16", "unit": "mm"})
    with pytest.raises(WireError, match="NaN"):
        encode_joints(np.array([np.nan]))
    nan16 = {"shape": [1], "dtype": "float16", "unit": "m", "b64": base64.b64encode(np.float16(np.nan).tobytes()).decode()}
    with pytest.raises(WireError, match="NaN"):
        decode_joints(nan16)
