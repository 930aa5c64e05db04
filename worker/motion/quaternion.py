"""Quaternion, rotation-matrix and 6D-rotation utilities, plus forward kinematics.

Conventions (those of the official ``common/quaternion.py``): quaternions are ``(w, x, y, z)`` with the
Hamilton product; ``qrot(q, v)`` rotates ``v`` by the unit quaternion ``q``; ``qinv`` negates the vector
part; a 6D rotation is the first two **columns** of the rotation matrix, ``(R00, R10, R20, R01, R11, R21)``.
Every function works on arrays with arbitrary leading dimensions and computes in float64.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "IDENTITY",
    "axis_angle_to_quat",
    "cont6d_to_matrix",
    "cont6d_to_quat",
    "forward_kinematics",
    "matrix_to_cont6d",
    "matrix_to_quat",
    "qbetween",
    "qfix",
    "qinv",
    "qmul",
    "qnormalize",
    "qrot",
    "quat_to_axis_angle",
    "quat_to_cont6d",
    "quat_to_matrix",
    "yaw_quat",
]

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _f64(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64)


def qnormalize(q) -> np.ndarray:
    q = _f64(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    return q / np.where(n == 0, 1.0, n)


def qmul(q, r) -> np.ndarray:
    """Hamilton product q * r (broadcasting)."""
    q, r = np.broadcast_arrays(_f64(q), _f64(r))
    w1, x1, y1, z1 = np.moveaxis(q, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(r, -1, 0)
    return np.stack([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ], axis=-1)


def qrot(q, v) -> np.ndarray:
    """Rotate vectors v (...,3) by quaternions q (...,4): v + 2 (w (u x v) + u x (u x v))."""
    q, v = _f64(q), _f64(v)
    shape = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
    q = np.broadcast_to(q, shape + (4,))
    v = np.broadcast_to(v, shape + (3,))
    u = q[..., 1:]
    uv = np.cross(u, v)
    uuv = np.cross(u, uv)
    return v + 2.0 * (q[..., :1] * uv + uuv)


def qinv(q) -> np.ndarray:
    q = _f64(q).copy()
    q[..., 1:] *= -1.0
    return q


def qbetween(v0, v1) -> np.ndarray:
    """The shortest-arc rotation taking direction v0 to direction v1:
    normalize([|v0||v1| + v0.v1, v0 x v1]). For opposite vectors (where that is zero) a half turn about an
    axis perpendicular to v0 is returned instead of NaN."""
    v0, v1 = np.broadcast_arrays(_f64(v0), _f64(v1))
    v = np.cross(v0, v1)
    w = np.sqrt((v0 ** 2).sum(-1, keepdims=True) * (v1 ** 2).sum(-1, keepdims=True)) + (v0 * v1).sum(-1, keepdims=True)
    q = np.concatenate([w, v], axis=-1)
    n = np.linalg.norm(q, axis=-1)
    scale = np.sqrt((v0 ** 2).sum(-1) * (v1 ** 2).sum(-1))
    bad = n <= 1e-12 * np.maximum(scale, 1e-300)
    if np.any(bad):
        a = v0[bad]
        # any axis perpendicular to a
        helper = np.where(np.abs(a[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        axis = np.cross(a, helper)
        axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-300)
        q = q.copy()
        q[bad] = np.concatenate([np.zeros((len(a), 1)), axis], axis=-1)
        # zero vectors (a == 0): identity
        zero = np.zeros(q.shape[:-1], dtype=bool)
        zero[bad] = np.linalg.norm(a, axis=-1) == 0
        q[zero] = IDENTITY
    return qnormalize(q)


def qfix(q) -> np.ndarray:
    """Make consecutive quaternions along axis 0 lie in the same hemisphere (sign flips), as the official
    ``qfix`` (input (T, J, 4))."""
    q = _f64(q)
    out = q.copy()
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    mask = (np.cumsum(dots < 0, axis=0) % 2).astype(bool)
    out[1:][mask] *= -1.0
    return out


def quat_to_matrix(q) -> np.ndarray:
    q = _f64(q)
    r, i, j, k = np.moveaxis(q, -1, 0)
    two_s = 2.0 / (q * q).sum(-1)
    m = np.stack([
        1 - two_s * (j * j + k * k), two_s * (i * j - k * r), two_s * (i * k + j * r),
        two_s * (i * j + k * r), 1 - two_s * (i * i + k * k), two_s * (j * k - i * r),
        two_s * (i * k - j * r), two_s * (j * k + i * r), 1 - two_s * (i * i + j * j),
    ], axis=-1)
    return m.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(m) -> np.ndarray:
    """Rotation matrices (...,3,3) to unit quaternions with w >= 0 (numerically stable branch choice)."""
    m = _f64(m)
    shape = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    tr = m00 + m11 + m22
    cands = np.stack([
        np.stack([1 + tr, m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], -1),
        np.stack([m[:, 2, 1] - m[:, 1, 2], 1 + m00 - m11 - m22, m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0]], -1),
        np.stack([m[:, 0, 2] - m[:, 2, 0], m[:, 0, 1] + m[:, 1, 0], 1 - m00 + m11 - m22, m[:, 1, 2] + m[:, 2, 1]], -1),
        np.stack([m[:, 1, 0] - m[:, 0, 1], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1], 1 - m00 - m11 + m22], -1),
    ], axis=1)  # (N,4,4); candidate c has 4 q_c^2 in position c
    diag = np.stack([1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    best = np.argmax(diag, axis=-1)
    q = cands[np.arange(len(m)), best]
    q = qnormalize(q)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(shape + (4,))


def matrix_to_cont6d(m) -> np.ndarray:
    m = _f64(m)
    return np.concatenate([m[..., :, 0], m[..., :, 1]], axis=-1)


def quat_to_cont6d(q) -> np.ndarray:
    return matrix_to_cont6d(quat_to_matrix(q))


def cont6d_to_matrix(c) -> np.ndarray:
    """x = normalize(c[0:3]); z = normalize(x x c[3:6]); y = z x x; columns [x, y, z]."""
    c = _f64(c)
    x = c[..., 0:3]
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    z = np.cross(x, c[..., 3:6])
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def cont6d_to_quat(c) -> np.ndarray:
    return matrix_to_quat(cont6d_to_matrix(c))


def axis_angle_to_quat(aa) -> np.ndarray:
    """Axis-angle vectors (...,3) (direction = axis, norm = angle in radians) to quaternions."""
    aa = _f64(aa)
    angle = np.linalg.norm(aa, axis=-1, keepdims=True)
    half = 0.5 * angle
    small = angle < 1e-8
    # sin(half)/angle with a series for tiny angles
    k = np.where(small, 0.5 - angle ** 2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half), aa * k], axis=-1)


def quat_to_axis_angle(q) -> np.ndarray:
    q = qnormalize(q)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    small = s < 1e-8
    k = np.where(small, 2.0 / np.maximum(q[..., :1], 1e-300), angle / np.where(small, 1.0, s))
    return q[..., 1:] * k


def yaw_quat(angle) -> np.ndarray:
    """Rotation by ``angle`` radians about +Y."""
    a = _f64(angle)
    return np.stack([np.cos(a / 2), np.zeros_like(a), np.sin(a / 2), np.zeros_like(a)], axis=-1)


def forward_kinematics(skeleton, local_quats, root_pos, offsets=None) -> np.ndarray:
    """Joint positions (T,J,3) from local rotations (T,J,4) and root positions (T,3), exactly as the
    official ``Skeleton.forward_kinematics_np``: along each kinematic chain the rotation starts at the
    root rotation ``local_quats[:, 0]`` (also for the arm chains that start at the upper spine) and
    accumulates ``R = R * q[child]``; ``p[child] = p[parent] + qrot(R, offset[child])``.

    ``offsets`` defaults to the skeleton's uniform target offsets (in metres); pass (J,3) or (T,J,3)
    offsets for another skeleton."""
    q = _f64(local_quats)
    root_pos = _f64(root_pos)
    t, j = q.shape[:2]
    if offsets is None:
        offsets = skeleton.target_offsets
    offsets = _f64(offsets)
    if offsets.ndim == 2:
        offsets = np.broadcast_to(offsets, (t, j, 3))
    joints = np.zeros((t, j, 3))
    joints[:, 0] = root_pos
    for chain in skeleton.kinematic_chain:
        r = q[:, 0]
        for i in range(1, len(chain)):
            r = qmul(r, q[:, chain[i]])
            joints[:, chain[i]] = qrot(r, offsets[:, chain[i]]) + joints[:, chain[i - 1]]
    return joints
