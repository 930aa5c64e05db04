"""Worths compared across criteria and across protocols (mixed designs), with bootstrap intervals."""
import numpy as np
import pytest

from backend.results.aggregation import best_of_n as bn
from backend.results.aggregation import criteria
from backend.results.aggregation import pairwise as pw
from backend.results.aggregation.data import RankingData


def test_rank_correlation_known_values():
    assert criteria.rank_correlation([1, 2, 3, 4], [10, 20, 30, 40])[:2] == (pytest.approx(1), pytest.approx(1))
    assert criteria.rank_correlation([1, 2, 3, 4], [4, 3, 2, 1])[:2] == (pytest.approx(-1), pytest.approx(-1))
    # one swap among 4: τ = (5 − 1) / 6, ρ = 1 − 6·2/(4·15)
    t, r, n = criteria.rank_correlation([1, 2, 3, 4], [2, 1, 3, 4])
    assert (t, r, n) == (pytest.approx(4 / 6), pytest.approx(0.8), 4)
    assert np.isnan(criteria.rank_correlation([1, 2], [1, 2])[0])
    assert criteria.rank_correlation([1, np.nan, 3, 4, 5], [1, 2, 3, 5, 4])[2] == 4


def _pairwise(theta, rng, m, flip=False):
    recs = []
    for t in range(m):
        i, j = rng.choice(len(theta), 2, replace=False)
        p = 1 / (1 + np.exp(theta[j] - theta[i]))
        win = rng.random() < p
        recs.append((int(i), int(j), "left" if win != flip else "right", t % 12, t % 20))
    return pw.PairwiseData.from_records(recs, len(theta))


def _model_of(data):
    point, stat = pw.point_and_statistic(data, pw.fit(data))
    return criteria.WorthModel(raters=data.raters, items=data.items, stat=stat, point=point)


def test_criteria_that_agree_and_that_disagree():
    rng = np.random.default_rng(2)
    theta = np.array([1.5, 0.8, 0.0, -0.8, -1.5])
    same = {"text": _model_of(_pairwise(theta, rng, 600)), "natural": _model_of(_pairwise(theta, rng, 600))}
    out = criteria.compare(same, {k: list(range(5)) for k in same}, [f"s{j}" for j in range(5)], n_boot=200)
    pair = out["pairs"][0]
    assert pair["tau"] > 0.5 and pair["tau_ci"][0] <= pair["tau"] <= pair["tau_ci"][1]
    assert out["systems"][0]["text"]["ci"][0] < out["systems"][0]["text"]["theta"]
    opposite = {"text": _model_of(_pairwise(theta, rng, 600)), "natural": _model_of(_pairwise(theta, rng, 600, flip=True))}
    pair = criteria.compare(opposite, {k: list(range(5)) for k in opposite}, list("abcde"), n_boot=200)["pairs"][0]
    assert pair["tau"] < -0.5 and pair["tau_ci"][1] < 0.5


def test_mixed_design_ranking_vs_pairwise_over_common_systems():
    rng = np.random.default_rng(4)
    theta = np.array([1.0, 0.3, -0.2, -1.1])
    rankings, raters, items = [], [], []
    for t in range(300):
        order = list(np.argsort(-(theta + rng.gumbel(size=4))))
        rankings.append(order)
        raters.append(t % 10)
        items.append(t % 25)
    ranking = criteria.ranking_model(RankingData.from_lists(rankings, raters=raters, items=items, n_systems=4))
    # The pairwise twin orders its systems differently: its index 0 is the ranking study's system 3.
    perm = [3, 0, 1, 2]
    pair_data = _pairwise(theta[perm], rng, 500)
    pair_model = _model_of(pair_data)
    pair_model.raters = pair_model.raters + 10   # other people: other rater clusters
    out = criteria.compare({"ranking": ranking, "pairwise": pair_model},
                           {"ranking": [0, 1, 2, 3], "pairwise": [1, 2, 3, 0]}, list("ABCD"), n_boot=200)
    p = out["pairs"][0]
    assert p["n_systems"] == 4 and p["tau"] == pytest.approx(1.0)
    assert p["tau_ci"][0] <= 1.0 and p["rho_ci"][1] == pytest.approx(1.0)


def test_best_of_n_model_fits_in_comparisons():
    tasks = [([[0], [1], [2]], "pick", 0)] * 4 + [([[0], [1], [2]], "pick", 1)] * 2 + [([[2], [0], [1]], "pick", 0)]
    d = bn.BestOfNData(shown=[t[0] for t in tasks], verdict=[0] * 7, pick=[t[2] for t in tasks],
                       raters=list(range(7)), items=[0] * 7, n_systems=3)
    point, stat = bn.point_and_statistic(d, bn.fit(d))
    m = criteria.WorthModel(raters=d.raters, items=d.items, stat=stat, point=point)
    out = criteria.compare({"a": m, "b": m}, {"a": [0, 1, 2], "b": [0, 1, 2]}, list("xyz"), n_boot=30)
    assert out["pairs"][0]["tau"] == pytest.approx(1.0)
