"""The synthetic character: a natural rest pose on HumanML3D's uniform target skeleton, and the solver that
turns a pose description into local joint rotations and then joint positions through the project's
forward kinematics (:func:`worker.motion.quaternion.forward_kinematics`).

Frames. The body frame is x = left, y = up, z = forward (SMPL / HumanML3D: a character facing +Z has its
left hip at +X). A positive yaw turns the character to its left (counter-clockwise seen from above).

Rotations. Each bone ``j`` (from ``parents[j]`` to ``j``) has a rest direction ``REST[j]`` in the body frame
and a *local* rotation ``A_j`` about its parent joint, expressed in the parent bone's frame:
``F_j = F_parent(j) * A_j`` with ``F_0`` the pelvis rotation, and the bone points along ``F_j REST[j]``.
That is an ordinary hierarchical rig (the arms follow the spine). The official skeleton has two quirks
(the raw-offset rest pose, e.g. arms hanging straight below the collar joints and the head bone pointing
forward; and arm chains whose rotation starts at the root, not at the upper spine), so :func:`solve`
converts: with ``B_j`` the shortest arc from the raw offset to ``REST[j]``, the official accumulated
rotation of bone ``j`` is ``R_j = F_j B_j`` and its local quaternion is ``R_prev^-1 R_j`` along the official
chain. Forward kinematics on those quaternions places every joint exactly where the rig puts it, with the
target skeleton's bone lengths.

Legs are solved by two-bone IK from the pelvis to foot targets (the toe joint's position, the foot's yaw and
its pitch), which is how planted feet stay exactly planted.
"""
from __future__ import annotations

import numpy as np

from ..quaternion import forward_kinematics, qbetween, qinv, qmul, qnormalize, qrot
from ..skeleton import HUMANML3D

SKELETON = HUMANML3D
FPS = 20
J = SKELETON.n_joints
PARENTS = SKELETON.parents
BONE = SKELETON.bone_lengths
X = np.array([1.0, 0.0, 0.0])  # left
Y = np.array([0.0, 1.0, 0.0])  # up
Z = np.array([0.0, 0.0, 1.0])  # forward
LEFT, RIGHT = 0, 1

# joint indices (SMPL order)
PELVIS, L_HIP, R_HIP, SPINE1, L_KNEE, R_KNEE, SPINE2, L_ANKLE, R_ANKLE, SPINE3, L_TOE, R_TOE, NECK, \
    L_COLLAR, R_COLLAR, HEAD, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_WRIST, R_WRIST = range(22)
HIP = (L_HIP, R_HIP)
KNEE = (L_KNEE, R_KNEE)
ANKLE = (L_ANKLE, R_ANKLE)
TOE = (L_TOE, R_TOE)
SHOULDER = (L_SHOULDER, R_SHOULDER)
ELBOW = (L_ELBOW, R_ELBOW)
WRIST = (L_WRIST, R_WRIST)
SIDE_SIGN = (1.0, -1.0)  # +x is the character's left
LEG_JOINTS = (L_KNEE, R_KNEE, L_ANKLE, R_ANKLE, L_TOE, R_TOE)

FOOT_PITCH = np.deg2rad(18.0)  # a flat foot's ankle-to-toe bone points this far below horizontal


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _mirror(v) -> list[float]:
    return [-v[0], v[1], v[2]]


# Rest directions in the body frame, read roughly off HumanML3D clips (SMPL proportions): hips below and
# beside the pelvis, an S-shaped spine, collar bones rising from the upper spine, shoulders outwards,
# arms hanging, feet pointing forward.
_REST = {
    L_HIP: [0.65, -0.75, 0.05], SPINE1: [0.0, 0.97, -0.15], L_KNEE: [0.0, -1.0, 0.0], SPINE2: [0.0, 0.95, 0.3],
    L_ANKLE: [0.0, -1.0, 0.0], SPINE3: [0.0, 0.7, 0.7], L_TOE: [0.0, -np.sin(FOOT_PITCH), np.cos(FOOT_PITCH)],
    NECK: [0.0, 0.97, 0.22], L_COLLAR: [0.5, 0.85, 0.15], HEAD: [0.0, 0.82, 0.57], L_SHOULDER: [0.97, -0.05, 0.15],
    L_ELBOW: [0.1, -0.99, 0.0], L_WRIST: [0.06, -0.94, 0.3],
}
REST = np.zeros((J, 3))
for _j, _v in _REST.items():
    REST[_j] = _v
    _m = SKELETON.mirror[_j]
    if _m != _j:
        REST[_m] = _mirror(_v)
REST[1:] = _unit(REST[1:])
REST.setflags(write=False)

# B_j: shortest arc from the official raw offset direction to the rest direction.
BIND = np.zeros((J, 4))
BIND[0] = [1, 0, 0, 0]
BIND[1:] = qbetween(SKELETON.raw_offsets[1:], REST[1:])
BIND.setflags(write=False)

HIP_OFFSET = np.stack([BONE[h] * REST[h] for h in HIP])  # pelvis -> hip, body frame
THIGH = np.array([BONE[L_KNEE], BONE[R_KNEE]])
SHIN = np.array([BONE[L_ANKLE], BONE[R_ANKLE]])
LEG = THIGH + SHIN
FOOT = np.array([BONE[L_TOE], BONE[R_TOE]])
ANKLE_HEIGHT = FOOT * np.sin(FOOT_PITCH)  # ankle above the floor when the foot is flat and the toe on it
FOOT_REACH = FOOT * np.cos(FOOT_PITCH)  # horizontal ankle -> toe of a flat foot
REACH = 0.995  # planted legs stay this much short of full extension
# chest-frame (F_9) positions of the shoulder joints, origin at the upper spine joint
SHOULDER_IN_CHEST = np.stack([BONE[c] * REST[c] + BONE[s] * REST[s]
                              for c, s in ((L_COLLAR, L_SHOULDER), (R_COLLAR, R_SHOULDER))])
UPPER_ARM = np.array([BONE[L_ELBOW], BONE[R_ELBOW]])
FOREARM = np.array([BONE[L_WRIST], BONE[R_WRIST]])
IDENTITY_Q = np.array([1.0, 0.0, 0.0, 0.0])


# --- rotation helpers ------------------------------------------------------------------------------------------
def qaxis(axis, angle) -> np.ndarray:
    """Rotation by ``angle`` (any shape, radians) about a fixed unit ``axis`` -> (..., 4)."""
    a = np.asarray(angle, dtype=np.float64)[..., None] * 0.5
    return np.concatenate([np.cos(a), np.sin(a) * _unit(axis)], axis=-1)


def rotate(axis, angle, v) -> np.ndarray:
    return qrot(qaxis(axis, angle), v)


def body_quat(yaw, pitch=0.0, roll=0.0) -> np.ndarray:
    """Pelvis rotation: yaw about +Y, then forward pitch (about +X, tipping +Y towards +Z), then roll about
    +Z (positive lowers the right side... i.e. tips +Y towards -X)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    pitch = np.broadcast_to(np.asarray(pitch, dtype=np.float64), yaw.shape)
    roll = np.broadcast_to(np.asarray(roll, dtype=np.float64), yaw.shape)
    return qmul(qmul(qaxis(Y, yaw), qaxis(X, pitch)), qaxis(Z, roll))


def heading(yaw) -> np.ndarray:
    """Forward unit vector (..., 3) of a yaw."""
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=-1)


def left_of(yaw) -> np.ndarray:
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.cos(yaw), np.zeros_like(yaw), -np.sin(yaw)], axis=-1)


def foot_direction(yaw, pitch) -> np.ndarray:
    """Ankle -> toe unit vector for a foot yaw and a downward pitch."""
    yaw, pitch = np.asarray(yaw, dtype=np.float64), np.asarray(pitch, dtype=np.float64)
    c = np.cos(pitch)
    return np.stack([c * np.sin(yaw), -np.sin(pitch), c * np.cos(yaw)], axis=-1)


def slerp(q0, q1, w) -> np.ndarray:
    """Spherical interpolation between unit quaternions (broadcasting; ``w`` (...,) in [0, 1])."""
    q0, q1 = np.broadcast_arrays(np.asarray(q0, np.float64), np.asarray(q1, np.float64))
    w = np.asarray(w, dtype=np.float64)[..., None]
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    near = s < 1e-6
    safe = np.where(near, 1.0, s)
    a = np.where(near, 1.0 - w, np.sin((1.0 - w) * theta) / safe)
    b = np.where(near, w, np.sin(w * theta) / safe)
    return qnormalize(a * q0 + b * q1)


# --- two-bone IK -----------------------------------------------------------------------------------------------
def two_bone_ik(root, target, a, b, pole):
    """Middle and end joint positions of a two-bone limb from ``root`` towards ``target`` (both (N,3)),
    bone lengths ``a``, ``b``; the middle joint bends towards ``pole`` (N,3). A target out of reach is
    approached along the root-target line (the limb straightens)."""
    d_vec = target - root
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    u = d_vec / np.maximum(d, 1e-9)
    d = np.clip(d, abs(a - b) + 1e-6, (a + b) * (1.0 - 1e-6))
    x = (a * a - b * b + d * d) / (2.0 * d)
    r = np.sqrt(np.maximum(a * a - x * x, 0.0))
    p = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    p = p / np.maximum(np.linalg.norm(p, axis=-1, keepdims=True), 1e-9)
    mid = root + x * u + r * p
    end = root + d * u
    return mid, end


# --- arms --------------------------------------------------------------------------------------------------------
def arm_locals(upper_dir, fore_dir, side: int):
    """Local rotations (A_elbow, A_wrist) (N,4) that point the upper arm along ``upper_dir`` and the forearm
    along ``fore_dir``, both given in the chest frame (the collar and shoulder bones stay rigid)."""
    e, w = ELBOW[side], WRIST[side]
    a_up = qbetween(np.broadcast_to(REST[e], np.shape(upper_dir)), upper_dir)
    a_fore = qbetween(np.broadcast_to(REST[w], np.shape(fore_dir)), qrot(qinv(a_up), fore_dir))
    return a_up, a_fore


def arm_ik_locals(wrist_target, side: int, pole):
    """Arm locals that put the wrist at ``wrist_target`` (N,3, chest frame, origin at the upper spine)."""
    s = np.broadcast_to(SHOULDER_IN_CHEST[side], np.shape(wrist_target))
    elbow, wrist = two_bone_ik(s, wrist_target, UPPER_ARM[side], FOREARM[side], pole)
    return arm_locals(_unit(elbow - s), _unit(wrist - elbow), side)


# --- the solver ----------------------------------------------------------------------------------------------------
def leg_targets(toe, foot_yaw, foot_pitch, side: int):
    """Ankle target (N,3) and ankle -> toe direction for a foot state."""
    fdir = foot_direction(foot_yaw, foot_pitch)
    return toe - FOOT[side] * fdir, fdir


def hip_positions(pelvis, pelvis_quat):
    """World positions (N,2,3) of the two hip joints."""
    return pelvis[:, None] + qrot(pelvis_quat[:, None], HIP_OFFSET[None])


def pelvis_height_bound(pelvis_xz, pelvis_quat, ankle, side: int, reach: float = REACH):
    """Highest pelvis y (N,) for which the hip of ``side`` is within ``reach`` x leg length of ``ankle``
    (N,3), given the pelvis x/z and rotation. Where even a pelvis at the ankle's height is too far the
    bound is that height (the constraint cannot be met)."""
    off = qrot(pelvis_quat, np.broadcast_to(HIP_OFFSET[side], pelvis_quat.shape[:-1] + (3,)))
    dx = pelvis_xz[:, 0] + off[:, 0] - ankle[:, 0]
    dz = pelvis_xz[:, 1] + off[:, 2] - ankle[:, 2]
    ell = reach * LEG[side]
    h2 = ell * ell - dx * dx - dz * dz
    return ankle[:, 1] - off[:, 1] + np.sqrt(np.maximum(h2, 0.0))


def solve(pelvis, yaw, pitch, roll, toe, foot_yaw, foot_pitch, upper):
    """Joint positions (N,22,3) float64 of a pose description, through the project's forward kinematics.

    pelvis (N,3) root position; yaw/pitch/roll (N,) pelvis rotation; toe (N,2,3), foot_yaw (N,2),
    foot_pitch (N,2) foot targets (left, right); upper (N,22,4) local rotations A_j of the non-leg bones
    (identity for the hips and the leg entries)."""
    n = len(pelvis)
    f = np.empty((n, J, 4))
    f[:, 0] = body_quat(yaw, pitch, roll)
    for j in range(1, J):
        if j not in LEG_JOINTS:
            f[:, j] = qmul(f[:, PARENTS[j]], upper[:, j])
    hips = hip_positions(pelvis, f[:, 0])
    pelvis_left = left_of(yaw)
    for side in (LEFT, RIGHT):
        knee_j, ankle_j, toe_j = KNEE[side], ANKLE[side], TOE[side]
        ankle_t, fdir = leg_targets(toe[:, side], foot_yaw[:, side], foot_pitch[:, side], side)
        hip = hips[:, side]
        u = _unit(ankle_t - hip)
        knee_axis = _unit(pelvis_left + left_of(foot_yaw[:, side]))
        knee, ankle = two_bone_ik(hip, ankle_t, THIGH[side], SHIN[side], np.cross(u, knee_axis))
        for j, d in ((knee_j, _unit(knee - hip)), (ankle_j, _unit(ankle - knee)), (toe_j, fdir)):
            parent = f[:, PARENTS[j]]
            f[:, j] = qmul(parent, qbetween(np.broadcast_to(REST[j], d.shape), qrot(qinv(parent), d)))
    r = qmul(f, BIND[None])
    local = np.empty_like(r)
    local[:, 0] = r[:, 0]
    for chain in SKELETON.kinematic_chain:
        prev = r[:, 0]
        for j in chain[1:]:
            local[:, j] = qmul(qinv(prev), r[:, j])
            prev = r[:, j]
    return forward_kinematics(SKELETON, local, pelvis)
