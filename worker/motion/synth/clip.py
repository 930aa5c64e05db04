"""One MotionEval-Synth clip: a plan of 1-3 primitives, composed with blended transitions, solved to
joints (T, 22, 3) at 20 fps, and described by three captions."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import rig
from .captions import describe
from .primitives import PRIMITIVES
from .rig import X, Y, Z
from .segments import (
    Segment,
    Start,
    compose_joint,
    crossfade,
    enforce_reach,
    neutral_feet,
    sample_style,
    smooth_noise,
    solve_segment,
    start_from_world,
    times,
    to_world,
)

MIN_FRAMES = 41  # joints; the features have one row less: 40 <= rows < 200, the official length filter
MAX_FRAMES = 200
N_CAPTIONS = 3
KIND_WEIGHTS = np.array([p.weight for p in PRIMITIVES.values()])
KINDS = list(PRIMITIVES)
ONLY_LAST = {"kneel": ("stand_up", True), "raise_arms": ("lower", True)}  # key, value it must take if not last


@dataclass
class SynthClip:
    name: str
    joints: np.ndarray  # (T, 22, 3) float32, metres, y up, 20 fps
    captions: list[str]
    primitives: list[dict]  # kind, parameters, start_frame, end_frame
    seed: int = 0
    templates: list[str] = field(default_factory=list)  # the grammar template of each caption

    @property
    def frames(self) -> int:
        return len(self.joints)


def sample_plan(rng: np.random.Generator, style) -> list[tuple[str, dict]]:
    n = int(rng.choice([1, 2, 3], p=[0.3, 0.4, 0.3]))
    plan: list[tuple[str, dict]] = []
    for i in range(n):
        w = KIND_WEIGHTS.copy()
        if plan:
            prev = PRIMITIVES[plan[-1][0]]
            for k, kind in enumerate(KINDS):
                if kind == prev.kind or (prev.family == "turn" and PRIMITIVES[kind].family == "turn"):
                    w[k] = 0.0
        kind = KINDS[int(rng.choice(len(KINDS), p=w / w.sum()))]
        params = PRIMITIVES[kind].sample(rng, style)
        if kind in ONLY_LAST and i < n - 1:
            key, value = ONLY_LAST[kind]
            params[key] = value
        plan.append((kind, params))
    return plan


def build(plan, style, rng) -> tuple[Segment, list[tuple[int, int]]]:
    toe, fyaw = neutral_feet(np.zeros(2), 0.0, style)
    start, origin, yaw0 = Start(toe, fyaw), np.zeros(2), 0.0
    world, spans = None, []
    for kind, params in plan:
        seg = to_world(PRIMITIVES[kind].build(params, start, style, rng), origin, yaw0)
        if world is None:
            first = 0
            world = seg
        else:
            overlap = min(int(rng.integers(6, 11)), world.n // 3, seg.n // 3)  # 0.3-0.5 s
            first = world.n - overlap
            world = crossfade(world, seg, overlap)
        spans.append((first, first + seg.n))
        start, origin, yaw0 = start_from_world(world)
    return world, spans


def add_idle_noise(seg: Segment, rng, style) -> None:
    """Small slow sway of spine, neck, head and arms, so that no two clips hold a pose identically."""
    t = times(seg.n)
    a = np.deg2rad(1.0) * style.noise
    for j, amp in ((rig.SPINE1, a), (rig.SPINE2, a), (rig.SPINE3, a), (rig.NECK, 1.5 * a), (rig.HEAD, 2.5 * a),
                   (rig.ELBOW[0], 2 * a), (rig.ELBOW[1], 2 * a)):
        n = smooth_noise(rng, t, 3, amp)
        q = rig.qmul(rig.qmul(rig.qaxis(X, n[:, 0]), rig.qaxis(Y, n[:, 1])), rig.qaxis(Z, n[:, 2]))
        compose_joint(seg, j, q)


def _streams(seed: int) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
    """Independent generators for the plan (style, primitives, parameters), the motion built from it and the
    captions written for it, so that a change in how a primitive is animated leaves plans and captions be."""
    return tuple(np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(3))


def _finish(world: Segment, plan, spans, style, rng, text_rng, seed: int, name: str) -> SynthClip:
    if world.n < MIN_FRAMES:
        world = world.extend(MIN_FRAMES - world.n)
    add_idle_noise(world, rng, style)
    enforce_reach(world)
    joints = solve_segment(world).astype(np.float32)
    records = [{"kind": kind, **params, "start_frame": int(a), "end_frame": int(min(b, len(joints)))}
               for (kind, params), (a, b) in zip(plan, spans)]
    captions, templates = describe(records, text_rng, N_CAPTIONS)
    return SynthClip(name=name, joints=joints, captions=captions, primitives=records, seed=int(seed),
                     templates=templates)


def clip_seed(seed: int, index: int) -> int:
    """The seed of clip ``index`` of the corpus of ``seed`` (independent of how the work is split)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


def clip_name(index: int) -> str:
    """The name of clip ``index`` of the corpus (its file stem)."""
    return f"{index:06d}"


def make_clip(seed: int, name: str | None = None) -> SynthClip:
    """The clip of one seed (deterministic: the same seed gives the same bytes)."""
    plan_rng, rng, text_rng = _streams(seed)
    style = sample_style(plan_rng)
    for _ in range(50):
        plan = sample_plan(plan_rng, style)
        while True:
            world, spans = build(plan, style, rng)
            if world.n <= MAX_FRAMES or len(plan) == 1:
                break
            plan = plan[:-1]
            kind, params = plan[-1]
            if kind in ONLY_LAST:
                key, value = ONLY_LAST[kind]
                params[key] = value
        if world.n <= MAX_FRAMES:
            break
    else:  # pragma: no cover - every primitive alone fits
        raise RuntimeError(f"seed {seed}: no plan fits {MAX_FRAMES} frames")
    return _finish(world, plan, spans, style, rng, text_rng, seed, name if name is not None else f"synth{seed:08d}")


def make_primitive_clip(kind: str, seed: int = 0, name: str | None = None, **params) -> SynthClip:
    """A clip of a single primitive, its sampled parameters overridden by ``params`` (e.g.
    ``make_primitive_clip('turn', direction='left', angle=90)``)."""
    if kind not in PRIMITIVES:
        raise ValueError(f"unknown primitive {kind!r}; known: {', '.join(PRIMITIVES)}")
    plan_rng, rng, text_rng = _streams(seed)
    style = sample_style(plan_rng)
    prim = PRIMITIVES[kind]
    p = prim.sample(plan_rng, style)
    unknown = set(params) - set(p)
    if unknown:
        raise ValueError(f"{kind} has no parameter(s) {sorted(unknown)}; it has {sorted(p)}")
    p = prim.derive({**p, **params}, style)  # e.g. a turn's steps follow its angle
    plan = [(kind, p)]
    world, spans = build(plan, style, rng)
    if world.n > MAX_FRAMES:
        raise ValueError(f"{kind} with {p} lasts {world.n} frames, more than {MAX_FRAMES}")
    return _finish(world, plan, spans, style, rng, text_rng, seed, name if name is not None else f"{kind}{seed:06d}")
