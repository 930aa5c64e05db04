"""describe() / generate() on tiny checkpoints served by the registry, including every kind of bad input."""
import numpy as np
import pytest
import torch

from tests.fixtures.clips import random_clip
from worker.motion.features import joints_to_features
from worker.motion.io import MotionFormatError
from worker.motion.skeleton import KIT
from worker.tm2t import api, decoding
from worker.tm2t.api import GenerationError, InputError, describe, generate
from worker.tm2t.checkpoints import CheckpointError

M2T, T2M = "t2m/M2T_tiny", "t2m/T2M_tiny"


@pytest.fixture
def clips():
    return [random_clip(seed, frames) for seed, frames in ((0, 60), (1, 41), (2, 120), (3, 9))]


def test_describe_joints_and_features_batched(registry_root, clips):
    feats = [joints_to_features(c) for c in clips]
    out = describe(clips, checkpoint=M2T)
    assert len(out) == 4 and all(isinstance(w, str) for caption in out for w in caption)
    assert describe(feats, checkpoint=M2T) == out  # joints go through the motion core's features
    assert [describe(c, checkpoint=M2T)[0] for c in clips] == out  # batched == one at a time
    assert describe(torch.from_numpy(feats[0]), checkpoint=M2T) == out[:1]
    assert len({len(c) for c in out}) > 1
    assert describe([], checkpoint=M2T) == []


def test_describe_methods(registry_root, clips):
    greedy = describe(clips, checkpoint=M2T, method="greedy")
    # beam 1 is greedy, within its official limit: max_seq_len 30 leaves at most 28 words (greedy: 30)
    beam = describe(clips, checkpoint=M2T, method="beam", beam_size=1)
    assert beam == [g if len(g) < 28 else g[:28] for g in greedy] and all(len(b) <= 28 for b in beam)
    a = describe(clips, checkpoint=M2T, method="sample", top_k=5, seed=3)
    assert a == describe(clips, checkpoint=M2T, method="sample", top_k=5, seed=3)
    assert all(len(c) <= 30 for c in a)
    assert all(len(c) <= 10 for c in describe(clips, checkpoint=M2T, method="sample", max_len=10, seed=1))
    with pytest.raises(InputError, match="method must be one of beam, greedy, sample"):
        describe(clips, checkpoint=M2T, method="nucleus")


def test_describe_bad_clips(registry_root, clips):
    feats = joints_to_features(clips[0])
    with pytest.raises(InputError, match="clip 1: 3 feature frames; a clip needs at least 4"):
        describe([feats, feats[:3]], checkpoint=M2T)
    with pytest.raises(InputError, match="clip 0: 3 feature frames"):
        describe(clips[0][:4], checkpoint=M2T)  # 4 frames of joints give 3 feature frames
    long = np.concatenate([feats] * 7)  # 413 frames > 98 tokens · 4
    with pytest.raises(InputError, match="describes at most 392 .*crop the clip"):
        describe(long, checkpoint=M2T)
    assert len(describe(long[:392], checkpoint=M2T)) == 1
    nan = feats.copy()
    nan[5, 10] = np.nan
    with pytest.raises(MotionFormatError, match="NaN or infinite values .*frame 5, dim 10"):
        describe([feats, nan], checkpoint=M2T)
    nan_joints = clips[0].copy()
    nan_joints[2, 3, 1] = np.nan
    with pytest.raises(MotionFormatError, match="NaN"):
        describe(nan_joints, checkpoint=M2T)
    with pytest.raises(InputError, match="251-dim features, but the model works on 263"):
        describe(np.zeros((40, 251), np.float32), checkpoint=M2T)
    with pytest.raises(InputError, match="kit joints"):
        describe(random_clip(0, 40, skeleton=KIT), checkpoint=M2T)
    with pytest.raises(MotionFormatError, match="joints must have 22"):
        describe(np.zeros((40, 5, 3)), checkpoint=M2T)


def test_generate_shapes_samples_and_seed(registry_root):
    out = generate(["a man walks forward", "The person turns left and jumps"], n_samples=3, checkpoint=T2M, seed=0)
    assert len(out) == 2 and all(len(s) == 3 for s in out)
    for motion in out[0] + out[1]:
        assert motion.dtype == np.float32 and motion.ndim == 3 and motion.shape[1:] == (22, 3)
        assert motion.shape[0] % 4 == 0 and 4 <= motion.shape[0] <= 196 and np.isfinite(motion).all()
    again = generate(["a man walks forward", "The person turns left and jumps"], n_samples=3, checkpoint=T2M, seed=0)
    assert all(np.array_equal(a, b) for x, y in zip(out, again) for a, b in zip(x, y))
    other = generate(["a man walks forward"], n_samples=3, checkpoint=T2M, seed=1)
    assert not all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(out[0], other[0]))
    single = generate("a man walks forward", checkpoint=T2M, seed=0, max_tokens=5)
    assert len(single) == 1 and single[0][0].shape[0] <= 20


def test_generate_bad_texts(registry_root):
    with pytest.raises(InputError, match="text 1: is empty"):
        generate(["a man walks", ""], checkpoint=T2M)
    with pytest.raises(InputError, match="text 0: is empty"):
        generate(["  \n\t "], checkpoint=T2M)
    with pytest.raises(InputError, match="text 0: has no words"):
        generate(["42 !!! 3.14"], checkpoint=T2M)
    with pytest.raises(InputError, match="none of its words is in the model's vocabulary"):
        generate(["zyxw qwerty blorp"], checkpoint=T2M)
    with pytest.raises(InputError, match="must be a string"):
        generate([None], checkpoint=T2M)
    with pytest.raises(InputError, match="n_samples"):
        generate(["a man walks"], n_samples=0, checkpoint=T2M)
    assert generate([], checkpoint=T2M) == []


def test_generate_long_text_is_truncated_to_the_official_20_tokens(registry_root):
    words = ("a man walks forward and the person turns left and jumps " * 200).split()[:2000]
    long = " ".join(words)
    first20 = " ".join(words[:20])
    vectorizer = api.pipeline(T2M, "text2motion").vectorizer
    embs, lens = api.text_inputs([long, first20], vectorizer)
    assert embs.shape == (2, 22, 300) and lens.tolist() == [22, 22] and torch.equal(embs[0], embs[1])
    a = generate([long], checkpoint=T2M, seed=5)[0][0]
    b = generate([first20], checkpoint=T2M, seed=5)[0][0]
    assert np.array_equal(a, b)


def test_generate_empty_motion_is_an_error(registry_root, monkeypatch):
    monkeypatch.setattr(decoding, "motion_tokens", lambda *a, **k: [[3, 4], []])
    with pytest.raises(GenerationError, match="before its first token for text 1 \\('a man jumps'\\)"):
        generate(["a man walks", "a man jumps"], checkpoint=T2M)


def test_wrong_checkpoint_kind_and_unknown_name(registry_root):
    with pytest.raises(CheckpointError, match="is a text2motion, not a motion2text"):
        describe(np.zeros((40, 263), np.float32), checkpoint=T2M)
    with pytest.raises(CheckpointError, match="no checkpoint called 'nope'.*t2m/M2T_tiny"):
        generate(["a man walks"], checkpoint="nope")


def test_pipeline_loaded_once(registry_root):
    api._load_pipeline.cache_clear()
    describe(np.zeros((40, 263), np.float32), checkpoint=M2T)
    describe(np.zeros((40, 263), np.float32), checkpoint=M2T)
    assert api._load_pipeline.cache_info().hits >= 1 and api._load_pipeline.cache_info().currsize == 1
