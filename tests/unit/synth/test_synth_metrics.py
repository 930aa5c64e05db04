"""The foot-skate and bone-length measurements on hand-made clips."""
import numpy as np

from worker.motion.synth import make_primitive_clip, rig
from worker.motion.synth.metrics import bone_length_error, bone_length_std, foot_skate


def _standing(frames=30):
    return np.repeat(make_primitive_clip("stand", 0).joints[:1].astype(np.float64), frames, axis=0)


def test_still_feet_do_not_skate():
    s = foot_skate(_standing())
    assert s["skate_cm_s"] == 0 and s["skate_ratio"] == 0 and s["contact_joint_frames"] == 29 * 4


def test_a_sliding_foot_skates():
    j = _standing()
    for per_frame, ratio in ((0.01, 0.0), (0.03, 1.0)):
        k = j.copy()
        k[:, [rig.L_ANKLE, rig.L_TOE], 2] += per_frame * np.arange(len(k))[:, None]
        s = foot_skate(k)
        # two of the four foot joints slide at per_frame * 20 fps, and both count as contact (< 4.5 cm/frame)
        assert np.isclose(s["skate_cm_s"], 100 * per_frame * 20 / 2)
        assert np.isclose(s["skate_ratio"], ratio / 2)


def test_a_lifted_foot_is_not_in_contact():
    j = _standing()
    j[:, [rig.L_ANKLE, rig.L_TOE], 1] += 0.2
    j[:, [rig.L_ANKLE, rig.L_TOE], 2] += 0.01 * np.arange(len(j))[:, None]
    s = foot_skate(j)
    assert s["skate_cm_s"] == 0 and s["contact_joint_frames"] == 29 * 2
    assert s["skate_official_cm_s"] > 0  # the official label alone calls it contact


def test_bone_lengths():
    j = make_primitive_clip("walk", 0).joints
    assert bone_length_std(j) < 1e-6 and bone_length_error(j) < 1e-5
    k = j.astype(np.float64).copy()
    k[5:, rig.L_WRIST] += [0.0, 0.01, 0.0]
    assert bone_length_error(k) > 5e-3
