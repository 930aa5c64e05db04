import struct

import numpy as np
import pytest

from tests.clipdata import patched_header
from worker.motion import clip_format as cf
from worker.render.synthetic import walking_figure


def test_round_trip_within_half_a_millimetre():
    joints = walking_figure("humanml3d", 196)
    data = cf.encode(joints, "humanml3d", 20)
    clip = cf.decode(data)
    assert (clip["skeleton"], clip["fps"], clip["n_frames"], clip["n_joints"]) == ("humanml3d", 20.0, 196, 22)
    assert clip["joints"].dtype == np.float32 and clip["joints"].shape == (196, 22, 3)
    assert np.abs(clip["joints"] - joints).max() <= 0.0005 + 1e-6


def test_size_is_header_plus_int16_payload_and_a_quarter_of_json():
    import json

    joints = walking_figure("humanml3d", 196)
    data = cf.encode(joints, "humanml3d", 20)
    assert len(data) == cf.HEADER_SIZE + 196 * 22 * 3 * 2 == 25912
    assert len(data) <= len(json.dumps(joints.astype(float).tolist())) / 4


def test_kit_round_trip_and_header_fields():
    joints = walking_figure("kit", 50)
    clip = cf.decode(cf.encode(joints, "kit", 12.5))
    assert clip["skeleton"] == "kit" and clip["fps"] == 12.5 and clip["n_joints"] == 21
    assert np.allclose(clip["joints"], joints, atol=0.0005 + 1e-6)


def test_huge_clip_gets_a_coarser_scale_instead_of_overflowing():
    joints = np.zeros((3, 2, 3), np.float32)
    joints[2, 1] = (200.0, -150.0, 90.0)  # 200 m across: millimetres would overflow int16
    clip = cf.decode(cf.encode(joints, "custom", 30))
    assert clip["scale"] > 0.001
    assert np.abs(clip["joints"] - joints).max() <= clip["scale"]


@pytest.mark.parametrize("bad, message", [
    (np.zeros((0, 22, 3)), "no frames"),
    (np.zeros((5, 22)), "shape"),
    (np.full((2, 22, 3), np.nan), "NaN"),
])
def test_encoder_refuses_bad_joints(bad, message):
    with pytest.raises(cf.ClipFormatError, match=message):
        cf.encode(bad, "humanml3d", 20)


def test_encoder_refuses_bad_skeleton_and_fps():
    with pytest.raises(cf.ClipFormatError, match="unknown skeleton"):
        cf.encode(np.zeros((1, 1, 3)), "smplx", 20)
    with pytest.raises(cf.ClipFormatError, match="fps"):
        cf.encode(np.zeros((1, 1, 3)), "kit", 0)


@pytest.fixture
def good():
    return cf.encode(walking_figure("humanml3d", 10), "humanml3d", 20)


def test_truncated_file(good):
    with pytest.raises(cf.ClipFormatError, match="truncated: expected 1360 bytes, got 1000"):
        cf.decode(good[:1000])
    with pytest.raises(cf.ClipFormatError, match="shorter than the 40-byte header"):
        cf.decode(good[:12])


def test_corrupted_payload_fails_the_checksum(good):
    broken = bytearray(good)
    broken[500] ^= 0x5A
    with pytest.raises(cf.ClipFormatError, match="checksum"):
        cf.decode(bytes(broken))


def test_bad_magic_and_version(good):
    with pytest.raises(cf.ClipFormatError, match="magic"):
        cf.decode(b"PK\x03\x04" + good[4:])
    with pytest.raises(cf.ClipFormatError, match="version 9"):
        cf.decode(patched_header(good, version=9))


def test_zero_frames_header(good):
    empty = patched_header(good[: cf.HEADER_SIZE], t=0)
    with pytest.raises(cf.ClipFormatError, match="no frames"):
        cf.decode(empty)


def test_nan_marker_is_refused_by_the_decoder():
    joints = walking_figure("humanml3d", 8)
    joints[5, 3, 1] = np.nan
    data = cf.encode(joints, "humanml3d", 20, invalid="mark")
    with pytest.raises(cf.ClipFormatError, match=r"NaN\) positions \(first at frame 5\)"):
        cf.decode(data)


def test_header_layout_is_what_the_docstring_says(good):
    assert good[:4] == b"MCLP" and good[4] == 1 and good[5] == 1
    assert struct.unpack_from("<IH", good, 8) == (10, 22)
    assert struct.unpack_from("<ff", good, 16) == (20.0, pytest.approx(0.001))
