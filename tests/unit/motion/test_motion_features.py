import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fixtures.clips import random_clip
from worker.motion.features import (
    canonicalise,
    feature_slices,
    features_to_joints,
    foot_contacts,
    inverse_kinematics,
    joints_to_features,
    mirror_features,
    mirror_joints,
    uniform_skeleton,
)
from worker.motion.quaternion import forward_kinematics, qrot
from worker.motion.skeleton import HUMANML3D, KIT

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(seed=st.integers(0, 2 ** 31), frames=st.integers(2, 120))
def test_roundtrip_humanml3d(seed, frames):
    # the continuous (qfix) variant round-trips exactly; the official default turns the wrong way for the
    # frame where the root quaternion changes sign (tests/unit/motion/test_motion_features_root_sign.py)
    j = random_clip(seed, frames)
    f = joints_to_features(j, qfix=True)
    assert f.shape == (frames - 1, 263) and f.dtype == np.float32
    back = features_to_joints(f)
    np.testing.assert_allclose(back, canonicalise(j), atol=1e-4)
    np.testing.assert_array_equal(joints_to_features(j)[:, 1:], f[:, 1:])


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2 ** 31), frames=st.integers(2, 60))
def test_roundtrip_kit(seed, frames):
    j = random_clip(seed, frames, skeleton=KIT)
    f = joints_to_features(j, KIT, qfix=True)
    assert f.shape == (frames - 1, 251)
    np.testing.assert_allclose(features_to_joints(f, KIT), canonicalise(j, KIT), atol=1e-4)
    # KIT features (and units="data" joints) are in millimetres, like the official ones
    np.testing.assert_allclose(features_to_joints(f, KIT, units="data"), canonicalise(j, KIT) * 1000, atol=0.1)
    assert 500 < f[:, 3].mean() < 1500  # root height in mm


@SETTINGS
@given(seed=st.integers(0, 2 ** 31))
def test_mirror_twice_is_identity(seed):
    j = random_clip(seed, 30)
    np.testing.assert_array_equal(mirror_joints(mirror_joints(j)), j)
    f = joints_to_features(j)
    np.testing.assert_array_equal(mirror_features(mirror_features(f)), f)
    # mirroring features == mirroring the joints they describe
    np.testing.assert_allclose(features_to_joints(mirror_features(f)), mirror_joints(features_to_joints(f)),
                               atol=1e-5)


def test_canonical_properties():
    j = random_clip(7, 50)
    c = canonicalise(j)
    assert c.shape == (49, 22, 3)
    assert abs(c[:, :, 1].min()) < 1e-6  # on the floor (over all frames incl. the dropped one, so >= 0)
    np.testing.assert_allclose(c[0, 0, [0, 2]], 0, atol=1e-6)
    across = (c[0, 2] - c[0, 1]) + (c[0, 17] - c[0, 16])
    fwd = np.cross([0, 1, 0], across)
    assert fwd[2] > 0 and abs(fwd[0]) < 1e-5  # faces +Z
    bones = np.linalg.norm(c[:, 1:] - c[:, HUMANML3D.parents[1:]], axis=-1)
    np.testing.assert_allclose(bones, np.tile(HUMANML3D.bone_lengths[1:], (49, 1)), atol=1e-5)


def test_uniform_skeleton_scales_root_by_leg_ratio():
    j = random_clip(3, 10, scale=1.0, bone_jitter=0.0) * 1.1
    u = uniform_skeleton(j)
    np.testing.assert_allclose(u[:, 0], j[:, 0] / 1.1, atol=1e-9)


def test_ik_fk_identity_with_own_offsets():
    j = random_clip(11, 20, bone_jitter=0.0, scale=1.0)
    for smooth in (False, True):
        q = inverse_kinematics(j, HUMANML3D, smooth_forward=smooth)
        assert q.shape == (20, 22, 4)
        np.testing.assert_allclose(q[0, 0], [1, 0, 0, 0])
        back = forward_kinematics(HUMANML3D, q, j[:, 0], offsets=HUMANML3D.offsets_from_joints(j[0]))
        np.testing.assert_allclose(back, j, atol=1e-9)


def test_feature_layout_and_contacts():
    s = feature_slices(HUMANML3D)
    assert (s["ric"].start, s["rot"].start, s["local_vel"].start, s["contacts"].start) == (4, 67, 193, 259)
    s = feature_slices(KIT)
    assert (s["ric"].start, s["rot"].start, s["local_vel"].start, s["contacts"].stop) == (4, 64, 184, 251)
    # a still clip: all feet in contact, zero velocities, root height = pelvis over the floor
    j = np.repeat(random_clip(1, 1, max_angle=0.0), 5, axis=0)
    f = joints_to_features(j)
    np.testing.assert_array_equal(f[:, 259:], 1.0)
    np.testing.assert_allclose(f[:, :3], 0, atol=1e-7)
    np.testing.assert_allclose(f[:, 193:259], 0, atol=1e-7)
    fl, fr = foot_contacts(np.cumsum(np.ones((4, 22, 3)) * 0.1, axis=0))
    assert fl.shape == (3, 2) and not fl.any() and not fr.any()


def test_known_rotation_velocity():
    # a body turning left (about +Y) at 1 rad/s: feature 0 is minus the half-angle per frame (the root
    # rotation is the one that turns the body back to +Z), away from the ends where the smoothing bites
    j = random_clip(5, 300, max_angle=0.0, turn=1.0)
    f = joints_to_features(j, qfix=True)
    np.testing.assert_allclose(f[100:200, 0], -0.5 / 20, atol=1e-4)
    official = joints_to_features(j)[100:200, 0]  # 300 frames at 1 rad/s pass 180°: one frame turns back
    assert (np.abs(official - f[100:200, 0]) > 1e-6).sum() == 1


def test_heading_is_rotation_invariant():
    j = random_clip(9, 40)
    q = np.array([np.cos(0.4), 0, np.sin(0.4), 0])
    rotated = qrot(q, j) + [3.0, 0.2, -1.0]
    np.testing.assert_allclose(joints_to_features(rotated), joints_to_features(j), atol=2e-5)


def test_bad_shapes():
    with pytest.raises(ValueError, match="22, 3"):
        joints_to_features(np.zeros((10, 21, 3)))
    with pytest.raises(ValueError, match="at least 2"):
        joints_to_features(random_clip(0, 1))
    with pytest.raises(ValueError, match="263"):
        features_to_joints(np.zeros((10, 251)))
