"""Text→motion metric functions against hand-computed values."""
import math

import numpy as np
import pytest

from worker.train import metrics


def test_fid_of_identical_sets_is_zero():
    x = np.random.default_rng(0).normal(size=(500, 8))
    assert abs(metrics.fid(x, x)) < 1e-6


def test_frechet_distance_closed_form_for_diagonal_gaussians():
    mu1, mu2 = np.array([0.0, 1.0, -2.0]), np.array([3.0, 1.0, 2.0])
    s1, s2 = np.array([1.0, 4.0, 0.25]), np.array([9.0, 1.0, 0.25])
    expected = ((mu1 - mu2) ** 2).sum() + (s1 + s2 - 2 * np.sqrt(s1 * s2)).sum()  # 25 + (4 + 1 + 0)
    assert metrics.frechet_distance(mu1, np.diag(s1), mu2, np.diag(s2)) == pytest.approx(expected, abs=1e-9)
    assert expected == pytest.approx(30.0)


def test_fid_of_shifted_gaussian_samples_approaches_the_shift_squared():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(20000, 4))
    b = rng.normal(size=(20000, 4)) + np.array([1.0, -2.0, 0.0, 0.5])
    assert metrics.fid(a, b) == pytest.approx(1 + 4 + 0.25, abs=0.05)


def test_diversity_of_known_point_sets():
    same = np.ones((400, 3))
    assert metrics.diversity(same, rng=np.random.default_rng(0)) == (0.0, 300)
    # one-hot vectors scaled so that any two distinct points are exactly 1 apart
    simplex = np.eye(500) / math.sqrt(2)
    value, n = metrics.diversity(simplex, rng=np.random.default_rng(5))
    rng = np.random.default_rng(5)
    first, second = rng.choice(500, 300, replace=False), rng.choice(500, 300, replace=False)
    assert n == 300 and value == pytest.approx(np.mean(first != second))
    # two points 5 apart, fewer than 300: every point once in each draw
    value, n = metrics.diversity(np.array([[0.0, 0.0], [3.0, 4.0]]), rng=np.random.default_rng(2))
    assert n == 2 and value in (0.0, 5.0)


def test_top_k_hits_of_a_constructed_distance_matrix():
    # row i's match (column i) ranks 0, 1, 2 and 3 among the columns
    d = np.array([[0.0, 1.0, 2.0, 3.0],
                  [0.5, 1.0, 2.0, 3.0],
                  [0.1, 0.2, 0.9, 3.0],
                  [0.1, 0.2, 0.3, 0.9]])
    assert metrics.top_k_hits(d, 3).tolist() == [1, 2, 3]
    assert metrics.top_k_hits(d, 4).tolist() == [1, 2, 3, 4]


def test_r_precision_and_matching_score_of_constructed_embeddings():
    n = 64
    motion = np.arange(n, dtype=float)[:, None] * 10  # far apart on a line
    text = motion + 1.0  # each text 1 from its motion, 9 from the next
    r, mm = metrics.r_precision(text, motion, rng=np.random.default_rng(0))
    assert r.tolist() == [1.0, 1.0, 1.0] and mm == pytest.approx(1.0)
    # texts shifted by one sample: text i sits at 10(i+1)+1, i.e. 1 from motion i+1, 9 from motion i+2 and
    # 11 from its own motion i → rank 3; text n-2 has no motion n: its own ranks 2; text n-1 (wrapped to 1)
    # is far from its motion: never in the top 3
    r, _ = metrics.r_precision(text[np.r_[1:n, 0]], motion, batch_size=n)
    assert r.tolist() == pytest.approx([0.0, 1 / n, (n - 1) / n])
    with pytest.raises(ValueError, match="at least 32"):
        metrics.r_precision(text[:31], motion[:31])
    assert metrics.matching_score(text, motion) == pytest.approx(1.0)


def test_multimodality_and_mean_ci():
    emb = np.zeros((3, 30, 2))
    assert metrics.multimodality(emb, rng=np.random.default_rng(0)) == 0.0
    emb[:, :, 0] = np.arange(30)  # sample j at x = j: a pair (j, k) is |j - k| apart
    rng = np.random.default_rng(4)
    value = metrics.multimodality(emb, rng=rng)
    rng = np.random.default_rng(4)
    first, second = rng.choice(30, 10, replace=False), rng.choice(30, 10, replace=False)
    assert value == pytest.approx(np.abs(first - second).mean())
    with pytest.raises(ValueError, match="at least 10 samples"):
        metrics.multimodality(np.zeros((2, 5, 3)))
    mean, ci = metrics.mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0 and ci == pytest.approx(1.96 * math.sqrt(2 / 3) / math.sqrt(3))
