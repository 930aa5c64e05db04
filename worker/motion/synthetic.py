"""Small random-but-plausible joint clips built by forward kinematics, for tests and examples.

Not the MotionEval-Synth corpus (``worker.motion.synth``): these are smooth random perturbations of a
standing pose on a randomly proportioned skeleton, walking along a random curved path.
"""
from __future__ import annotations

import numpy as np

from .quaternion import axis_angle_to_quat, forward_kinematics, qmul, yaw_quat
from .skeleton import HUMANML3D, Skeleton


def random_clip(seed: int | np.random.Generator = 0, frames: int = 60, skeleton: Skeleton = HUMANML3D,
                max_angle: float = 0.35, bone_jitter: float = 0.15, scale: float | None = None,
                turn: float | None = None) -> np.ndarray:
    """(frames, J, 3) float64 joints in metres: every joint rotates smoothly by up to ``max_angle``
    radians (sum of a few random sinusoids), bone lengths are the uniform skeleton's times a random
    factor (per bone 1 +- bone_jitter, times an overall ``scale``), the root travels and turns."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    j = skeleton.n_joints
    t = np.arange(frames) / skeleton.fps
    aa = np.zeros((frames, j, 3))
    for _ in range(3):
        amp = rng.uniform(-1, 1, size=(1, j, 3)) * max_angle / 3
        freq = rng.uniform(0.2, 2.0, size=(1, j, 3))
        phase = rng.uniform(0, 2 * np.pi, size=(1, j, 3))
        aa += amp * np.sin(2 * np.pi * freq * t[:, None, None] + phase)
    local = axis_angle_to_quat(aa)
    turn = rng.uniform(-1.5, 1.5) if turn is None else turn
    yaw = rng.uniform(-np.pi, np.pi) + turn * t
    local[:, 0] = qmul(yaw_quat(yaw), local[:, 0])
    scale = rng.uniform(0.85, 1.15) if scale is None else scale
    lengths = skeleton.bone_lengths * scale * rng.uniform(1 - bone_jitter, 1 + bone_jitter, size=j)
    offsets = skeleton.raw_offsets * lengths[:, None]
    speed = rng.uniform(0.0, 1.5)
    heading = yaw + rng.uniform(-0.3, 0.3)
    step = np.stack([np.sin(heading), np.zeros(frames), np.cos(heading)], -1) * speed / skeleton.fps
    root = np.cumsum(step, axis=0) + rng.uniform(-2, 2, size=3) * [1, 0, 1]
    leg = lengths[skeleton.kinematic_chain[0][1:]].sum()
    root[:, 1] = leg * 0.95 + 0.03 * np.sin(2 * np.pi * rng.uniform(0.5, 2) * t)
    return forward_kinematics(skeleton, local, root, offsets=offsets)
