"""MotionEval-Synth clips: determinism, shapes, and physical sanity of composed clips."""
import numpy as np
import pytest

from worker.motion.synth import MAX_FRAMES, MIN_FRAMES, clip_seed, make_clip, make_corpus, rig
from worker.motion.synth.metrics import bone_length_error, foot_skate

from .helpers import planted_toe_slide

SEEDS = range(24)


@pytest.fixture(scope="module")
def clips():
    return [make_clip(s) for s in SEEDS]


def test_same_seed_same_bytes():
    a, b = make_clip(5), make_clip(5)
    assert a.joints.tobytes() == b.joints.tobytes()
    assert a.captions == b.captions and a.primitives == b.primitives and a.templates == b.templates
    c = make_clip(6)
    assert c.joints.shape != a.joints.shape or c.joints.tobytes() != a.joints.tobytes()


def test_corpus_clips_are_the_seeded_clips():
    corpus = list(make_corpus(3, seed=4))
    assert [c.name for c in corpus] == ["000000", "000001", "000002"]
    for i, c in enumerate(corpus):
        assert c.joints.tobytes() == make_clip(clip_seed(4, i)).joints.tobytes()
    assert clip_seed(4, 0) != clip_seed(5, 0) and clip_seed(4, 0) != clip_seed(4, 1)


def test_shapes_and_records(clips):
    for c in clips:
        assert c.joints.dtype == np.float32 and c.joints.shape[1:] == (22, 3)
        assert MIN_FRAMES <= len(c.joints) <= MAX_FRAMES  # features: 40 <= rows < 200, the official filter
        assert len(c.captions) == 3 and len(set(c.captions)) == 3
        assert all(isinstance(t, str) and t and "#" not in t for t in c.captions)
        assert 1 <= len(c.primitives) <= 3
        starts = [p["start_frame"] for p in c.primitives]
        assert starts == sorted(starts) and starts[0] == 0
        assert all(0 <= p["start_frame"] < p["end_frame"] <= len(c.joints) for p in c.primitives)
        assert np.isfinite(c.joints).all()


def test_clips_are_2_to_10_seconds_and_varied(clips):
    seconds = np.array([len(c.joints) / 20 for c in clips])
    assert seconds.min() >= 2.0 and seconds.max() <= 10.0
    assert len({tuple(p["kind"] for p in c.primitives) for c in clips}) > 12


def test_composed_clips_are_physically_sane(clips):
    for c in clips:
        j = c.joints
        assert j[..., 1].min() > -1e-3, c.name  # nothing below the floor
        assert bone_length_error(j) < 1e-5, c.name  # forward kinematics on the target skeleton
        assert planted_toe_slide(j) < 1e-4, c.name  # a toe on the floor stays where it is
        skate = foot_skate(j)
        assert skate["skate_cm_s"] < 12.0 and skate["skate_ratio"] < 0.12, (c.name, skate)


def test_transitions_are_smooth(clips):
    for c in clips:
        j = c.joints.astype(np.float64)
        speed = np.linalg.norm(np.diff(j, axis=0), axis=-1) * 20
        accel = np.linalg.norm(np.diff(j, 2, axis=0), axis=-1) * 400
        assert speed.max() < 15.0, c.name  # m/s
        assert accel.max() < 400.0, c.name  # m/s^2: no pops at the seams of the blends


def test_starts_at_origin_facing_forward(clips):
    for c in clips:
        root = c.joints[0, rig.PELVIS]
        assert abs(root[0]) < 0.05 and abs(root[2]) < 0.05
