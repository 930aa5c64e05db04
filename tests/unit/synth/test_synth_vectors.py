"""The corpus's own word vectors (PPMI + truncated SVD)."""
import numpy as np

from worker.motion.synth.vectors import DIM, NORM, cooccurrence, nearest, ppmi, train_vectors, vocabulary

SENTENCES = [s.split() for s in [
    "a man turn left", "a man turn right", "someone turn to the left", "someone turn to the right",
    "a person wave the left hand", "a person wave the right hand", "a man walk forward four step",
    "someone walk forward two step", "a person walk back three step", "a man jump up", "someone jump twice",
    "a person clap hand", "a man clap hand twice",
] * 3]


def test_layout_and_scale():
    words, vec = train_vectors(SENTENCES, extra_words=["sidestep"])
    assert words[:3] == ["sos", "eos", "unk"] and words[3] == "a"  # official order: specials, then frequency
    assert "sidestep" in words and len(set(words)) == len(words)
    assert vec.shape == (len(words), DIM) and vec.dtype == np.float32
    assert np.allclose(np.linalg.norm(vec, axis=1), NORM, atol=1e-4)
    assert vec.std(axis=0).min() > 0  # the projection to 300 dims leaves no constant dimension


def test_deterministic_and_meaningful():
    w1, v1 = train_vectors(SENTENCES, seed=0)
    w2, v2 = train_vectors(SENTENCES, seed=0)
    assert w1 == w2 and v1.tobytes() == v2.tobytes()
    v = v1 / np.linalg.norm(v1, axis=1, keepdims=True)
    cos = lambda a, b: float(v[w1.index(a)] @ v[w1.index(b)])
    assert cos("left", "right") > cos("left", "jump")
    assert cos("four", "two") > cos("four", "wave")
    assert "right" in nearest(w1, v1, "left", 3)


def test_ppmi_is_non_negative_and_symmetric():
    words, _ = vocabulary(SENTENCES)
    c = cooccurrence(SENTENCES, {w: i for i, w in enumerate(words)})
    assert np.allclose(c, c.T)
    m = ppmi(c)
    assert (m >= 0).all() and np.isfinite(m).all()
    assert m[words.index("unk")].sum() == 0  # never seen in context
