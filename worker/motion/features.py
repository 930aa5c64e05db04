"""HumanML3D / KIT-ML pose features: joints (T,J,3) <-> features (T-1, 263 | 251).

``joints_to_features`` is the official ``process_file`` (HumanML3D ``motion_representation.ipynb`` ==
TM2T ``scripts/motion_process.py``), step by step:

1. retarget to the uniform target skeleton (IK without smoothing on the source, FK with the target
   offsets, root trajectory scaled by the ratio of leg lengths);
2. put the floor (the lowest joint over the whole clip) at y = 0;
3. move the frame-0 root to x = z = 0;
4. rotate about Y so that frame 0 faces +Z (across = (r_hip - l_hip) + (r_shoulder - l_shoulder));
5. foot contacts: squared displacement to the next frame below the threshold;
6. IK with the facing direction Gaussian-smoothed over time (sigma 20, mode 'nearest'), root rotation of
   frame 0 forced to identity and -- the official quirk -- the hip term of the IK's across vector taken
   with the opposite sign (l_hip - r_hip) while the shoulder term keeps r - l;
7. ric: joints relative to the root's x/z, rotated into the root's facing frame;
8. rows 0..T-2 of [half-angle yaw velocity, root x/z velocity in the facing frame, root height, ric,
   6D rotations of joints 1..J-1, local velocities of all joints, contacts (left, right)].

The root quaternions are used without ``qfix`` as the official ``get_cont6d_params`` does (see
``joints_to_features``'s ``qfix`` option for the continuous variant).

``features_to_joints`` is the official ``recover_from_ric``. Everything computes in float64; results are
float32 like the official files. Features are in the data set's own units (metres for HumanML3D,
millimetres for KIT-ML, like the official KIT features); joints given to and returned by this module are
in metres (pass ``units="data"`` to get KIT joints in millimetres, as the official ``new_joints``).
"""
from __future__ import annotations

import itertools

import numpy as np
from scipy.ndimage import gaussian_filter1d

from . import quaternion as _quaternion
from .quaternion import (
    IDENTITY,
    forward_kinematics,
    qbetween,
    qinv,
    qmul,
    qrot,
    quat_to_cont6d,
)
from .skeleton import HUMANML3D, Skeleton, get_skeleton

__all__ = [
    "canonicalise",
    "feature_slices",
    "features_to_joints",
    "foot_contacts",
    "inverse_kinematics",
    "joints_to_features",
    "mirror_features",
    "mirror_joints",
    "recover_root_rot_pos",
    "uniform_skeleton",
]

_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])
_MIRROR_X = np.array([-1.0, 1.0, 1.0])
_MIRROR_6D = np.array([1.0, -1.0, -1.0, -1.0, 1.0, 1.0])


def feature_slices(skeleton: Skeleton = HUMANML3D) -> dict[str, slice]:
    """Blocks of the feature vector: root_rot_vel, root_lin_vel, root_y, ric, rot, local_vel, contacts."""
    j = skeleton.n_joints
    ric0 = 4
    rot0 = ric0 + 3 * (j - 1)
    vel0 = rot0 + 6 * (j - 1)
    con0 = vel0 + 3 * j
    return {
        "root_rot_vel": slice(0, 1),
        "root_lin_vel": slice(1, 3),
        "root_y": slice(3, 4),
        "ric": slice(ric0, rot0),
        "rot": slice(rot0, vel0),
        "local_vel": slice(vel0, con0),
        "contacts": slice(con0, con0 + 4),
    }


def _joints_array(joints, skeleton: Skeleton, min_frames: int = 2) -> np.ndarray:
    a = np.asarray(joints, dtype=np.float64)
    if a.ndim == 2 and a.shape[1] == 3 * skeleton.n_joints:
        a = a.reshape(len(a), skeleton.n_joints, 3)
    if a.ndim != 3 or a.shape[1:] != (skeleton.n_joints, 3):
        raise ValueError(f"expected joints of shape (T, {skeleton.n_joints}, 3) for {skeleton.name}, got {a.shape}")
    if len(a) < min_frames:
        raise ValueError(f"need at least {min_frames} frames, got {len(a)}")
    return a


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n == 0, 1.0, n)


def inverse_kinematics(joints, skeleton: Skeleton = HUMANML3D, smooth_forward: bool = False) -> np.ndarray:
    """Local joint rotations (T,J,4) whose :func:`~worker.motion.quaternion.forward_kinematics` with the
    clip's own bone lengths gives back ``joints`` -- the official ``Skeleton.inverse_kinematics_np``.

    The root rotation turns the body's facing direction to +Z (frame 0 forced to identity); with
    ``smooth_forward`` the facing direction is Gaussian-smoothed (sigma 20 frames, mode 'nearest') first.
    The facing direction uses the official hip-term sign (see the module docstring). Each bone's rotation
    is the shortest arc from its raw offset direction to the bone, made local to the rotation accumulated
    along its kinematic chain (which starts at the root rotation, also for the arm chains)."""
    p = _joints_array(joints, skeleton, min_frames=1)
    r_hip, l_hip, sdr_r, sdr_l = skeleton.face_joints
    # Official quirk: the IK unpacks face_joint_indx as (l_hip, r_hip, sdr_r, sdr_l).
    across = (p[:, l_hip] - p[:, r_hip]) + (p[:, sdr_r] - p[:, sdr_l])
    across = _normalize(across)
    forward = np.cross(_Y, across)
    if smooth_forward:
        forward = gaussian_filter1d(forward, 20, axis=0, mode="nearest")
    forward = _normalize(forward)
    root_quat = qbetween(forward, np.broadcast_to(_Z, forward.shape))
    root_quat[0] = IDENTITY
    t, j = p.shape[:2]
    quats = np.zeros((t, j, 4))
    quats[:, 0] = root_quat
    for chain in skeleton.kinematic_chain:
        r = root_quat
        for a, b in itertools.pairwise(chain):
            u = np.broadcast_to(skeleton.raw_offsets[b], (t, 3))
            v = _normalize(p[:, b] - p[:, a])
            rot = qbetween(u, v)
            local = qmul(qinv(r), rot)
            quats[:, b] = local
            r = qmul(r, local)
    return quats


def uniform_skeleton(joints, skeleton: Skeleton = HUMANML3D) -> np.ndarray:
    """Retarget a clip to the skeleton's uniform target bone lengths (official ``uniform_skeleton``)."""
    p = _joints_array(joints, skeleton, min_frames=1)
    tgt = skeleton.target_offsets_data_units()
    src = skeleton.offsets_from_joints(p[0])
    l1, l2 = skeleton.l_idx1, skeleton.l_idx2
    src_leg = np.abs(src[l1]).max() + np.abs(src[l2]).max()
    tgt_leg = np.abs(tgt[l1]).max() + np.abs(tgt[l2]).max()
    if src_leg <= 0:
        raise ValueError("the clip's leg has zero length in frame 0: cannot retarget")
    root = p[:, 0] * (tgt_leg / src_leg)
    quats = inverse_kinematics(p, skeleton, smooth_forward=False)
    return forward_kinematics(skeleton, quats, root, offsets=tgt)


def _canonical(joints, skeleton: Skeleton) -> np.ndarray:
    """Steps 1-4 of process_file: uniform skeleton, floor, XZ origin, face +Z (float64, T frames)."""
    p = uniform_skeleton(joints, skeleton)
    p[:, :, 1] -= p[:, :, 1].min()
    init = p[0].copy()
    p = p - init[0] * np.array([1.0, 0.0, 1.0])
    r_hip, l_hip, sdr_r, sdr_l = skeleton.face_joints
    across = _normalize((init[r_hip] - init[l_hip]) + (init[sdr_r] - init[sdr_l]))
    forward = _normalize(np.cross(_Y, across))
    q = qbetween(forward, _Z)
    return qrot(q, p)


def foot_contacts(positions, skeleton: Skeleton = HUMANML3D, feet_threshold: float | None = None):
    """(feet_l, feet_r), each (T-1, 2) float: 1 where the squared displacement to the next frame is below
    the threshold (official ``foot_detect``; its height factor is unused there too)."""
    p = np.asarray(positions, dtype=np.float64)
    thr = skeleton.feet_threshold if feet_threshold is None else float(feet_threshold)

    def detect(fid):
        d = p[1:, fid] - p[:-1, fid]
        return ((d[..., 0] ** 2 + d[..., 1] ** 2 + d[..., 2] ** 2) < thr).astype(np.float64)

    return detect(list(skeleton.fid_l)), detect(list(skeleton.fid_r))


def joints_to_features(joints, skeleton: Skeleton = HUMANML3D, feet_threshold: float | None = None, *,
                       qfix: bool = False) -> np.ndarray:
    """Official ``process_file``: joints (T,J,3) -> features (T-1, 263 | 251) float32.

    ``qfix=False`` (default) is the official ``get_cont6d_params``: the IK's root quaternions are used as they
    come, so where the root quaternion changes sign between two frames (the facing direction sweeping through
    the back, e.g. a spin) that frame's yaw velocity (dim 0, arcsin of the delta quaternion's y) has the wrong
    sign. Every HumanML3D file and official checkpoint carries this. ``qfix=True`` first makes successive
    quaternions continuous (``qfix``), which gives the true yaw velocity at those frames; nothing else changes
    (rotations, positions and velocities do not depend on a quaternion's sign)."""
    skeleton = get_skeleton(skeleton)
    pos = _canonical(_joints_array(joints, skeleton, min_frames=2), skeleton)
    t, _j = pos.shape[:2]
    feet_l, feet_r = foot_contacts(pos, skeleton, feet_threshold)

    quats = inverse_kinematics(pos, skeleton, smooth_forward=True)
    if qfix:
        quats = _quaternion.qfix(quats)
    cont6d = quat_to_cont6d(quats)
    r_rot = quats[:, 0]
    velocity = qrot(r_rot[1:], pos[1:, 0] - pos[:-1, 0])
    r_velocity = qmul(r_rot[1:], qinv(r_rot[:-1]))

    ric = pos.copy()
    ric[..., 0] -= pos[:, 0:1, 0]
    ric[..., 2] -= pos[:, 0:1, 2]
    ric = qrot(r_rot[:, None], ric)
    root_y = ric[:, 0, 1:2]

    local_vel = qrot(r_rot[:-1, None], pos[1:] - pos[:-1]).reshape(t - 1, -1)
    out = np.concatenate([
        np.arcsin(np.clip(r_velocity[:, 2:3], -1.0, 1.0)),
        velocity[:, [0, 2]],
        root_y[:-1],
        ric[:-1, 1:].reshape(t - 1, -1),
        cont6d[:-1, 1:].reshape(t - 1, -1),
        local_vel,
        feet_l,
        feet_r,
    ], axis=-1)
    assert out.shape == (t - 1, skeleton.feature_dim)
    return out.astype(np.float32)


def _unit_divisor(skeleton: Skeleton, units: str) -> float:
    if units == "m":
        return skeleton.units_per_metre
    if units == "data":
        return 1.0
    raise ValueError(f"units must be 'm' or 'data', not {units!r}")


def canonicalise(joints, skeleton: Skeleton = HUMANML3D, *, units: str = "m") -> np.ndarray:
    """What a joints -> features -> joints round trip returns: the clip retargeted to the uniform skeleton,
    on the floor, starting at the XZ origin facing +Z, last frame dropped. (T-1, J, 3) float32."""
    skeleton = get_skeleton(skeleton)
    return (_canonical(joints, skeleton)[:-1] / _unit_divisor(skeleton, units)).astype(np.float32)


def _features_array(features, skeleton: Skeleton) -> np.ndarray:
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] != skeleton.feature_dim:
        raise ValueError(f"expected features of shape (T, {skeleton.feature_dim}) for {skeleton.name}, got {f.shape}")
    return f


def recover_root_rot_pos(features, skeleton: Skeleton = HUMANML3D) -> tuple[np.ndarray, np.ndarray]:
    """Official ``recover_root_rot_pos``: root yaw quaternions (T,4) and root positions (T,3)."""
    f = _features_array(features, get_skeleton(skeleton))
    ang = np.zeros(len(f))
    ang[1:] = np.cumsum(f[:-1, 0])
    quat = np.zeros((len(f), 4))
    quat[:, 0] = np.cos(ang)
    quat[:, 2] = np.sin(ang)
    r_pos = np.zeros((len(f), 3))
    r_pos[1:, [0, 2]] = f[:-1, 1:3]
    r_pos = np.cumsum(qrot(qinv(quat), r_pos), axis=0)
    r_pos[:, 1] = f[:, 3]
    return quat, r_pos


def features_to_joints(features, skeleton: Skeleton = HUMANML3D, *, units: str = "m") -> np.ndarray:
    """Official ``recover_from_ric``: features (T, D) -> joints (T, J, 3) float32, in metres (``units="data"``:
    the data set's own units, i.e. millimetres for KIT-ML)."""
    skeleton = get_skeleton(skeleton)
    div = _unit_divisor(skeleton, units)
    f = _features_array(features, skeleton)
    j = skeleton.n_joints
    quat, r_pos = recover_root_rot_pos(f, skeleton)
    ric = f[:, feature_slices(skeleton)["ric"]].reshape(len(f), j - 1, 3)
    pos = qrot(qinv(quat)[:, None], ric)
    pos[..., 0] += r_pos[:, None, 0]
    pos[..., 2] += r_pos[:, None, 2]
    return (np.concatenate([r_pos[:, None], pos], axis=1) / div).astype(np.float32)


def mirror_joints(joints, skeleton: Skeleton = HUMANML3D) -> np.ndarray:
    """The data set's 'M' clips: x negated and left/right joints swapped (its own inverse)."""
    skeleton = get_skeleton(skeleton)
    a = np.asarray(joints)
    dtype = a.dtype if a.dtype.kind == "f" else np.float64
    p = _joints_array(a, skeleton, min_frames=1)
    return (p[:, skeleton.mirror] * _MIRROR_X).astype(dtype)


def mirror_features(features, skeleton: Skeleton = HUMANML3D) -> np.ndarray:
    """Mirror a features clip directly (its own inverse): yaw velocity and x velocities negated, ric and
    local velocities mirrored and swapped left/right, 6D rotations conjugated by the reflection
    (R -> M R M, M = diag(-1,1,1)) and swapped, contacts swapped. ``features_to_joints`` of the result is
    ``mirror_joints`` of ``features_to_joints``. (The official 'M' files were computed from mirrored raw
    joints retargeted to the slightly asymmetric uniform skeleton, so they differ in the bone lengths.)"""
    skeleton = get_skeleton(skeleton)
    a = np.asarray(features)
    dtype = a.dtype if a.dtype.kind == "f" else np.float64
    f = _features_array(a, skeleton)
    t, _j = len(f), skeleton.n_joints
    m = skeleton.mirror
    s = feature_slices(skeleton)
    out = f.copy()
    out[:, 0] = -f[:, 0]
    out[:, 1] = -f[:, 1]

    def per_joint(block, width, sign, has_root):
        x = f[:, s[block]].reshape(t, -1, width)
        if not has_root:
            x = np.concatenate([np.zeros((t, 1, width)), x], axis=1)
        x = x[:, m] * sign
        if not has_root:
            x = x[:, 1:]
        out[:, s[block]] = x.reshape(t, -1)

    per_joint("ric", 3, _MIRROR_X, False)
    per_joint("rot", 6, _MIRROR_6D, False)
    per_joint("local_vel", 3, _MIRROR_X, True)
    cj = skeleton.contact_joints
    order = [cj.index(m[c]) for c in cj]
    out[:, s["contacts"]] = f[:, s["contacts"]][:, order]
    return out.astype(dtype)
