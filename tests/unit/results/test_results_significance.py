"""Friedman (= scipy), Nemenyi critical difference (= Demšar's table), Wilcoxon + Holm."""
import numpy as np
import pytest
from scipy import stats

from backend.results.aggregation import significance as sig
from backend.results.aggregation.counts import per_item_mean_ranks
from backend.results.aggregation.simulate import simulate_study


def test_friedman_equals_scipy_on_the_same_data():
    d = simulate_study([0.8, 0.4, 0.0, -0.3, -0.4, -0.5], n_items=30, raters_per_item=3, items_per_rater=5,
                       rng=np.random.default_rng(4))
    per_item, _ = per_item_mean_ranks(d)
    res = sig.friedman(per_item)
    ref = stats.friedmanchisquare(*per_item.T)
    assert res.statistic == pytest.approx(ref.statistic, rel=1e-10)
    assert res.p_value == pytest.approx(ref.pvalue, rel=1e-8)
    assert res.df == 5 and res.n_blocks == 30


def test_friedman_with_ties_equals_scipy():
    rng = np.random.default_rng(0)
    blocks = rng.integers(1, 4, size=(25, 4)).astype(float)
    chi2, _ = sig.friedman_statistic(blocks)
    assert chi2 == pytest.approx(stats.friedmanchisquare(*blocks.T).statistic)


@pytest.mark.parametrize("k, q", [(3, 2.343), (4, 2.569), (5, 2.728), (6, 2.850)])
def test_nemenyi_q_matches_demsar(k, q):
    assert sig.nemenyi_q(k, 0.05) == pytest.approx(q, abs=1e-3)


def test_critical_difference_formula():
    per_item = np.tile(np.arange(1, 5, dtype=float), (12, 1))
    res = sig.friedman(per_item)
    assert res.cd == pytest.approx(2.569 * np.sqrt(4 * 5 / (6 * 12)), rel=1e-3)
    np.testing.assert_allclose(res.avg_ranks, [1, 2, 3, 4])


def test_friedman_needs_two_complete_blocks():
    assert sig.friedman(np.array([[1.0, 2.0, 3.0]])) is None
    assert sig.friedman(np.array([[1.0, np.nan], [2.0, 1.0]])) is None


def test_holm():
    adj = sig.holm([0.01, 0.04, 0.03, np.nan])
    np.testing.assert_allclose(adj[:3], [0.03, 0.06, 0.06])
    assert np.isnan(adj[3])


def test_wilcoxon_pairs_match_scipy_and_handle_zero_differences():
    rng = np.random.default_rng(2)
    per_item = np.column_stack([rng.normal(2, 1, 20), rng.normal(3, 1, 20), rng.normal(3, 1, 20)])
    per_item[:, 2] = per_item[:, 1]              # identical columns: every difference is zero
    tests = sig.wilcoxon_pairs(per_item)
    t01 = tests[0]
    assert (t01.a, t01.b) == (0, 1)
    assert t01.p_value == pytest.approx(stats.wilcoxon(per_item[:, 0] - per_item[:, 1]).pvalue)
    t12 = tests[2]
    assert t12.p_value == 1.0 and t12.n_nonzero == 0
    assert all(t.p_holm >= t.p_value for t in tests)
