"""Root yaw velocity (feature dim 0) where the root quaternion changes sign: the official ``get_cont6d_params``
takes the IK's root quaternions without ``qfix``, so that frame's ``arcsin`` term flips sign; ``qfix=True``
gives the continuous variant. The oracle below follows the official function step by step on the project's
own IK (whose agreement with the official IK is checked by tests/conformance)."""
import numpy as np
import pytest

from worker.motion import features as F
from worker.motion import quaternion as Q
from worker.motion.conformance import humanml3d_dir
from worker.motion.synth.clip import make_primitive_clip


def official_root_yaw_velocity(joints, qfix=False):
    """get_cont6d_params: r_rot = IK root quaternions (smooth_forward) of the canonical clip;
    r_velocity = r_rot[1:] * inv(r_rot[:-1]); feature dim 0 = arcsin(r_velocity.y)."""
    pos = F._canonical(np.asarray(joints, np.float64), F.HUMANML3D)
    quats = F.inverse_kinematics(pos, F.HUMANML3D, smooth_forward=True)
    if qfix:
        quats = Q.qfix(quats)
    r_rot = quats[:, 0]
    r_velocity = Q.qmul(r_rot[1:], Q.qinv(r_rot[:-1]))
    return np.arcsin(r_velocity[:, 2]), r_rot


def spinning_clip(turns=1.5, frames=120):
    """A standing pose turned about the vertical through its root, at constant speed."""
    pose = make_primitive_clip("stand", seed=0).joints[0].astype(np.float64)
    p = pose - pose[0] * np.array([1.0, 0.0, 1.0])
    yaw = np.linspace(0, turns * 2 * np.pi, frames)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, z = c * p[None, :, 0] + s * p[None, :, 2], -s * p[None, :, 0] + c * p[None, :, 2]
    return np.stack([x, np.broadcast_to(p[:, 1], x.shape), z], -1), (yaw[1] - yaw[0]) / 2


def _check_sign_flip(joints):
    official = F.joints_to_features(joints)
    continuous = F.joints_to_features(joints, qfix=True)
    ref, r_rot = official_root_yaw_velocity(joints)
    ref_fix, _ = official_root_yaw_velocity(joints, qfix=True)
    np.testing.assert_allclose(official[:, 0], ref, atol=1e-6)
    np.testing.assert_allclose(continuous[:, 0], ref_fix, atol=1e-6)
    flips = np.nonzero((r_rot[1:] * r_rot[:-1]).sum(-1) < 0)[0]  # the quaternion's sign changes here
    differ = np.nonzero(np.abs(official[:, 0] - continuous[:, 0]) > 1e-6)[0]
    assert len(flips) >= 1 and differ.tolist() == flips.tolist()
    np.testing.assert_allclose(official[differ, 0], -continuous[differ, 0], atol=1e-6)
    assert np.abs(official[differ, 0]).min() > 0.01  # a real turn, not a rounding difference
    np.testing.assert_array_equal(official[:, 1:], continuous[:, 1:])  # nothing else depends on the sign
    return official, continuous, differ


def test_spinning_clip_official_sign_flip_and_continuous_option():
    joints, half_step = spinning_clip()
    official, continuous, differ = _check_sign_flip(joints)
    # the continuous variant turns the same way at every frame (the clip spins clockwise seen from above:
    # negative yaw velocity); the official one turns back for the frame of the sign change
    assert (continuous[:, 0] < 0).all()
    assert (official[differ, 0] > 0).all()
    assert abs(np.median(continuous[:, 0]) + half_step) < 0.1 * half_step


def test_slowed_reference_clip_012314_flips_at_one_frame():
    path = humanml3d_dir() / "new_joints__012314.npy"
    if not path.is_file():
        pytest.skip(f"reference clip not found at {path} (set MOTIONEVAL_REFERENCE)")
    j = np.load(path).astype(np.float64)
    t, half = np.arange(len(j)), np.arange(0, len(j) - 1 + 1e-9, 0.5)
    slowed = np.stack([np.stack([np.interp(half, t, j[:, a, c]) for c in range(3)], -1) for a in range(22)], 1)
    official, continuous, differ = _check_sign_flip(slowed)
    assert len(differ) == 1
    assert official[differ[0], 0] == pytest.approx(-0.0862, abs=5e-4)
    assert continuous[differ[0], 0] == pytest.approx(0.0862, abs=5e-4)
