"""Measurements on joints shared by the synth tests."""
import numpy as np

from worker.motion.synth import rig

TOES = (rig.L_TOE, rig.R_TOE)


def facing_yaw(joints) -> np.ndarray:
    """Unwrapped yaw (rad, positive = to the left) of the body's facing direction, computed from the hips and
    shoulders like the official pipeline (forward = Y x across)."""
    j = np.asarray(joints, dtype=np.float64)
    across = (j[:, rig.R_HIP] - j[:, rig.L_HIP]) + (j[:, rig.SHOULDER[1]] - j[:, rig.SHOULDER[0]])
    fwd = np.cross([0.0, 1.0, 0.0], across)
    return np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))


def planted_toe_slide(joints, on_floor: float = 1e-5) -> float:
    """Largest horizontal move (m) of a toe joint between two consecutive frames in which it is on the floor."""
    j = np.asarray(joints, dtype=np.float64)
    worst = 0.0
    for t in TOES:
        on = j[:, t, 1] < on_floor
        both = on[1:] & on[:-1]
        if both.any():
            d = np.hypot(*(j[1:, t][:, [0, 2]] - j[:-1, t][:, [0, 2]]).T)
            worst = max(worst, float(d[both].max()))
    return worst


def landings(joints, lifted: float = 0.005, on_floor: float = 1e-5) -> dict[int, int]:
    """Per toe joint, how often it comes down onto the floor after having been lifted."""
    j = np.asarray(joints, dtype=np.float64)
    out = {}
    for t in TOES:
        y = j[:, t, 1]
        count, up = 0, False
        for v in y:
            if v > lifted:
                up = True
            elif v < on_floor and up:
                count += 1
                up = False
        out[t] = count
    return out
