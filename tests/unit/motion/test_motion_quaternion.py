import numpy as np
import pytest

from worker.motion import quaternion as Q
from worker.motion.skeleton import HUMANML3D, KIT, get_skeleton


def _rand_quats(rng, n):
    return Q.qnormalize(rng.normal(size=(n, 4)))


def test_qrot_matches_matrix_and_qmul_composes():
    rng = np.random.default_rng(0)
    q, r = _rand_quats(rng, 50), _rand_quats(rng, 50)
    v = rng.normal(size=(50, 3))
    m = Q.quat_to_matrix(q)
    np.testing.assert_allclose(Q.qrot(q, v), np.einsum("nij,nj->ni", m, v), atol=1e-12)
    np.testing.assert_allclose(Q.qrot(Q.qmul(q, r), v), Q.qrot(q, Q.qrot(r, v)), atol=1e-12)
    np.testing.assert_allclose(Q.qrot(Q.qinv(q), Q.qrot(q, v)), v, atol=1e-12)


def test_matrix_quat_roundtrip_and_6d():
    rng = np.random.default_rng(1)
    q = _rand_quats(rng, 200)
    q2 = Q.matrix_to_quat(Q.quat_to_matrix(q))
    np.testing.assert_allclose(np.abs((q * q2).sum(-1)), 1.0, atol=1e-12)
    c = Q.quat_to_cont6d(q)
    m = Q.quat_to_matrix(q)
    # 6D = first two columns
    np.testing.assert_allclose(c[:, :3], m[:, :, 0])
    np.testing.assert_allclose(c[:, 3:], m[:, :, 1])
    np.testing.assert_allclose(Q.cont6d_to_matrix(c), m, atol=1e-12)
    # near-identity and 180-degree rotations
    special = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0], [1e-9, 1, 1e-9, 0]])
    s2 = Q.matrix_to_quat(Q.quat_to_matrix(Q.qnormalize(special)))
    np.testing.assert_allclose(np.abs((Q.qnormalize(special) * s2).sum(-1)), 1.0, atol=1e-9)


def test_qbetween_and_degenerate():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    q = Q.qbetween(a, b)
    out = Q.qrot(q, a)
    np.testing.assert_allclose(out / np.linalg.norm(out, axis=-1, keepdims=True),
                               b / np.linalg.norm(b, axis=-1, keepdims=True), atol=1e-10)
    q = Q.qbetween(np.array([[0, 1.0, 0], [1.0, 0, 0]]), np.array([[0, -2.0, 0], [-1.0, 0, 0]]))
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(Q.qrot(q, [[0, 1.0, 0], [1.0, 0, 0]]), [[0, -1.0, 0], [-1.0, 0, 0]], atol=1e-12)


def test_axis_angle_roundtrip():
    rng = np.random.default_rng(3)
    aa = rng.normal(size=(100, 3))
    aa = aa / np.linalg.norm(aa, axis=-1, keepdims=True) * rng.uniform(0, 3.1, size=(100, 1))
    np.testing.assert_allclose(Q.quat_to_axis_angle(Q.axis_angle_to_quat(aa)), aa, atol=1e-10)
    np.testing.assert_allclose(Q.axis_angle_to_quat(np.zeros(3)), [1, 0, 0, 0])
    q = Q.axis_angle_to_quat([0, np.pi / 2, 0])
    np.testing.assert_allclose(Q.qrot(q, [0, 0, 1.0]), [1.0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(Q.yaw_quat(np.pi / 2), q, atol=1e-12)


def test_qfix():
    q = np.array([[[1, 0, 0, 0]], [[-1, 0, 0, 0]], [[-1, 0, 0, 0]], [[1, 0, 0, 0.0]]])
    np.testing.assert_allclose(Q.qfix(q)[:, 0, 0], [1, 1, 1, 1])


@pytest.mark.parametrize("sk", [HUMANML3D, KIT])
def test_fk_rest_pose_and_bone_lengths(sk):
    t = 3
    quats = np.tile(Q.IDENTITY, (t, sk.n_joints, 1))
    root = np.array([[0, 1.0, 0]] * t)
    j = Q.forward_kinematics(sk, quats, root)
    for c in range(1, sk.n_joints):
        np.testing.assert_allclose(j[:, c] - j[:, sk.parents[c]], np.tile(sk.target_offsets[c], (t, 1)), atol=1e-12)
    rng = np.random.default_rng(4)
    quats = Q.qnormalize(rng.normal(size=(t, sk.n_joints, 4)))
    j = Q.forward_kinematics(sk, quats, root)
    bl = np.linalg.norm(j[:, 1:] - j[:, sk.parents[1:]], axis=-1)
    np.testing.assert_allclose(bl, np.tile(sk.bone_lengths[1:], (t, 1)), atol=1e-12)


def test_skeletons():
    assert HUMANML3D.feature_dim == 263 and KIT.feature_dim == 251
    assert get_skeleton(22) is HUMANML3D and get_skeleton("KIT") is KIT and get_skeleton(263) is HUMANML3D
    with pytest.raises(ValueError):
        get_skeleton(23)
    for sk in (HUMANML3D, KIT):
        m = np.array(sk.mirror)
        assert np.all(m[m] == np.arange(sk.n_joints))
        # raw offsets are mirror-symmetric under x -> -x with the left/right swap
        flipped = sk.raw_offsets[m] * [-1, 1, 1]
        np.testing.assert_allclose(flipped, sk.raw_offsets)
        assert sk.parents[0] == -1 and all(p < c for c, p in enumerate(sk.parents) if c)
        assert len(sk.joint_names) == len(set(sk.joint_names))
    # HumanML3D uniform skeleton: 1.6-1.9 m tall, frame-0 root height of the reference is 0.837
    leg = sum(HUMANML3D.bone_lengths[j] for j in (2, 5, 8))
    assert 0.9 < leg < 1.0
    assert HUMANML3D.joint_names[HUMANML3D.face_joints[0]] == "right_hip"
    assert [HUMANML3D.joint_names[i] for i in HUMANML3D.fid_l] == ["left_ankle", "left_foot"]
