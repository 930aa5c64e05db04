"""Plackett–Luce: recovery of known worths, equality of the batched I-LSR with choix, sparse data."""
import choix
import numpy as np
import pytest

from backend.results.aggregation import RankingData
from backend.results.aggregation import plackett_luce as pl
from backend.results.aggregation.counts import patterns
from backend.results.aggregation.simulate import sample_pl, simulate_study

THETA = np.array([1.0, 0.5, 0.0, -0.2, -0.6, -1.2])
THETA = THETA - THETA.mean()


def test_recovers_known_worths_from_simulated_rankings():
    d = simulate_study(THETA, n_items=500, raters_per_item=4, items_per_rater=20, rng=np.random.default_rng(0))
    fit = pl.fit(d)
    assert fit.alpha == 0.0 and fit.connected
    np.testing.assert_allclose(fit.theta, THETA, atol=0.08)
    assert abs(fit.theta.sum()) < 1e-9
    p_true = np.exp(THETA) / np.exp(THETA).sum()
    np.testing.assert_allclose(fit.p_first, p_true, atol=0.02)
    assert fit.p_first.sum() == pytest.approx(1.0)


def test_batched_ilsr_equals_choix_on_expanded_weights():
    rng = np.random.default_rng(1)
    r = sample_pl(THETA, 300, rng)
    d = RankingData(rankings=r, raters=np.zeros(300, int), items=np.arange(300), n_systems=6)
    p = patterns(d)
    design = pl.lsr_design(p, np.arange(6))
    weights = rng.integers(0, 4, size=(5, p.U)).astype(float)
    theta, conv = pl.ilsr_batched(design, weights)
    assert conv.all()
    for b in range(5):
        expanded = [p.rows[u].tolist() for u in range(p.U) for _ in range(int(weights[b, u]))]
        ref = choix.ilsr_rankings(6, expanded)
        np.testing.assert_allclose(theta[b], ref - ref.mean(), atol=1e-6)
    # Warm start converges to the same point.
    warm, _ = pl.ilsr_batched(design, weights, initial=pl.fit(d).theta)
    np.testing.assert_allclose(warm, theta, atol=1e-6)


def test_batched_ilsr_handles_partial_lists_like_choix():
    lists = [[0, 1, 2, 3], [2, 0], [3, 1, 0], [1, 2], [0, 3, 2], [2, 1, 3, 0], [3, 2]]
    d = RankingData.from_lists(lists, n_systems=4)
    p = patterns(d)
    design = pl.lsr_design(p, np.arange(4))
    theta, _ = pl.ilsr_batched(design, p.counts[None])
    ref = choix.ilsr_rankings(4, lists)
    np.testing.assert_allclose(theta[0], ref - ref.mean(), atol=1e-6)
    np.testing.assert_allclose(pl.fit(d).theta, theta[0], atol=1e-6)


def test_system_that_never_loses_gets_prior_and_a_flag():
    d = RankingData.from_lists([[0, 1, 2], [0, 2, 1], [0, 1, 2], [0, 2, 1]], n_systems=3)
    fit = pl.fit(d)
    assert not fit.connected
    assert fit.alpha > 0
    assert fit.never_lost == [0]
    assert np.isfinite(fit.theta).all()
    assert fit.theta[0] == fit.theta.max()


def test_disconnected_groups():
    d = RankingData.from_lists([[0, 1], [1, 0], [2, 3], [3, 2]], n_systems=4)
    assert not pl.fit(d).connected
    assert np.isfinite(pl.fit(d).theta).all()


def test_strong_connectivity():
    w = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    assert pl.strongly_connected(w)
    assert not pl.strongly_connected(np.array([[0, 1, 1], [0, 0, 1], [0, 0, 0]]))
    assert pl.strongly_connected(np.stack([w, w])).tolist() == [True, True]


def test_fewer_than_two_systems_gives_none():
    assert pl.fit(RankingData.from_lists([[0], [0]], n_systems=2)) is None
    assert pl.fit(RankingData(rankings=np.zeros((0, 2), int), raters=[], items=[], n_systems=2)) is None


def test_never_ranked_system_is_left_out_of_the_fit():
    d = RankingData.from_lists([[0, 1], [1, 0], [0, 1]], n_systems=3)
    fit = pl.fit(d)
    assert fit.systems.tolist() == [0, 1]
