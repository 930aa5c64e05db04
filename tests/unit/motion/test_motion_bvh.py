import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.fixtures.clips import random_clip
from worker.motion.bvh import BVHError, bvh_to_joints, joints_to_bvh, parse_bvh
from worker.motion.features import features_to_joints, joints_to_features
from worker.motion.skeleton import HUMANML3D, KIT


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2 ** 31), frames=st.integers(1, 60))
def test_bvh_roundtrip(seed, frames):
    j = random_clip(seed, frames, max_angle=0.8)
    text = joints_to_bvh(j, HUMANML3D, 20)
    back = bvh_to_joints(text)
    assert back.shape == j.shape
    np.testing.assert_allclose(back, j, atol=1e-3)
    assert np.abs(back - j).max() < 1e-5  # in practice: print precision only


def test_bvh_kit_scale_and_structure():
    j = random_clip(4, 10, skeleton=KIT)
    text = joints_to_bvh(j, KIT, 12.5, scale=100.0)
    np.testing.assert_allclose(bvh_to_joints(text, scale=100.0), j, atol=1e-4)
    data = parse_bvh(text)
    assert abs(data.fps - 12.5) < 1e-6 and data.names[0] == "root"
    assert "root_to_right_hip" in data.names and len(data.frames) == 10


def test_bvh_of_generated_features_and_header():
    j = random_clip(2, 30)
    c = features_to_joints(joints_to_features(j))
    text = joints_to_bvh(c)
    assert text.startswith("HIERARCHY\nROOT pelvis")
    assert "Frame Time: 0.05000000" in text
    np.testing.assert_allclose(bvh_to_joints(text), c, atol=1e-3)
    data = parse_bvh(text)
    # helper joints are zero-length: their position equals their parent's
    pos = data.positions()
    for k, name in enumerate(data.names):
        if "_to_" in name:
            np.testing.assert_allclose(pos[:, k], pos[:, data.parents[k]], atol=1e-9)


def test_generic_bvh_in_file_order():
    text = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 0 0 0 0 0 0
0 0 0 0 0 90 0 0 0
"""
    j = bvh_to_joints(text)
    np.testing.assert_allclose(j[0], [[1, 2, 3], [1, 12, 3]], atol=1e-9)
    np.testing.assert_allclose(j[1], [[0, 0, 0], [-10, 0, 0]], atol=1e-9)
    with pytest.raises(BVHError, match="lacks joints"):
        bvh_to_joints(text, HUMANML3D)


@pytest.mark.parametrize("text, msg", [
    ("hello", "no MOTION"),
    (("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\nMOTION\nFrames: 0\n"
     "Frame Time: 0.1\n"), "unbalanced"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 2 Xposition Wrong\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n",
     "CHANNELS"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1\n",
     "2 frames but has 1"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2\n",
     "channels"),
    ("HIERARCHY\nROOT a\n{\nOFFSET 0 0\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n", "malformed"),
])
def test_bad_bvh(text, msg):
    with pytest.raises(BVHError, match=msg):
        bvh_to_joints(text)
