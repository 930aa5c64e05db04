"""Every primitive runs and is sane, and what it animates is what its parameters (and captions) say."""
import re

import numpy as np
import pytest

from worker.motion.synth import PRIMITIVES, make_primitive_clip, rig
from worker.motion.synth.captions import NUMBERS
from worker.motion.synth.metrics import bone_length_error, foot_skate

from .helpers import facing_yaw, landings, planted_toe_slide

KINDS = sorted(PRIMITIVES)


def test_at_least_fifteen_primitives():
    assert len(PRIMITIVES) >= 15
    assert {"walk", "jog", "run", "turn", "side_step", "jump", "jump_forward", "squat", "kneel", "wave",
            "raise_arms", "kick", "clap", "bow", "spin", "crouch_walk"} <= set(PRIMITIVES)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_primitive_is_sane(kind, seed):
    c = make_primitive_clip(kind, seed)
    j = c.joints
    assert np.isfinite(j).all()
    assert j[..., 1].min() > -1e-3  # no joint below the floor
    assert bone_length_error(j) < 1e-5  # bone lengths are the target skeleton's, in every frame
    assert planted_toe_slide(j) < 1e-4  # stance: a toe on the floor does not move
    skate = foot_skate(j)
    assert skate["skate_cm_s"] < 12.0 and skate["skate_ratio"] < 0.12, skate
    assert c.primitives[0]["kind"] == kind and len(c.captions) == 3


def _yaw_change(c):
    y = facing_yaw(c.joints)
    return np.rad2deg(y[-1] - y[0])


@pytest.mark.parametrize("direction,angle", [("left", 90), ("right", 90), ("left", 45), ("right", 135),
                                             ("left", 180), ("right", 180)])
def test_turn_turns_by_the_angle(direction, angle):
    for seed in (0, 1):
        c = make_primitive_clip("turn", seed, direction=direction, angle=angle)
        expected = angle if direction == "left" else -angle
        assert abs(_yaw_change(c) - expected) < 10.0
        root = c.joints[:, rig.PELVIS]
        assert np.hypot(*(root[-1] - root[0])[[0, 2]]) < 0.1  # in place
        assert sum(landings(c.joints).values()) == c.primitives[0]["steps"] == {45: 2, 90: 3, 135: 4, 180: 4}[angle]
        toes_up = c.joints[:, [rig.L_TOE, rig.R_TOE], 1] > 1e-5
        assert not (toes_up[:, 0] & toes_up[:, 1]).any()  # one foot at a time
        rotation = "counterclockwise" if direction == "left" else "clockwise"
        for cap in c.captions:
            words = cap.split()
            assert ("right" if direction == "left" else "left") not in words
            assert ("clockwise" if direction == "left" else "counterclockwise") not in words
            if angle != 180:  # "turns around" need not say which way
                assert direction in words or rotation in words


@pytest.mark.parametrize("direction", ["left", "right"])
def test_spin_is_a_full_turn(direction):
    c = make_primitive_clip("spin", 3, direction=direction)
    assert abs(_yaw_change(c) - (360 if direction == "left" else -360)) < 15.0


def _path(joints, j, ref=rig.SPINE3):
    rel = joints[:, j] - joints[:, ref]
    return float(np.linalg.norm(np.diff(rel, axis=0), axis=-1).sum())


@pytest.mark.parametrize("hand", ["left", "right", "both"])
def test_wave_moves_the_named_hand(hand):
    for seed in (0, 1, 2):
        c = make_primitive_clip("wave", seed, hand=hand)
        left, right = _path(c.joints, rig.L_WRIST), _path(c.joints, rig.R_WRIST)
        if hand == "left":
            assert left > 3 * right
        elif hand == "right":
            assert right > 3 * left
        else:
            assert min(left, right) > 0.5 * max(left, right)
        for cap in c.captions:
            assert {"left": "right", "right": "left", "both": "left"}[hand] not in cap.split()


@pytest.mark.parametrize("kind", ["walk", "jog", "run"])
@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_gait_takes_the_steps_it_says(kind, direction):
    for seed, steps in ((0, 4), (1, 6)):
        c = make_primitive_clip(kind, seed, direction=direction, steps=steps)
        assert sum(landings(c.joints).values()) == steps
        root = c.joints[:, rig.PELVIS]
        travel = root[-1, 2] - root[0, 2]
        assert (travel > 0.3) if direction == "forward" else (travel < -0.3)
        assert abs(root[-1, 0] - root[0, 0]) < 0.1
        for cap in c.captions:
            said = [w for w in re.findall(r"[a-z]+", cap) if w in NUMBERS]
            assert said in ([], [NUMBERS[steps]])


@pytest.mark.parametrize("direction", ["left", "right"])
def test_side_step_goes_sideways(direction):
    c = make_primitive_clip("side_step", 0, direction=direction, steps=3)
    dx = c.joints[-1, rig.PELVIS, 0] - c.joints[0, rig.PELVIS, 0]  # +x is the character's left
    assert (dx > 0.4) if direction == "left" else (dx < -0.4)
    assert sum(landings(c.joints).values()) == 6


@pytest.mark.parametrize("leg", ["left", "right"])
def test_kick_lifts_the_named_leg(leg):
    c = make_primitive_clip("kick", 0, leg=leg)
    lk, rk = c.joints[:, rig.L_ANKLE, 1].max(), c.joints[:, rig.R_ANKLE, 1].max()
    assert (lk - rk > 0.2) if leg == "left" else (rk - lk > 0.2)


@pytest.mark.parametrize("knee", ["left", "right"])
def test_kneel_puts_the_named_knee_down(knee):
    c = make_primitive_clip("kneel", 0, knee=knee, stand_up=True)
    down, up = (rig.L_KNEE, rig.R_KNEE) if knee == "left" else (rig.R_KNEE, rig.L_KNEE)
    assert 0.0 < c.joints[:, down, 1].min() < 0.1
    assert c.joints[:, up, 1].min() > 0.3
    assert c.joints[-1, rig.PELVIS, 1] > 0.85  # and back up


def test_jumps_leave_the_floor_the_said_number_of_times():
    for count in (1, 2, 3):
        c = make_primitive_clip("jump", 0, count=count, height=0.2)
        airborne = np.min(c.joints[:, [rig.L_TOE, rig.R_TOE], 1], axis=1) > 0.02
        flights = int(np.sum(airborne[1:] & ~airborne[:-1]))
        assert flights == count
        root = c.joints[:, rig.PELVIS]
        assert np.hypot(*(root[-1] - root[0])[[0, 2]]) < 0.05


def test_jump_forward_covers_its_distance():
    c = make_primitive_clip("jump_forward", 0, distance=0.9)
    assert abs((c.joints[-1, rig.PELVIS, 2] - c.joints[0, rig.PELVIS, 2]) - 0.9) < 0.05


def test_raise_arms_up_puts_the_wrists_above_the_head():
    c = make_primitive_clip("raise_arms", 0, arms="both", mode="up", lower=True)
    above = (c.joints[:, [rig.L_WRIST, rig.R_WRIST], 1] > c.joints[:, [rig.HEAD], 1]).all(axis=1)
    assert above.any() and not above[-1]


def test_clap_brings_the_hands_together_count_times():
    c = make_primitive_clip("clap", 0, count=4)
    d = np.linalg.norm(c.joints[:, rig.L_WRIST] - c.joints[:, rig.R_WRIST], axis=-1)
    minima = (d[1:-1] < d[:-2]) & (d[1:-1] <= d[2:]) & (d[1:-1] < 0.1)
    assert int(minima.sum()) == 4


def test_squat_goes_down_count_times():
    c = make_primitive_clip("squat", 0, count=2, depth=0.8)
    y = c.joints[:, rig.PELVIS, 1]
    low = y < y[0] - 0.2
    assert int(np.sum(low[1:] & ~low[:-1])) == 2


def test_bow_bends_the_torso_by_about_its_depth():
    c = make_primitive_clip("bow", 0, depth=60.0)
    spine = c.joints[:, rig.NECK] - c.joints[:, rig.PELVIS]
    tilt = np.rad2deg(np.arctan2(spine[:, 2], spine[:, 1]))
    assert 40 < tilt.max() - tilt[0] < 80


def test_unknown_primitive_or_parameter_is_refused():
    with pytest.raises(ValueError, match="unknown primitive"):
        make_primitive_clip("moonwalk")
    with pytest.raises(ValueError, match="no parameter"):
        make_primitive_clip("turn", angel=90)
