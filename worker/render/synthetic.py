"""A walking stick figure for both skeletons. It ships with the workers because their warm-up describes it
(worker/tasks.py: the first real task pays no first-use cost); tests, benchmarks and the pictures
in docs/ use it too.

Built from the skeleton's target offsets (metres, y up, facing +z) by swinging the limbs about their
hips and shoulders; the root walks forward along +z and bobs.
"""
import numpy as np

from worker.motion.skeleton import get_skeleton

# (upper joint, knee/elbow joint, phase sign, swing amplitude in radians): legs, then arms
_LIMBS = {
    "humanml3d": [(1, 4, 1, 0.45), (2, 5, -1, 0.45), (16, 18, -1, 0.35), (17, 19, 1, 0.35)],
    "kit": [(16, 17, 1, 0.45), (11, 12, -1, 0.45), (8, 9, -1, 0.35), (5, 6, 1, 0.35)],
}
_LEGS = {"humanml3d": (1, 2), "kit": (16, 11)}


def rest_pose(skeleton: str) -> np.ndarray:
    """(J, 3) rest pose from the skeleton's target offsets, standing on y = 0."""
    sk = get_skeleton(skeleton)
    pose = np.zeros((sk.n_joints, 3))
    for j in range(1, sk.n_joints):  # parents precede children in both joint orders
        pose[j] = pose[sk.parents[j]] + sk.target_offsets[j]
    pose[:, 1] -= pose[:, 1].min()
    return pose


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _descendants(parents: list[int], joint: int) -> list[int]:
    out, frontier = [], [joint]
    while frontier:
        kids = [k for k, p in enumerate(parents) if p in frontier]
        out += kids
        frontier = kids
    return out


def walking_figure(skeleton: str = "humanml3d", n_frames: int = 196, *, speed: float = 1.1,
                   stride_hz: float = 0.9, turn: float = 0.0) -> np.ndarray:
    """(n_frames, J, 3) float32 joint positions of a figure walking at `speed` m/s; `turn` rad/s yaw."""
    sk = get_skeleton(skeleton)
    parents = sk.parents
    base = rest_pose(skeleton)
    fps = sk.fps
    out = np.empty((n_frames, sk.n_joints, 3), dtype=np.float64)
    for f in range(n_frames):
        t = f / fps
        phase = 2 * np.pi * stride_hz * t
        pose = base.copy()
        for upper, lower, sign, amp in _LIMBS[skeleton]:
            swing = sign * amp * np.sin(phase)
            below_lower = _descendants(parents, lower)
            # bend the knee/elbow (only forward), then swing the whole limb from the hip/shoulder
            bend = 0.5 * amp * (1 + np.sin(phase + sign * np.pi / 2))
            knee = pose[lower].copy()
            pose[below_lower] = (pose[below_lower] - knee) @ _rot_x(bend if upper in _LEGS[skeleton] else -bend).T + knee
            hip = pose[upper].copy()
            moving = [lower] + below_lower
            pose[moving] = (pose[moving] - hip) @ _rot_x(-swing).T + hip
        yaw = turn * t
        c, s = np.cos(yaw), np.sin(yaw)
        pose = pose @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]).T
        heading = np.array([s, 0.0, c])
        pose += heading * speed * t + np.array([0.0, 0.02 * np.cos(2 * phase), 0.0])
        out[f] = pose
    return out.astype(np.float32)
