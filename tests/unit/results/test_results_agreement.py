"""Kendall's W, leave-one-out rater agreement, position bias, human-vs-metric τ."""
import numpy as np
import pytest
from scipy import stats

from backend.results.aggregation import RankingData
from backend.results.aggregation import agreement as ag
from backend.results.aggregation.metrics import metric_agreement


def test_kendalls_w_is_one_for_identical_rankings():
    ranks = np.tile([1, 2, 3, 4, 5, 6], (10, 1))
    assert ag.kendalls_w(ranks) == pytest.approx(1.0)


def test_kendalls_w_is_near_zero_for_uniform_random_rankings():
    rng = np.random.default_rng(0)
    ranks = np.array([rng.permutation(6) + 1 for _ in range(2000)])
    assert abs(ag.kendalls_w(ranks)) < 0.01


def test_kendalls_w_relation_to_friedman_chi2():
    rng = np.random.default_rng(1)
    ranks = np.array([rng.permutation(5) + 1 for _ in range(40)], dtype=float)
    w = ag.kendalls_w(ranks)
    chi2 = stats.friedmanchisquare(*ranks.T).statistic
    assert chi2 == pytest.approx(40 * 4 * w)


def test_kendalls_w_with_ties_and_groups():
    ranks = np.array([[1, 2, 3], [1.5, 1.5, 3], [1, 2, 3], [3, 2, 1]])
    w_groups = ag.kendalls_w_groups(ranks, np.array([0, 0, 1, 1]), 3)
    assert w_groups[0] == pytest.approx(ag.kendalls_w(ranks[:2]))
    assert w_groups[1] == pytest.approx(0.0)
    assert np.isnan(w_groups[2])


def test_agreement_w_overall_and_per_item():
    d = RankingData.from_lists([[0, 1, 2]] * 4 + [[2, 1, 0], [0, 1, 2]], items=[0, 0, 1, 1, 2, 2], n_systems=3)
    w = ag.agreement_w(d, d.ranked_systems)
    assert w.per_item[0] == pytest.approx(1.0) and w.per_item[1] == pytest.approx(1.0)
    assert w.per_item[2] == pytest.approx(0.0)
    assert w.n_rankings == 6
    assert 0 < w.overall < 1


def test_rater_agreement_flags_the_contrarian():
    lists, raters, items = [], [], []
    for i in range(10):
        for r in range(4):
            lists.append([3, 2, 1, 0] if r == 2 else [0, 1, 2, 3])
            raters.append(r)
            items.append(i)
    d = RankingData.from_lists(lists, raters=raters, items=items, n_systems=4, seconds=np.full(40, 30.0))
    ra = ag.rater_agreement(d, d.ranked_systems)
    assert ra.rater_tau[0] == pytest.approx(1.0)
    assert ra.rater_tau[2] == pytest.approx(-1.0)
    assert ra.rater_n.tolist() == [10, 10, 10, 10]
    assert ra.rater_median_seconds[0] == 30.0


def test_tau_b_rows_matches_scipy():
    rng = np.random.default_rng(3)
    x = rng.integers(0, 4, size=(20, 6)).astype(float)
    y = rng.normal(size=(20, 6))
    got = ag.tau_b_rows(x, y)
    for k in range(20):
        assert got[k] == pytest.approx(stats.kendalltau(x[k], y[k]).statistic)


def test_position_bias_detects_first_position_preference():
    rng = np.random.default_rng(5)
    rankings, shown = [], []
    for _ in range(600):
        order = rng.permutation(4)
        # The candidate shown first wins half the time, otherwise random.
        if rng.random() < 0.5:
            rest = [s for s in rng.permutation(4) if s != order[0]]
            rankings.append([order[0]] + rest)
        else:
            rankings.append(list(rng.permutation(4)))
        shown.append(list(order))
    d = RankingData.from_lists(rankings, n_systems=4, shown=shown)
    pb = ag.position_bias(d)
    assert pb.first_share[0] > 0.55 and pb.p_value < 1e-6
    assert pb.first_share.sum() == pytest.approx(1.0)


def test_human_vs_metric_tau():
    human = np.array([[1, 2, 3], [1, 3, 2], [2, 1, 3]], dtype=float)
    metric_same = -human                         # higher is better, same order as humans
    ma = metric_agreement("m", human, human.mean(axis=0), metric_same, higher_is_better=True)
    assert ma.item_tau_mean == pytest.approx(1.0) and ma.item_tau_n == 3
    assert ma.system_tau == pytest.approx(1.0)
    lower = metric_agreement("fid", human, human.mean(axis=0), human, higher_is_better=False)
    assert lower.item_tau_mean == pytest.approx(1.0)
    nan_metric = np.full((3, 3), np.nan)
    empty = metric_agreement("x", human, human.mean(axis=0), nan_metric, metric_system=np.array([3.0, 2.0, 1.0]))
    assert empty.item_tau_n == 0 and np.isnan(empty.item_tau_mean)
    assert empty.system_tau == pytest.approx(1.0)
