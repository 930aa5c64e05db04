"""Counting aggregates: histogram, mean rank, Borda, win rates (exact, partial lists, edge cases)."""
import itertools

import numpy as np
import pytest

from backend.results.aggregation import RankingData
from backend.results.aggregation.counts import per_item_mean_ranks
from backend.results.aggregation.simulate import sample_pl
from tests.fixtures.rank_counts import borda, mean_rank, rank_histogram, win_matrix


def test_hand_computed_small_case():
    d = RankingData.from_lists([[0, 1, 2], [1, 0, 2], [0, 2, 1]], n_systems=3)
    np.testing.assert_allclose(mean_rank(d), [4 / 3, 2.0, 8 / 3])
    np.testing.assert_allclose(borda(d), [5, 3, 1])        # Σ (n − rank)
    h = rank_histogram(d)
    np.testing.assert_allclose(h[0], [2 / 3, 1 / 3, 0])
    np.testing.assert_allclose(h.sum(axis=1), 1)
    wins, pairs, rate = win_matrix(d)
    assert wins[0, 1] == 2 and wins[1, 0] == 1 and pairs[0, 1] == 3
    assert wins[1, 2] == 2 and wins[2, 1] == 1
    assert rate[0, 2] == 1.0 and np.isnan(rate[0, 0])


def test_win_rates_sum_to_one_per_pair_and_match_naive_count():
    rng = np.random.default_rng(3)
    r = sample_pl([0.8, 0.3, 0.0, -0.2, -0.4, -0.5], 500, rng)
    d = RankingData(rankings=r, raters=np.arange(500) % 25, items=np.arange(500) // 5, n_systems=6)
    wins, pairs, rate = win_matrix(d)
    for a, b in itertools.permutations(range(6), 2):
        naive = sum(list(row).index(a) < list(row).index(b) for row in r)
        assert wins[a, b] == naive
        assert rate[a, b] + rate[b, a] == pytest.approx(1.0)
        assert pairs[a, b] == 500


def test_partial_lists_contribute_only_the_pairs_they_determine():
    d = RankingData.from_lists([[0, 1, 2, 3], [2, 0], [3, 1, 0]], n_systems=4)
    wins, pairs, rate = win_matrix(d)
    assert pairs[0, 1] == 2 and pairs[0, 2] == 2 and pairs[1, 2] == 1 and pairs[2, 3] == 1
    assert wins[2, 0] == 1 and wins[0, 2] == 1
    assert pairs[1, 3] == 2 and rate[3, 1] == 0.5 and rate[1, 0] == 0.5
    assert wins[3, 0] == 1 and pairs[3, 0] == 2
    np.testing.assert_allclose(mean_rank(d), [(1 + 2 + 3) / 3, (2 + 2) / 2, (3 + 1) / 2, (4 + 1) / 2])
    np.testing.assert_allclose(borda(d), [3 + 0 + 0, 2 + 1, 1 + 1, 0 + 2])
    # Histogram rows are shares of the rankings that list the system.
    np.testing.assert_allclose(np.nansum(rank_histogram(d), axis=1), 1)


def test_never_ranked_system_is_nan_not_zero():
    d = RankingData.from_lists([[0, 1], [1, 0]], n_systems=3)
    assert np.isnan(mean_rank(d)[2])
    assert np.isnan(rank_histogram(d)[2]).all()
    assert list(d.ranked_systems) == [0, 1]


def test_zero_rankings():
    d = RankingData(rankings=np.zeros((0, 3), int), raters=[], items=[], n_systems=3)
    assert np.isnan(mean_rank(d)).all()
    assert borda(d).tolist() == [0, 0, 0]
    assert len(d.ranked_systems) == 0


def test_per_item_mean_ranks():
    d = RankingData.from_lists([[0, 1], [1, 0], [0, 1]], items=[0, 0, 1], n_systems=2)
    per, n = per_item_mean_ranks(d)
    np.testing.assert_allclose(per, [[1.5, 1.5], [1, 2]])
    assert n.tolist() == [2, 1]


@pytest.mark.parametrize("bad, msg", [
    ([[0, 0, 1]], "twice"),
    ([[0, -1, 1]], "padding"),
    ([[0, 5]], "system indices"),
])
def test_invalid_rankings_are_refused(bad, msg):
    with pytest.raises(ValueError, match=msg):
        RankingData(rankings=np.array(bad), raters=[0], items=[0], n_systems=3)
