"""The parameterised motion primitives of MotionEval-Synth.

Each primitive has a sampler (random parameters, a plain dict that the captions are written from) and a
builder (parameters + the start stance + the clip's style -> a :class:`~.segments.Segment` in the
primitive's own frame). All randomness comes from the generator passed in, so a seed fixes everything.

Locomotion (walk, jog, run forwards or backwards, crouch-walk, side-steps) and turning in place (turn,
spin) are footstep plans: every foot lands on a planned footprint and stays exactly there until it lifts
again (it may roll onto its toe first); the pelvis moves smoothly over the feet and the legs follow by IK.
Jumps are a crouch, a push-off onto the toes, a ballistic flight and a landing that absorbs. The upper-body
primitives (wave, raise arms, clap, bow) keep both feet planted where they are.

Longer than the project's ~400 lines on purpose: one sampler and one builder per primitive, side by side,
so each primitive's parameters and its animation are read together.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import rig
from .rig import FOOT, FOOT_PITCH, FPS, LEFT, RIGHT, SHIN, SIDE_SIGN, THIGH, X, Y
from .segments import (
    GRAVITY,
    Segment,
    Start,
    Step,
    Style,
    ankle_xz_of,
    apply_steps,
    blend_joint,
    compose_joint,
    envelope,
    hermite,
    neutral_feet,
    pchip,
    ramp,
    rest_arms,
    set_arm,
    smoothstep,
    spherical,
    standing,
    swing_arm_dirs,
    times,
    toe_of,
)

D = np.deg2rad


def _frames(t_end: float) -> int:
    return math.ceil(t_end * FPS) + 1


def _lead(rng) -> float:
    return float(rng.uniform(0.2, 0.35))


def _tail(rng) -> float:
    return float(rng.uniform(0.3, 0.45))


def _u(rng, lo, hi) -> float:
    return float(rng.uniform(lo, hi))


def _other(side: int) -> int:
    return 1 - side


def _side_name(side: int) -> str:
    return "left" if side == LEFT else "right"


def _side_of(name: str) -> int:
    return LEFT if name == "left" else RIGHT


def _pace(u: float) -> str:
    return "slow" if u < 0.3 else ("fast" if u > 0.7 else "normal")


def _phased(start: Start, style: Style, rng, rise: float, act: float, fall: float | None):
    """A standing segment for a pose held in place: a lead-in, ``rise`` s into the pose, ``act`` s in it,
    ``fall`` s back and a tail (``fall`` None: the segment ends in the pose). Returns the segment, its
    times, the 0 -> 1 -> 0 envelope of the pose and the start and end (s) of ``act``."""
    t0 = _lead(rng)
    t1, t2 = t0 + rise, t0 + rise + act
    t3 = t2 + (fall or 0.0)
    seg = standing(_frames(t3 if fall is None else t3 + _tail(rng)), start, style)
    t = times(seg.n)
    env = ramp(t, t0, t1) if fall is None else envelope(t, t0, t1, t2, t3)
    return seg, t, env, (t1, t2)


# --- locomotion -------------------------------------------------------------------------------------------------
GAITS = {
    # duty: share of a stride a foot is on the ground; heel: toe-pivot before lift-off (deg); lower: pelvis
    # drop (m); bob: extra pelvis dip at mid-stance (running); lean (deg); arm swing (deg); elbow (deg)
    "walk": {"duty": 0.6, "lift": (0.06, 0.10), "heel": (18, 28), "bob": 0.0, "lower": (0.0, 0.01), "lean": (1, 4),
                 "arm": (12, 24), "elbow": (12, 25), "sway": 0.022, "twist": 4.0, "bias": 0.0},
    "jog": {"duty": 0.42, "lift": (0.09, 0.14), "heel": (26, 36), "bob": 0.025, "lower": (0.03, 0.05), "lean": (4, 8),
                "arm": (22, 36), "elbow": (70, 90), "sway": 0.01, "twist": 5.0, "bias": 8.0},
    "run": {"duty": 0.36, "lift": (0.13, 0.2), "heel": (32, 42), "bob": 0.035, "lower": (0.05, 0.07), "lean": (8, 14),
                "arm": (30, 48), "elbow": (80, 100), "sway": 0.006, "twist": 6.0, "bias": 10.0},
    "crouch": {"duty": 0.65, "lift": (0.05, 0.08), "heel": (8, 16), "bob": 0.0, "lower": (0.2, 0.28), "lean": (28, 40),
                   "arm": (6, 12), "elbow": (35, 60), "sway": 0.025, "twist": 3.0, "bias": 20.0},
}
PACES = {  # (step length m, cadence steps/s, step counts)
    ("walk", "forward"): ((0.5, 0.75), (1.6, 2.1), (2, 8)),
    ("walk", "backward"): ((0.3, 0.5), (1.4, 1.9), (2, 6)),
    ("jog", "forward"): ((0.7, 0.95), (2.4, 2.8), (4, 10)),
    ("jog", "backward"): ((0.42, 0.6), (2.2, 2.6), (3, 8)),
    ("run", "forward"): ((0.95, 1.3), (2.8, 3.2), (4, 12)),
    ("run", "backward"): ((0.5, 0.7), (2.5, 2.9), (3, 8)),
    ("crouch", "forward"): ((0.3, 0.45), (1.3, 1.7), (2, 7)),
}


def _sample_gait(gait: str, rng, direction: str | None = None) -> dict:
    if direction is None:
        direction = "backward" if rng.random() < 0.3 else "forward"
    (l0, l1), (c0, c1), (n0, n1) = PACES[(gait, direction)]
    p = {"direction": direction, "steps": int(rng.integers(n0, n1 + 1)), "step_length": round(_u(rng, l0, l1), 3),
         "cadence": round(_u(rng, c0, c1), 3), "first_foot": _side_name(int(rng.integers(2)))}
    if gait == "crouch":
        p["depth"] = round(_u(rng, *GAITS["crouch"]["lower"]), 3)
    return p


def _derive_gait(gait: str, p: dict, style) -> dict:
    """Speed, and the pace the captions name: where step length and cadence lie in the gait's ranges."""
    (l0, l1), (c0, c1), _ = PACES[(gait, p["direction"])]
    u = 0.5 * (np.clip((p["step_length"] - l0) / (l1 - l0), 0, 1) + np.clip((p["cadence"] - c0) / (c1 - c0), 0, 1))
    return {**p, "speed_mps": round(p["step_length"] * p["cadence"] * style.speed, 2), "pace": _pace(float(u))}


def _build_gait(gait: str, p: dict, start: Start, style: Style, rng) -> Segment:
    g = GAITS[gait]
    back = p["direction"] == "backward"
    sign = -1.0 if back else 1.0
    length, cadence, n = p["step_length"], p["cadence"] * style.speed, p["steps"]
    duty = g["duty"]
    swing = 2.0 * (1.0 - duty) / cadence
    stance = 2.0 * duty / cadence
    mult = np.ones(max(n - 1, 1))
    dt = np.full(n, 1.0 / cadence)
    dt[0] *= 1.25
    if gait in ("jog", "run") and n > 3:
        mult[0], mult[1], mult[-1] = 0.6, 0.85, 0.8
        dt[1] *= 1.1
        dt[-2] *= 1.1
    t0 = _lead(rng)
    t_lift = t0 + np.concatenate([[0.0], np.cumsum(dt[:-1])])
    first = _side_of(p["first_foot"])
    ankle = np.array([ankle_xz_of(start.toe[s], start.foot_yaw[s], s) for s in (LEFT, RIGHT)])
    along = ankle[:, 1].copy()
    heel = 0.0 if back else D(_u(rng, *g["heel"]))
    steps, mids, lands = [], [], []
    for k in range(n):
        side = first if k % 2 == 0 else _other(first)
        other = _other(side)
        along[side] = along[other] + (sign * length * mult[k] if k < n - 1 else 0.0)
        yaw = SIDE_SIGN[side] * style.toe_out
        toe = toe_of((SIDE_SIGN[side] * style.half_width, along[side]), yaw, side)
        t_land = t_lift[k] + swing * (1.1 if k == n - 1 else 1.0)
        steps.append(Step(side, float(t_lift[k]), float(t_land), toe, yaw, lift=_u(rng, *g["lift"]),
                          heel=heel * (0.5 if k == n - 1 else 1.0), heel_time=min(0.25, 0.4 * stance),
                          hold=0.06 if gait in ("jog", "run") else 0.1))
        mids.append(0.5 * (along[0] + along[1]) - 0.01)
        lands.append(t_land)
    t_end = lands[-1] + _tail(rng)
    seg = standing(_frames(t_end), start, style)
    apply_steps(seg, steps)
    t = times(seg.n)
    seg.pelvis[:, 2] = pchip(t, [0.0, t_lift[0]] + lands + [t_end], [0.0, 0.0] + mids + [mids[-1]])
    env = envelope(t, t_lift[0] - 0.05, t_lift[0] + 0.5 / cadence, lands[-1] - 0.3 / cadence, t_end)
    # lateral sway towards the stance foot
    sway = np.zeros(seg.n)
    for st in steps:
        s = np.clip((t - st.t_lift + 0.1 / cadence) / (st.t_land - st.t_lift + 0.1 / cadence), 0.0, 1.0)
        sway -= SIDE_SIGN[st.side] * np.sin(np.pi * s) ** 2
    seg.pelvis[:, 0] = g["sway"] * sway * env
    # height: lower, and for running a dip at mid-stance
    lower = p.get("depth", _u(rng, *g["lower"]))
    dip = np.zeros(seg.n)
    if g["bob"] > 0:
        for st in steps:
            s = (t - st.t_land) / stance
            dip += np.where((s > 0) & (s < 1), np.sin(np.pi * np.clip(s, 0, 1)), 0.0)
    seg.pelvis[:, 1] = style.h_stand - (lower + g["bob"] * dip) * env
    # legs relative to the pelvis, along the body's forward axis: pelvis twist and the arm swing
    ank = np.stack([seg.toe[:, s] - FOOT[s] * rig.foot_direction(seg.foot_yaw[:, s], seg.foot_pitch[:, s])
                    for s in (LEFT, RIGHT)], axis=1)
    rel = ank[:, :, 2] - seg.pelvis[:, None, 2]
    norm = max(0.5 * length, 0.15)
    seg.yaw = -D(g["twist"]) * np.clip((rel[:, 0] - rel[:, 1]) / (2 * norm), -1, 1) * env
    lean = D(_u(rng, *g["lean"])) * (0.3 if back else 1.0) * env
    seg.pitch = 0.5 * lean
    compose_joint(seg, rig.SPINE1, rig.qaxis(X, 0.3 * lean))
    compose_joint(seg, rig.SPINE2, rig.qmul(rig.qaxis(X, 0.2 * lean), rig.qaxis(Y, -0.8 * seg.yaw)))
    if gait == "crouch":
        compose_joint(seg, rig.NECK, rig.qaxis(X, -0.3 * lean))
        compose_joint(seg, rig.HEAD, rig.qaxis(X, -0.3 * lean))
    amp = D(_u(rng, *g["arm"]))
    elbow = style.elbow + (D(_u(rng, *g["elbow"])) - style.elbow) * env
    for side in (LEFT, RIGHT):
        theta = (amp * np.clip(rel[:, _other(side)] / norm, -1, 1) + D(g["bias"])) * env
        u, f = swing_arm_dirs(theta, elbow, side, style)
        set_arm(seg, side, u, f)
    return seg


def _sample_side_step(rng, style) -> dict:
    return {"direction": "left" if rng.random() < 0.5 else "right", "steps": int(rng.integers(1, 5)),
                "step_width": round(_u(rng, 0.25, 0.42), 3), "period": round(_u(rng, 0.6, 0.9), 3)}


def _build_side_step(p: dict, start: Start, style: Style, rng) -> Segment:
    d = 1.0 if p["direction"] == "left" else -1.0
    lead = LEFT if d > 0 else RIGHT
    trail = _other(lead)
    n, width, period = p["steps"], p["step_width"], p["period"] / style.speed
    swing = _u(rng, 0.28, 0.36)
    t0 = _lead(rng)
    steps, knots_t, knots_x = [], [0.0, t0], [0.0, 0.0]
    for i in range(n):
        for side, dt in ((lead, 0.0), (trail, 0.5 * period)):
            x = d * (i + 1) * width + SIDE_SIGN[side] * style.half_width
            yaw = SIDE_SIGN[side] * style.toe_out
            tl = t0 + i * period + dt
            steps.append(Step(side, tl, tl + swing, toe_of((x, 0.01), yaw, side), yaw, lift=_u(rng, 0.04, 0.07)))
            knots_t.append(tl + swing)
            knots_x.append(d * (i + 1) * width - (0.5 * d * width if side == lead else 0.0))
    t_end = knots_t[-1] + _tail(rng)
    seg = standing(_frames(t_end), start, style)
    apply_steps(seg, steps)
    t = times(seg.n)
    seg.pelvis[:, 0] = pchip(t, knots_t + [t_end], knots_x + [knots_x[-1]])
    env = envelope(t, t0, t0 + 0.3, knots_t[-1] - 0.1, t_end)
    seg.pelvis[:, 1] -= 0.015 * env
    for side in (LEFT, RIGHT):
        u, f = swing_arm_dirs(np.zeros(seg.n), style.elbow + D(10) * env, side, style)
        u = rig.rotate(rig.Z, SIDE_SIGN[side] * D(6) * env, u)
        set_arm(seg, side, u, f)
    return seg


# --- turning in place -------------------------------------------------------------------------------------------------
def _sample_turn(rng, style) -> dict:
    return {"direction": "left" if rng.random() < 0.5 else "right", "angle": int(rng.choice([45, 90, 90, 135, 180, 180])),
            "tempo": round(_u(rng, 100, 190), 1), "swing": round(_u(rng, 0.25, 0.35), 3)}


def _sample_spin(rng, style) -> dict:
    return {"direction": "left" if rng.random() < 0.5 else "right", "angle": 360, "tempo": round(_u(rng, 220, 330), 1),
            "swing": round(_u(rng, 0.22, 0.28), 3)}


def _derive_turn(p: dict, style) -> dict:
    """Steps and step interval of a turn on the spot: one foot at a time, each swing ending before the other
    foot lifts, at the requested ``tempo`` (deg/s) or slower where the swings need it; ``rate`` is what
    results."""
    steps = {45: 2, 90: 3, 135: 4, 180: 4, 360: 6}[p["angle"]]
    step_time = max(p["angle"] / (p["tempo"] * style.speed) / steps, p["swing"] / 0.85)
    return {**p, "steps": steps, "step_time": round(step_time, 3), "rate": round(p["angle"] / (steps * step_time), 1)}


def _build_turn(p: dict, start: Start, style: Style, rng, spin: bool = False) -> Segment:
    d = 1.0 if p["direction"] == "left" else -1.0
    theta = D(p["angle"])
    m, swing, dt = p["steps"], p["swing"], p["step_time"]
    t0 = _lead(rng)
    first = LEFT if d > 0 else RIGHT
    steps = []
    for k in range(m):
        side = first if k % 2 == 0 else _other(first)
        psi = d * theta * min(1.0, (k + 1) / (m - 1))
        toe, fyaw = neutral_feet(np.zeros(2), psi, style)
        tl = t0 + k * dt
        steps.append(Step(side, tl, tl + swing, toe[side], float(fyaw[side]), lift=_u(rng, 0.04, 0.07)))
    t_turn_end = steps[-1].t_land
    t_end = t_turn_end + _tail(rng)
    seg = standing(_frames(t_end), start, style)
    apply_steps(seg, steps)
    t = times(seg.n)
    seg.yaw = d * theta * smoothstep((t - t0) / (t_turn_end - t0 - 0.05))
    env = envelope(t, t0, t0 + 0.2, t_turn_end - 0.1, t_end)
    seg.pelvis[:, 1] -= 0.015 * env
    ahead = np.interp(t + 0.25, t, seg.yaw) - seg.yaw
    compose_joint(seg, rig.NECK, rig.qaxis(Y, 0.5 * np.clip(ahead, -D(30), D(30))))
    compose_joint(seg, rig.HEAD, rig.qaxis(Y, 0.3 * np.clip(ahead, -D(30), D(30))))
    if spin:
        abd = D(_u(rng, 20, 40)) * env
        for side in (LEFT, RIGHT):
            u, f = swing_arm_dirs(np.zeros(seg.n), style.elbow + D(20) * env, side, style)
            set_arm(seg, side, rig.rotate(rig.Z, SIDE_SIGN[side] * abd, u), rig.rotate(rig.Z, SIDE_SIGN[side] * abd, f))
    return seg


# --- jumps --------------------------------------------------------------------------------------------------------------
def _sample_jump(rng, style) -> dict:
    return {"count": int(rng.choice([1, 1, 2, 3])), "height": round(_u(rng, 0.08, 0.3), 3)}


def _sample_jump_forward(rng, style) -> dict:
    return {"count": 1, "height": round(_u(rng, 0.12, 0.3), 3), "distance": round(_u(rng, 0.4, 1.1), 3)}


def _takeoff_height(pelvis_xz, pitch, toe, fyaw, fpitch) -> float:
    q = rig.body_quat(np.zeros(1), np.full(1, pitch))
    b = [rig.pelvis_height_bound(np.asarray(pelvis_xz, float)[None], q,
                                 rig.leg_targets(toe[None, s], np.full(1, fyaw[s]), np.full(1, fpitch), s)[0], s)[0]
         for s in (LEFT, RIGHT)]
    return float(min(b)) - 0.003


def _build_jump(p: dict, start: Start, style: Style, rng) -> Segment:
    dist = float(p.get("distance", 0.0))
    n, height = p["count"], p["height"]
    hs = style.h_stand
    t0 = _lead(rng)
    tc, dc = _u(rng, 0.3, 0.45) / style.speed, _u(rng, 0.08, 0.16) + 0.1 * height
    heel_to, heel_ld = D(_u(rng, 35, 45)), D(_u(rng, 15, 25))
    lean_c = D(_u(rng, 12, 22) + 12 * dist)
    a = (0.1 + 0.15 * dist) if dist > 0 else 0.0  # pelvis ahead of the feet at take-off, behind at landing
    zc = 0.04 * dist
    fyaw = start.foot_yaw
    # knots shared by every curve: (time, pelvis y, y slope, pelvis z, z slope, arm swing, pelvis pitch)
    kt, ky, sy, kz, sz = [0.0, t0, t0 + tc], [hs, hs, hs - dc], [0.0, 0.0, 0.0], [0.0, 0.0, zc], [0.0, 0.0, 0.0]
    arm_t, arm = [0.0, t0, t0 + 0.7 * tc], [0.0, 0.0, -D(45)]  # arms swing back while crouching
    pitch = [0.0, 0.0, lean_c]
    flights = []
    t_cur, z_cur, y_cur = t0 + tc, zc, hs - dc
    for i in range(n):
        toe_to = start.toe + np.array([0.0, 0.0, dist * i])
        toe_ld = start.toe + np.array([0.0, 0.0, dist * (i + 1)])
        z_to, z_ld = z_cur + a, dist * (i + 1) - a
        h_to = _takeoff_height((0.0, z_to), D(5), toe_to, fyaw, FOOT_PITCH + heel_to)
        h_ld = _takeoff_height((0.0, z_ld), D(8), toe_ld, fyaw, FOOT_PITCH + heel_ld)
        apex = max(h_to, h_ld) + height
        v_up = math.sqrt(2 * GRAVITY * (apex - h_to))
        t_dn = math.sqrt(2 * (apex - h_ld) / GRAVITY)
        tf = v_up / GRAVITY + t_dn
        vx = (z_ld - z_to) / tf
        tp = min(_u(rng, 0.14, 0.2), 0.9 * 3 * (h_to - y_cur) / v_up)
        t_to = t_cur + tp
        t_ld = t_to + tf
        da = _u(rng, 0.06, 0.12) + 0.1 * height
        ta = min(_u(rng, 0.2, 0.3), 0.9 * 3 * (h_ld - (hs - da)) / (GRAVITY * t_dn))
        z_abs = dist * (i + 1) - (0.02 if dist > 0 else 0.0)
        last = i == n - 1
        kt += [t_to, t_ld, t_ld + ta]
        ky += [h_to, h_ld, hs - da]
        sy += [v_up, -GRAVITY * t_dn, 0.0]
        kz += [z_to, z_ld, z_abs]
        sz += [vx, vx, 0.0]
        # ... and forward through the push-off, highest at the top of the flight
        # (repeated hops use smaller arm swings)
        k = 1.0 if i == 0 else 0.5
        arm_t += [t_to, 0.5 * (t_to + t_ld), t_ld + ta]
        arm += [k * D(40), k * D(100 + 120 * height), D(10) if last else -D(15)]
        pitch += [D(5), D(8), D(18)]
        flights.append((t_to, t_ld, tp, h_to, h_ld, v_up, z_to, z_ld, toe_to, toe_ld))
        t_cur, z_cur, y_cur = t_ld + ta, z_abs, hs - da
    t_rec = t_cur + _u(rng, 0.3, 0.45)
    t_end = t_rec + _tail(rng)
    kt += [t_rec, t_end]
    ky += [hs, hs]
    sy += [0.0, 0.0]
    kz += [dist * n, dist * n]
    sz += [0.0, 0.0]
    arm_t += [t_rec, t_end]
    arm += [0.0, 0.0]
    pitch += [0.0, 0.0]
    seg = standing(_frames(t_end), start, style)
    t = times(seg.n)
    y, z = hermite(t, kt, ky, sy), hermite(t, kt, kz, sz)
    # feet: planted, a push-off onto the toes, the flight, a toe-first landing that rolls onto the foot
    for t_to, t_ld, tp, h_to, h_ld, v_up, z_to, z_ld, toe_to, toe_ld in flights:
        m = (t >= t_to - tp) & (t < t_to)
        seg.foot_pitch[m] = FOOT_PITCH + heel_to * smoothstep((t[m] - (t_to - tp)) / tp)[:, None]
        m = (t >= t_to) & (t < t_ld)
        tau = t[m] - t_to
        s = tau / (t_ld - t_to)
        y[m] = h_to + v_up * tau - 0.5 * GRAVITY * tau ** 2
        z[m] = z_to + (z_ld - z_to) * s
        toe = toe_to + (toe_ld - toe_to) * s[:, None, None]
        chord = h_to + (h_ld - h_to) * s
        toe[..., 1] = (np.maximum(y[m] - chord, 0.0) + 0.1 * height * np.sin(np.pi * s) ** 2)[:, None]
        seg.toe[m] = toe
        seg.foot_pitch[m] = (FOOT_PITCH + heel_to + (heel_ld - heel_to) * smoothstep(s))[:, None]
        after = t >= t_ld
        seg.toe[after] = toe_ld
        seg.foot_pitch[after] = FOOT_PITCH + heel_ld * (1 - smoothstep((t[after] - t_ld) / 0.12))[:, None]
    seg.pelvis[:, 1] = y
    seg.pelvis[:, 2] = z
    seg.pitch = pchip(t, kt, pitch)
    compose_joint(seg, rig.SPINE2, rig.qaxis(X, 0.4 * seg.pitch))
    compose_joint(seg, rig.NECK, rig.qaxis(X, -0.5 * seg.pitch))
    theta = pchip(t, arm_t, arm)
    elbow = style.elbow + D(15) * ramp(t, t0, t0 + tc) * (1 - ramp(t, t_cur, t_rec))
    for side in (LEFT, RIGHT):
        u, f = swing_arm_dirs(theta, elbow, side, style)
        set_arm(seg, side, u, f)
    return seg


# --- squat, kneel, bow, stand -------------------------------------------------------------------------------------------
def _sample_squat(rng, style) -> dict:
    depth = _u(rng, 0.35, 1.0)
    return {"count": int(rng.choice([1, 1, 2, 3])), "depth": round(depth, 3),
            "arms": "forward" if rng.random() < 0.6 else "down"}


def _build_squat(p: dict, start: Start, style: Style, rng) -> Segment:
    n, q = p["count"], p["depth"]
    period = _u(rng, 1.3, 2.0) * (0.75 + 0.25 * q) / style.speed
    t0 = _lead(rng)
    t_end = t0 + n * period + _tail(rng)
    seg = standing(_frames(t_end), start, style)
    t = times(seg.n)
    e = np.zeros(seg.n)
    for i in range(n):
        a = t0 + i * period
        e += envelope(t, a, a + 0.42 * period, a + 0.55 * period, a + period)
    seg.pelvis[:, 1] -= 0.44 * q * e
    seg.pelvis[:, 2] -= 0.13 * q * e
    seg.pitch = D(32) * q * e
    compose_joint(seg, rig.SPINE1, rig.qaxis(X, D(10) * q * e))
    compose_joint(seg, rig.SPINE2, rig.qaxis(X, D(5) * q * e))
    compose_joint(seg, rig.NECK, rig.qaxis(X, -D(14) * q * e))
    arm = D(_u(rng, 70, 90)) if p["arms"] == "forward" else D(_u(rng, 15, 30))
    for side in (LEFT, RIGHT):
        u, f = swing_arm_dirs(arm * np.sqrt(e), style.elbow * (1 - e), side, style)
        set_arm(seg, side, u, f)
    return seg


def _sample_kneel(rng, style) -> dict:
    return {"knee": "left" if rng.random() < 0.5 else "right", "stand_up": bool(rng.random() < 0.6),
                "hold": round(_u(rng, 0.6, 1.5), 2)}


def _build_kneel(p: dict, start: Start, style: Style, rng) -> Segment:
    s = _side_of(p["knee"])
    hs = style.h_stand
    z_p = -_u(rng, 0.28, 0.36)
    pitch_k = D(4)
    q_k = rig.body_quat(np.zeros(1), np.full(1, pitch_k))
    off = rig.qrot(q_k, rig.HIP_OFFSET[s][None])[0]
    knee = np.array([off[0], 0.06, z_p + off[2] - 0.05])
    hip_y = 0.06 + math.sqrt(THIGH[s] ** 2 - 0.05 ** 2)
    y_k = hip_y - off[1]
    ankle = knee + SHIN[s] * np.array([0.0, math.sin(D(10)), -math.cos(D(10))])
    p_k = math.asin(min(ankle[1] / FOOT[s], 0.99))
    fyaw = SIDE_SIGN[s] * style.toe_out * 0.5
    toe_k = ankle + FOOT[s] * rig.foot_direction(fyaw, p_k)
    toe_k[1] = 0.0
    p_land = 0.55 * p_k
    t0 = _lead(rng)
    t_sw = _u(rng, 0.5, 0.6)
    t_low = _u(rng, 0.9, 1.2) / style.speed
    t_down = t0 + 0.15 + t_low
    t_hold = t_down + p["hold"]
    steps = [Step(s, t0, t0 + t_sw, toe_k, fyaw, lift=0.06)]
    if p["stand_up"]:
        t_rise = _u(rng, 1.0, 1.3) / style.speed
        t_step = t_hold + 0.5 * t_rise
        ntoe, nyaw = neutral_feet(np.zeros(2), 0.0, style)
        steps.append(Step(s, t_step, t_step + 0.55, ntoe[s], float(nyaw[s]), lift=0.07))
        t_up = t_hold + t_rise
        t_end = max(t_up, t_step + 0.55) + _tail(rng)
    else:
        t_end = t_hold
    seg = standing(_frames(t_end), start, style)
    apply_steps(seg, steps)
    t = times(seg.n)
    # the rear foot lands on its toes, then rolls further onto them as the knee goes down
    landed = (t >= t0 + t_sw)
    roll = ramp(t, t0 + t_sw, t_down)
    if p["stand_up"]:
        roll = roll * (1 - ramp(t, t_hold, t_step))
        landed &= t < t_step
    seg.foot_pitch[landed, s] = p_land + (p_k - p_land) * roll[landed]
    swing = (t >= t0) & (t < t0 + t_sw)
    seg.foot_pitch[swing, s] = FOOT_PITCH + (p_land - FOOT_PITCH) * smoothstep((t[swing] - t0) / t_sw)
    down = ramp(t, t0 + 0.15, t_down)
    if p["stand_up"]:
        down = down * (1 - ramp(t, t_hold, t_up))
    lean = D(10) * np.sin(np.pi * down) + pitch_k * down
    seg.pelvis[:, 1] = hs + (y_k - hs) * down
    seg.pelvis[:, 2] = z_p * down
    seg.pitch = lean
    for side in (LEFT, RIGHT):
        u, f = swing_arm_dirs(D(8) * down, style.elbow + D(10) * down, side, style)
        set_arm(seg, side, u, f)
    return seg


def _sample_bow(rng, style) -> dict:
    depth = _u(rng, 25, 80)
    return {"depth": round(depth, 1), "hold": round(_u(rng, 0.3, 1.0), 2)}


def _arms_hanging(seg: Segment, chest_pitch, style: Style, weight=None) -> None:
    up, fore = rest_arms(style)
    for side in (LEFT, RIGHT):
        u = rig.rotate(X, -chest_pitch, np.broadcast_to(up[side], (seg.n, 3)))
        f = rig.rotate(X, -chest_pitch, np.broadcast_to(fore[side], (seg.n, 3)))
        set_arm(seg, side, u, f, weight)


def _build_bow(p: dict, start: Start, style: Style, rng) -> Segment:
    b = D(p["depth"])
    seg, _, e, _ = _phased(start, style, rng, _u(rng, 0.6, 1.0) / style.speed, p["hold"],
                           _u(rng, 0.7, 1.1) / style.speed)
    seg.pitch = 0.55 * b * e
    seg.pelvis[:, 2] -= 0.1 * (b / D(80)) * e
    seg.pelvis[:, 1] -= 0.02 * (b / D(80)) * e
    compose_joint(seg, rig.SPINE1, rig.qaxis(X, 0.18 * b * e))
    compose_joint(seg, rig.SPINE2, rig.qaxis(X, 0.15 * b * e))
    compose_joint(seg, rig.SPINE3, rig.qaxis(X, 0.12 * b * e))
    compose_joint(seg, rig.HEAD, rig.qaxis(X, 0.1 * b * e))
    _arms_hanging(seg, 0.85 * b * e, style)
    return seg


def _sample_stand(rng, style) -> dict:
    return {"duration": round(_u(rng, 0.8, 2.5), 2)}


def _build_stand(p: dict, start: Start, style: Style, rng) -> Segment:
    n = _frames(p["duration"])
    seg = standing(n, start, style)
    t = times(n)
    seg.pelvis[:, 0] += _u(rng, -0.02, 0.02) * envelope(t, 0.0, 0.5 * t[-1], 0.5 * t[-1], t[-1])
    return seg


# --- arms ----------------------------------------------------------------------------------------------------------------------
def _sample_wave(rng, style) -> dict:
    hand = str(rng.choice(["left", "right", "right", "both"]))
    return {"hand": hand, "high": bool(rng.random() < 0.5), "count": int(rng.integers(2, 6)),
                "rate": round(_u(rng, 1.4, 2.4), 2)}


def _hands(name: str) -> list[int]:
    return [LEFT, RIGHT] if name == "both" else [_side_of(name)]


def _build_wave(p: dict, start: Start, style: Style, rng) -> Segment:
    elev = D(_u(rng, 115, 150) if p["high"] else _u(rng, 70, 100))
    azim = D(_u(rng, 55, 85))
    rate = p["rate"] * style.speed
    amp, beta0 = D(_u(rng, 18, 32)), D(_u(rng, 5, 20))
    seg, t, env, (t1, t2) = _phased(start, style, rng, _u(rng, 0.45, 0.6), p["count"] / rate, _u(rng, 0.45, 0.6))
    beta = beta0 + amp * np.sin(2 * np.pi * rate * (t - t1)) * ramp(t, t1 - 0.25, t1 + 0.05) * (1 - ramp(t, t2, t2 + 0.2))
    for side in _hands(p["hand"]):
        u = np.broadcast_to(spherical(elev, azim, side), (seg.n, 3))
        f = np.stack([SIDE_SIGN[side] * np.sin(beta), np.cos(beta), np.full(seg.n, 0.25)], axis=-1)
        set_arm(seg, side, u, f / np.linalg.norm(f, axis=-1, keepdims=True), env)
    return seg


def _sample_raise_arms(rng, style) -> dict:
    return {"arms": str(rng.choice(["both", "both", "left", "right"])), "mode": str(rng.choice(["up", "side", "front"])),
                "hold": round(_u(rng, 0.5, 1.5), 2), "lower": bool(rng.random() < 0.8)}


def _build_raise_arms(p: dict, start: Start, style: Style, rng) -> Segment:
    elev, azim = {"up": ((155, 168), (20, 50)), "side": ((82, 100), (80, 95)), "front": ((80, 100), (0, 15))}[p["mode"]]
    elev, azim = D(_u(rng, *elev)), D(_u(rng, *azim))
    seg, _, env, _ = _phased(start, style, rng, _u(rng, 0.5, 0.8) / style.speed, p["hold"],
                             _u(rng, 0.5, 0.8) / style.speed if p["lower"] else None)
    for side in _hands(p["arms"]):
        u = np.broadcast_to(spherical(elev, azim, side), (seg.n, 3))
        f = np.broadcast_to(spherical(elev + D(8) * (elev < D(150)), azim, side), (seg.n, 3))
        set_arm(seg, side, u, f, env)
    return seg


def _sample_clap(rng, style) -> dict:
    return {"count": int(rng.integers(2, 7)), "rate": round(_u(rng, 1.8, 3.0), 2)}


def _build_clap(p: dict, start: Start, style: Style, rng) -> Segment:
    rate = p["rate"] * style.speed
    centre = np.array([0.0, _u(rng, -0.22, -0.1), _u(rng, 0.28, 0.38)])
    s_max, s_min = _u(rng, 0.22, 0.36), 0.035
    seg, t, env, (t1, t2) = _phased(start, style, rng, _u(rng, 0.35, 0.5), p["count"] / rate, _u(rng, 0.35, 0.5))
    inside = (t >= t1) & (t <= t2)
    sep = np.where(inside, s_min + (s_max - s_min) * 0.5 * (1 + np.cos(2 * np.pi * rate * (t - t1))), s_max)
    for side in (LEFT, RIGHT):
        sgn = SIDE_SIGN[side]
        target = centre + np.stack([sgn * sep / 2, np.zeros(seg.n), np.zeros(seg.n)], axis=-1)
        pole = np.broadcast_to([sgn * 0.8, -0.6, -0.3], (seg.n, 3))
        a_up, a_fore = rig.arm_ik_locals(target, side, pole)
        blend_joint(seg, rig.ELBOW[side], a_up, env)
        blend_joint(seg, rig.WRIST[side], a_fore, env)
    return seg


# --- legs ------------------------------------------------------------------------------------------------------------------------
def _sample_kick(rng, style) -> dict:
    elev = _u(rng, 45, 100)
    return {"leg": "left" if rng.random() < 0.5 else "right", "count": int(rng.choice([1, 1, 1, 2])),
            "height": round(elev, 1)}


def _build_kick(p: dict, start: Start, style: Style, rng) -> Segment:
    s = _side_of(p["leg"])
    elev = D(p["height"])
    shift = -SIDE_SIGN[s] * _u(rng, 0.03, 0.05)
    t0 = _lead(rng)
    t_kick = t0 + 0.3
    hip = np.array([shift, style.h_stand, 0.0]) + rig.HIP_OFFSET[s]
    ankle0 = start.toe[s] - FOOT[s] * rig.foot_direction(start.foot_yaw[s], FOOT_PITCH)
    chamber = hip + np.array([0.0, -0.48, 0.22])
    ext = hip + 0.97 * rig.LEG[s] * np.array([0.0, -math.cos(elev), math.sin(elev)])
    kt, kv, kp = [0.0, t_kick], [ankle0, ankle0], [FOOT_PITCH, FOOT_PITCH]
    tc = t_kick
    for i in range(p["count"]):
        tc_ch = tc + (_u(rng, 0.22, 0.3) if i == 0 else 0.0)
        t_ext = tc_ch + _u(rng, 0.14, 0.2)
        t_hold = t_ext + _u(rng, 0.05, 0.1)
        t_ret = t_hold + _u(rng, 0.16, 0.22)
        if i == 0:
            kt.append(tc_ch)
            kv.append(chamber)
            kp.append(D(45))
        kt += [t_ext, t_hold, t_ret]
        kv += [ext, ext, chamber]
        kp += [max(D(5), D(100) - elev), max(D(5), D(100) - elev), D(45)]
        tc = t_ret
    t_down = tc + _u(rng, 0.28, 0.35)
    kt.append(t_down)
    kv.append(ankle0)
    kp.append(FOOT_PITCH)
    t_back = t_down + 0.3
    t_end = t_back + _tail(rng)
    seg = standing(_frames(t_end), start, style)
    t = times(seg.n)
    ank = pchip(t, kt, np.stack(kv))
    pitch = pchip(t, kt, kp)
    moving = (t > t_kick) & (t < t_down)
    toe = ank + FOOT[s] * rig.foot_direction(np.full(seg.n, start.foot_yaw[s]), pitch)
    seg.toe[moving, s] = toe[moving]
    seg.toe[moving, s, 1] = np.maximum(seg.toe[moving, s, 1], 1e-3)
    seg.foot_pitch[moving, s] = pitch[moving]
    env = envelope(t, t0, t_kick, t_down, t_back)
    seg.pelvis[:, 0] += shift * env
    kick_env = envelope(t, t_kick, kt[2], t_down - 0.2, t_down)
    seg.pitch = -D(10) * max(0.0, (elev - D(45)) / D(55)) * kick_env
    abd = D(_u(rng, 20, 40)) * kick_env
    for side in (LEFT, RIGHT):
        u, f = swing_arm_dirs(D(10) * kick_env * (1 if side == s else -1), style.elbow + D(15) * kick_env, side, style)
        set_arm(seg, side, rig.rotate(rig.Z, SIDE_SIGN[side] * abd, u), rig.rotate(rig.Z, SIDE_SIGN[side] * abd, f))
    return seg


# --- registry ----------------------------------------------------------------------------------------------------------------------
def _flag(name: str, key: str, threshold: float):
    return lambda p, style: {**p, name: bool(p[key] > threshold)}


@dataclass(frozen=True)
class Primitive:
    kind: str
    sample_base: Callable  # (rng, style) -> the free parameters
    build: Callable  # (params, start, style, rng) -> Segment
    weight: float  # how often it is drawn
    family: str  # locomotion | turn | jump | pose | arms | legs
    derive: Callable = lambda p, style: p  # (params, style) -> params plus those that follow from them

    def sample(self, rng, style) -> dict:
        return self.derive(self.sample_base(rng, style), style)


def _gait_primitive(kind: str, gait: str, weight: float, direction: str | None = None) -> Primitive:
    return Primitive(kind, lambda rng, style: _sample_gait(gait, rng, direction),
                     lambda p, start, style, rng: _build_gait(gait, p, start, style, rng), weight, "locomotion",
                     lambda p, style: _derive_gait(gait, p, style))


PRIMITIVES: dict[str, Primitive] = {p.kind: p for p in [
    _gait_primitive("walk", "walk", 3.0),
    _gait_primitive("jog", "jog", 1.5),
    _gait_primitive("run", "run", 1.5),
    _gait_primitive("crouch_walk", "crouch", 0.8, "forward"),
    Primitive("side_step", _sample_side_step, _build_side_step, 1.0, "locomotion"),
    Primitive("turn", _sample_turn, _build_turn, 2.0, "turn", _derive_turn),
    Primitive("spin", _sample_spin, lambda p, st, sy, rng: _build_turn(p, st, sy, rng, spin=True), 0.7, "turn",
              _derive_turn),
    Primitive("jump", _sample_jump, _build_jump, 1.0, "jump"),
    Primitive("jump_forward", _sample_jump_forward, _build_jump, 0.8, "jump"),
    Primitive("squat", _sample_squat, _build_squat, 1.0, "pose", _flag("deep", "depth", 0.75)),
    Primitive("kneel", _sample_kneel, _build_kneel, 0.7, "pose"),
    Primitive("bow", _sample_bow, _build_bow, 0.8, "pose", _flag("deep", "depth", 55.0)),
    Primitive("stand", _sample_stand, _build_stand, 0.4, "pose"),
    Primitive("wave", _sample_wave, _build_wave, 1.2, "arms"),
    Primitive("raise_arms", _sample_raise_arms, _build_raise_arms, 1.0, "arms"),
    Primitive("clap", _sample_clap, _build_clap, 0.9, "arms"),
    Primitive("kick", _sample_kick, _build_kick, 1.0, "legs", _flag("high", "height", 80.0)),
]}
