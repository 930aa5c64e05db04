"""Motion segments: per-frame pose descriptions in a segment's own frame, the footstep engine, curves,
composition with blended transitions, the planted-leg reach constraint and the final solve.

A :class:`Segment` holds, for each of its frames: the pelvis position and rotation (yaw, forward pitch,
roll), the two foot targets (toe joint position, foot yaw, foot pitch) and the local rotations of the
upper body (spine, neck, head, arms; see :mod:`.rig`). A primitive builds its segment in its own frame:
the pelvis starts at x = z = 0 facing +Z, the feet where the previous primitive left them. Composition
carries the root position and heading across (each segment is rotated and moved to where the previous one
ended) and cross-fades consecutive segments over a short overlap: positions and angles linearly, the
upper-body rotations by slerp. Because a segment starts with both feet exactly where the previous one
left them, a planted foot is planted at the same place in both, and the blend cannot make it slide.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator
from scipy.ndimage import gaussian_filter1d, minimum_filter1d

from . import rig
from .rig import FOOT_PITCH, FOOT_REACH, FPS, IDENTITY_Q, LEFT, RIGHT, SIDE_SIGN, X, Y, Z

GRAVITY = 9.81
PLANTED_TOE = 1e-4  # a toe target this close to the floor is a planted foot for the reach constraint


# --- style: per-clip body habits ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Style:
    half_width: float  # lateral distance of each ankle from the pelvis when standing (m)
    toe_out: float  # feet turned out (rad)
    leg_ext: float  # standing leg extension (share of full length)
    arm_hang: float  # arms' abduction at rest (rad)
    elbow: float  # elbow flexion at rest (rad)
    speed: float  # tempo factor
    noise: float  # idle-sway amplitude factor
    head_pitch: float  # rad, positive looks down
    h_stand: float = 0.0  # standing pelvis height (derived)


def sample_style(rng: np.random.Generator) -> Style:
    s = Style(half_width=rng.uniform(0.085, 0.12), toe_out=np.deg2rad(rng.uniform(3, 12)),
              leg_ext=rng.uniform(0.965, 0.99), arm_hang=np.deg2rad(rng.uniform(3, 10)),
              elbow=np.deg2rad(rng.uniform(8, 22)), speed=rng.uniform(0.9, 1.1), noise=rng.uniform(0.5, 1.5),
              head_pitch=np.deg2rad(rng.uniform(-4, 8)))
    toe, fyaw = neutral_feet(np.zeros(2), 0.0, s)
    bounds = [rig.pelvis_height_bound(np.zeros((1, 2)), rig.body_quat(np.zeros(1)),
                                      rig.leg_targets(toe[None, side], fyaw[None, side], np.full(1, FOOT_PITCH), side)[0],
                                      side, reach=s.leg_ext)[0] for side in (LEFT, RIGHT)]
    return replace(s, h_stand=float(min(bounds)))


def neutral_feet(pelvis_xz, yaw: float, style: Style):
    """Toe positions (2,3) and foot yaws (2,) of a relaxed stance under a pelvis at ``pelvis_xz`` facing
    ``yaw``: ankles beside the hips, toes turned out."""
    toe = np.zeros((2, 3))
    fyaw = np.zeros(2)
    fwd, left = rig.heading(yaw), rig.left_of(yaw)
    for side in (LEFT, RIGHT):
        sgn = SIDE_SIGN[side]
        fyaw[side] = yaw + sgn * style.toe_out
        ankle = np.array([pelvis_xz[0], 0.0, pelvis_xz[1]]) + sgn * style.half_width * left + 0.01 * fwd
        toe[side] = ankle + FOOT_REACH[side] * rig.heading(fyaw[side])
    return toe, fyaw


# --- curves ------------------------------------------------------------------------------------------------------------
def times(n: int) -> np.ndarray:
    return np.arange(n) / FPS


def smoothstep(x) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def ramp(t, t0: float, t1: float) -> np.ndarray:
    """0 before t0, smoothly to 1 at t1."""
    return smoothstep((np.asarray(t) - t0) / max(t1 - t0, 1e-6))


def envelope(t, t0: float, t1: float, t2: float, t3: float) -> np.ndarray:
    """0 -> 1 over [t0, t1], 1 until t2, -> 0 over [t2, t3]."""
    return ramp(t, t0, t1) * (1.0 - ramp(t, t2, t3))


def pchip(t, knots_t, knots_v) -> np.ndarray:
    """Monotone piecewise-cubic curve through the knots (values (K,) or (K,D)), constant outside them."""
    kt = np.asarray(knots_t, dtype=np.float64)
    kv = np.asarray(knots_v, dtype=np.float64)
    tt = np.clip(t, kt[0], kt[-1])
    return PchipInterpolator(kt, kv, axis=0)(tt)


def hermite(t, knots_t, knots_v, knots_slope) -> np.ndarray:
    kt = np.asarray(knots_t, dtype=np.float64)
    tt = np.clip(t, kt[0], kt[-1])
    return CubicHermiteSpline(kt, np.asarray(knots_v, np.float64), np.asarray(knots_slope, np.float64))(tt)


def smooth_noise(rng: np.random.Generator, t, dims: int, amp: float, fmin=0.15, fmax=0.7, k: int = 3):
    """(len(t), dims) sum of ``k`` random low-frequency sinusoids per dimension, peak about ``amp``."""
    out = np.zeros((len(t), dims))
    for _ in range(k):
        f = rng.uniform(fmin, fmax, size=dims)
        ph = rng.uniform(0, 2 * np.pi, size=dims)
        a = rng.uniform(0.3, 1.0, size=dims) * amp / k
        out += a * np.sin(2 * np.pi * f * np.asarray(t)[:, None] + ph)
    return out


# --- segments ------------------------------------------------------------------------------------------------------------
@dataclass
class Start:
    """Where a segment begins, in its own frame (pelvis at x = z = 0 facing +Z)."""
    toe: np.ndarray  # (2,3)
    foot_yaw: np.ndarray  # (2,)


@dataclass
class Segment:
    pelvis: np.ndarray  # (n,3)
    yaw: np.ndarray  # (n,)
    pitch: np.ndarray
    roll: np.ndarray
    toe: np.ndarray  # (n,2,3)
    foot_yaw: np.ndarray  # (n,2)
    foot_pitch: np.ndarray  # (n,2)
    upper: np.ndarray  # (n,22,4)

    @property
    def n(self) -> int:
        return len(self.pelvis)

    def copy(self) -> Segment:
        return Segment(self.pelvis.copy(), self.yaw.copy(), self.pitch.copy(), self.roll.copy(), self.toe.copy(),
                       self.foot_yaw.copy(), self.foot_pitch.copy(), self.upper.copy())

    def frames(self, sl: slice) -> Segment:
        return Segment(self.pelvis[sl], self.yaw[sl], self.pitch[sl], self.roll[sl], self.toe[sl],
                       self.foot_yaw[sl], self.foot_pitch[sl], self.upper[sl])

    def extend(self, frames: int) -> Segment:
        """Hold the last pose for ``frames`` more frames."""
        idx = np.concatenate([np.arange(self.n), np.full(frames, self.n - 1)])
        return self.frames(idx)


def rest_arms(style: Style):
    """(upper_dir, fore_dir) (2,3) of relaxed hanging arms, chest frame."""
    up = np.zeros((2, 3))
    fore = np.zeros((2, 3))
    for side in (LEFT, RIGHT):
        sgn = SIDE_SIGN[side]
        up[side] = rig.rotate(Z, sgn * style.arm_hang, rig.REST[rig.ELBOW[side]])
        fore[side] = rig.rotate(X, -style.elbow, rig.rotate(Z, sgn * style.arm_hang * 0.6, -Y))
    return up, fore


def rest_upper(n: int, style: Style) -> np.ndarray:
    upper = np.broadcast_to(IDENTITY_Q, (n, rig.J, 4)).copy()
    up, fore = rest_arms(style)
    for side in (LEFT, RIGHT):
        a_up, a_fore = rig.arm_locals(up[side][None], fore[side][None], side)
        upper[:, rig.ELBOW[side]] = a_up[0]
        upper[:, rig.WRIST[side]] = a_fore[0]
    upper[:, rig.HEAD] = rig.qaxis(X, style.head_pitch)
    return upper


def standing(n: int, start: Start, style: Style) -> Segment:
    """A segment of ``n`` frames holding the start stance (pelvis at the standing height)."""
    return Segment(
        pelvis=np.tile([0.0, style.h_stand, 0.0], (n, 1)),
        yaw=np.zeros(n), pitch=np.zeros(n), roll=np.zeros(n),
        toe=np.broadcast_to(start.toe, (n, 2, 3)).copy(),
        foot_yaw=np.broadcast_to(start.foot_yaw, (n, 2)).copy(),
        foot_pitch=np.full((n, 2), FOOT_PITCH),
        upper=rest_upper(n, style),
    )


def set_arm(seg: Segment, side: int, upper_dir, fore_dir, weight=None) -> None:
    """Point one arm (directions (n,3) in the chest frame), blended with the current arm by ``weight``."""
    a_up, a_fore = rig.arm_locals(upper_dir, fore_dir, side)
    blend_joint(seg, rig.ELBOW[side], a_up, weight)
    blend_joint(seg, rig.WRIST[side], a_fore, weight)


def blend_joint(seg: Segment, j: int, q, weight=None) -> None:
    q = np.broadcast_to(q, (seg.n, 4))
    seg.upper[:, j] = q if weight is None else rig.slerp(seg.upper[:, j], q, weight)


def compose_joint(seg: Segment, j: int, q) -> None:
    """Apply an extra local rotation on top of the current one."""
    seg.upper[:, j] = rig.qmul(seg.upper[:, j], np.broadcast_to(q, (seg.n, 4)))


def spherical(elev, azim, side: int) -> np.ndarray:
    """Chest-frame direction at ``elev`` from straight down (0 = hanging, pi/2 = horizontal, pi = up) and
    ``azim`` from forward towards the arm's own side (0 = forward, pi/2 = sideways)."""
    elev, azim = np.broadcast_arrays(np.asarray(elev, np.float64), np.asarray(azim, np.float64))
    s = np.sin(elev)
    return np.stack([SIDE_SIGN[side] * s * np.sin(azim), -np.cos(elev), s * np.cos(azim)], axis=-1)


def swing_arm_dirs(theta, elbow, side: int, style: Style):
    """Sagittal arm swing: upper arm ``theta`` forward of hanging, forearm bent a further ``elbow``."""
    up, _fore = rest_arms(style)
    theta, elbow = np.broadcast_arrays(np.asarray(theta, np.float64), np.asarray(elbow, np.float64))
    u = rig.rotate(X, -theta, np.broadcast_to(up[side], theta.shape + (3,)))
    hang = rig.rotate(Z, SIDE_SIGN[side] * style.arm_hang * 0.6, -Y)
    f = rig.rotate(X, -(theta + elbow), np.broadcast_to(hang, theta.shape + (3,)))
    return u, f


# --- footsteps ------------------------------------------------------------------------------------------------------------
@dataclass
class Step:
    side: int
    t_lift: float
    t_land: float
    toe: np.ndarray  # (3,) target toe position (y = 0)
    yaw: float  # target foot yaw
    lift: float = 0.08  # peak toe height during the swing
    heel: float = 0.0  # extra foot pitch at lift-off: the heel rises, the foot pivots on the toe
    heel_time: float = 0.15
    hold: float = 0.1  # share of the swing at each end in which the foot only rises / only descends


def apply_steps(seg: Segment, steps: list[Step]) -> None:
    """Animate the feet of ``seg`` through footsteps. Between steps a foot stays exactly where it landed;
    before lifting it may pivot on its toe (heel rise); a swing eases the toe from one footprint to the next
    along an arc while the foot flattens again."""
    t = times(seg.n)
    for side in (LEFT, RIGHT):
        cur_toe = seg.toe[0, side].copy()
        cur_yaw = float(seg.foot_yaw[0, side])
        for st in sorted((s for s in steps if s.side == side), key=lambda s: s.t_lift):
            if st.heel > 0:
                t0 = st.t_lift - st.heel_time
                m = (t >= t0) & (t < st.t_lift)
                seg.foot_pitch[m, side] = FOOT_PITCH + st.heel * smoothstep((t[m] - t0) / st.heel_time)
            m = (t >= st.t_lift) & (t < st.t_land)
            s = (t[m] - st.t_lift) / (st.t_land - st.t_lift)
            e = smoothstep((s - st.hold) / (1.0 - 2.0 * st.hold))[:, None]  # lift first, travel, set down
            pos = cur_toe + (st.toe - cur_toe) * e
            pos[:, 1] += st.lift * np.sin(np.pi * s) ** 2
            seg.toe[m, side] = pos
            seg.foot_yaw[m, side] = cur_yaw + (st.yaw - cur_yaw) * e[:, 0]
            seg.foot_pitch[m, side] = FOOT_PITCH + st.heel * (1.0 - smoothstep(s / 0.6))
            m = t >= st.t_land
            seg.toe[m, side] = st.toe
            seg.foot_yaw[m, side] = st.yaw
            seg.foot_pitch[m, side] = FOOT_PITCH
            cur_toe, cur_yaw = np.asarray(st.toe, dtype=np.float64), float(st.yaw)


def toe_of(ankle_xz, yaw: float, side: int) -> np.ndarray:
    """Toe position of a flat foot whose ankle is above ``ankle_xz``."""
    return np.array([ankle_xz[0], 0.0, ankle_xz[1]]) + FOOT_REACH[side] * rig.heading(yaw)


def ankle_xz_of(toe, yaw: float, side: int) -> np.ndarray:
    a = np.asarray(toe) - FOOT_REACH[side] * rig.heading(yaw)
    return np.array([a[0], a[2]])


# --- composition ------------------------------------------------------------------------------------------------------------
def _rot_xz(v, yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    x, z = v[..., 0], v[..., 2]
    out = np.array(v, dtype=np.float64, copy=True)
    out[..., 0] = c * x + s * z
    out[..., 2] = -s * x + c * z
    return out


def to_world(seg: Segment, origin_xz, yaw0: float) -> Segment:
    """``seg`` rotated by ``yaw0`` about +Y and moved so that its frame origin lies at ``origin_xz``."""
    out = seg.copy()
    off = np.array([origin_xz[0], 0.0, origin_xz[1]])
    out.pelvis = _rot_xz(seg.pelvis, yaw0) + off
    out.toe = _rot_xz(seg.toe, yaw0) + off
    out.yaw = seg.yaw + yaw0
    out.foot_yaw = seg.foot_yaw + yaw0
    return out


def start_from_world(world: Segment) -> tuple[Start, np.ndarray, float]:
    """The :class:`Start` of the next segment (in its own frame), and that frame's origin and heading:
    where ``world`` ends."""
    origin = world.pelvis[-1, [0, 2]].copy()
    yaw0 = float(world.yaw[-1])
    off = np.array([origin[0], 0.0, origin[1]])
    toe = _rot_xz(world.toe[-1] - off, -yaw0)
    toe[:, 1] = 0.0
    return Start(toe=toe, foot_yaw=world.foot_yaw[-1] - yaw0), origin, yaw0


def crossfade(a: Segment, b: Segment, overlap: int) -> Segment:
    """``a`` then ``b`` (both in world coordinates), the last ``overlap`` frames of ``a`` blended into the
    first ``overlap`` of ``b``: pelvis position and angles linearly, upper-body rotations by slerp, each foot
    taken whole from ``a`` until ``b`` starts moving it (blending a planted foot with a lifting one would
    drag it over the floor)."""
    if overlap <= 0:
        parts = [a, b]
    else:
        w = smoothstep((np.arange(overlap) + 1.0) / (overlap + 1.0))
        ta, hb = a.frames(slice(a.n - overlap, a.n)), b.frames(slice(0, overlap))
        lin = lambda x, y: x + (y - x) * w.reshape((-1,) + (1,) * (x.ndim - 1))
        # a foot is not blended: it follows ``a`` until ``b`` starts to move it (``b`` starts where ``a`` ends)
        moved = (np.abs(hb.toe - hb.toe[:1]).max(axis=-1) > 0) | (hb.foot_pitch != hb.foot_pitch[:1]) \
            | (hb.foot_yaw != hb.foot_yaw[:1])
        moved = np.maximum.accumulate(moved, axis=0)
        mid = Segment(lin(ta.pelvis, hb.pelvis), lin(ta.yaw, hb.yaw), lin(ta.pitch, hb.pitch), lin(ta.roll, hb.roll),
                      np.where(moved[..., None], hb.toe, ta.toe), np.where(moved, hb.foot_yaw, ta.foot_yaw),
                      np.where(moved, hb.foot_pitch, ta.foot_pitch), rig.slerp(ta.upper, hb.upper, w[:, None]))
        parts = [a.frames(slice(0, a.n - overlap)), mid, b.frames(slice(overlap, b.n))]
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts], axis=0)
    return Segment(cat("pelvis"), cat("yaw"), cat("pitch"), cat("roll"), cat("toe"), cat("foot_yaw"),
                   cat("foot_pitch"), cat("upper"))


def softmin(a, b, k: float) -> np.ndarray:
    """Smooth minimum, never above min(a, b) and within k*log(2) of it."""
    return -k * np.logaddexp(-np.asarray(a) / k, -np.asarray(b) / k)


def enforce_reach(seg: Segment, reach: float = rig.REACH) -> None:
    """Lower the pelvis wherever a planted foot (toe on the floor) would otherwise be out of the leg's
    reach, smoothly, so that the leg IK can always keep planted feet exactly in place."""
    q = rig.body_quat(seg.yaw, seg.pitch, seg.roll)
    xz = seg.pelvis[:, [0, 2]]
    bound = np.full(seg.n, np.inf)
    for side in (LEFT, RIGHT):
        planted = seg.toe[:, side, 1] <= PLANTED_TOE
        if not planted.any():
            continue
        ankle, _ = rig.leg_targets(seg.toe[:, side], seg.foot_yaw[:, side], seg.foot_pitch[:, side], side)
        b = rig.pelvis_height_bound(xz, q, ankle, side, reach)
        bound = np.minimum(bound, np.where(planted, b, np.inf))
    if not np.isfinite(bound).any():
        return
    cap = np.minimum(bound, 10.0)
    smooth = gaussian_filter1d(minimum_filter1d(cap, size=5, mode="nearest"), 1.2, mode="nearest")
    smooth = np.minimum(smooth, bound)
    seg.pelvis[:, 1] = softmin(seg.pelvis[:, 1], smooth, 0.006)


def solve_segment(seg: Segment) -> np.ndarray:
    return rig.solve(seg.pelvis, seg.yaw, seg.pitch, seg.roll, seg.toe, seg.foot_yaw, seg.foot_pitch, seg.upper)
