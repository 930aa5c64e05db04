"""Physical-sanity and caption-variety measurements of synthetic (or any HumanML3D-skeleton) clips.

Foot skate. A foot joint (ankles 7/8, toes 10/11) is *in contact* in frame t when the official contact
label is 1 -- squared displacement to frame t+1 below 0.002 m^2, :func:`worker.motion.features.foot_contacts`
-- **and** it is on the floor: no more than 5 cm above the height it has when the foot stands flat (toe
joint 0 m, ankle joint ``rig.ANKLE_HEIGHT``; the floor is y = 0). Over those joint-frames we report

* ``skate_cm_s``: the mean horizontal speed |dx, dz| x 20 fps, in cm/s;
* ``skate_ratio``: the share whose horizontal slide to the next frame exceeds 2.5 cm (the foot-skating
  ratio of e.g. GMD, Karunratanakul et al. 2023, which uses the same 2.5 cm and 5 cm);
* ``skate_official_cm_s``: the mean horizontal speed over all frames the official label calls contact,
  at any height (what a model trained on the contact channel sees).
"""
from __future__ import annotations

import numpy as np

from ..features import foot_contacts
from ..skeleton import HUMANML3D
from . import rig

FOOT_JOINTS = (rig.L_ANKLE, rig.L_TOE, rig.R_ANKLE, rig.R_TOE)  # the official contact order
FLAT_HEIGHT = np.array([rig.ANKLE_HEIGHT[0], 0.0, rig.ANKLE_HEIGHT[1], 0.0])
NEAR_FLOOR = 0.05
SLIDE = 0.025


def foot_skate_sums(joints, floor: float | None = None) -> dict[str, float]:
    """Additive sums for :func:`summarise_skate` (so clips can be pooled). ``floor`` defaults to 0 for
    generator output; pass ``joints[..., 1].min()`` for a clip whose floor is its lowest joint."""
    p = np.asarray(joints, dtype=np.float64)
    if floor is not None:
        p = p.copy()
        p[..., 1] -= floor
    fl, fr = foot_contacts(p, HUMANML3D)
    official = np.concatenate([fl, fr], axis=1) > 0.5  # (T-1, 4)
    feet = p[:, list(FOOT_JOINTS)]
    d = feet[1:] - feet[:-1]
    hspeed = np.hypot(d[..., 0], d[..., 2])  # m per frame
    near = feet[:-1, :, 1] <= FLAT_HEIGHT + NEAR_FLOOR
    contact = official & near
    return {
        "contact_frames": float(contact.sum()),
        "contact_speed_sum": float(hspeed[contact].sum() * rig.FPS),
        "contact_slides": float((hspeed[contact] > SLIDE).sum()),
        "official_frames": float(official.sum()),
        "official_speed_sum": float(hspeed[official].sum() * rig.FPS),
    }


def summarise_skate(sums: dict[str, float]) -> dict[str, float]:
    c, o = max(sums["contact_frames"], 1.0), max(sums["official_frames"], 1.0)
    return {
        "skate_cm_s": 100.0 * sums["contact_speed_sum"] / c,
        "skate_ratio": sums["contact_slides"] / c,
        "skate_official_cm_s": 100.0 * sums["official_speed_sum"] / o,
        "contact_joint_frames": int(sums["contact_frames"]),
    }


def foot_skate(joints, floor: float | None = None) -> dict[str, float]:
    return summarise_skate(foot_skate_sums(joints, floor))


def bone_length_std(joints) -> float:
    """Largest per-bone standard deviation of the bone length over the frames (m)."""
    p = np.asarray(joints, dtype=np.float64)
    lengths = np.linalg.norm(p[:, 1:] - p[:, rig.PARENTS[1:]], axis=-1)
    return float(lengths.std(axis=0).max())


def bone_length_error(joints) -> float:
    """Largest deviation of any bone length in any frame from the target skeleton's (m)."""
    p = np.asarray(joints, dtype=np.float64)
    lengths = np.linalg.norm(p[:, 1:] - p[:, rig.PARENTS[1:]], axis=-1)
    return float(np.abs(lengths - rig.BONE[1:]).max())

