"""The choice-set Newton solver reaches choix's I-LSR fixed point (with and without alpha, partial lists, ties)."""
import choix
import numpy as np

from backend.results.aggregation import RankingData
from backend.results.aggregation import bootstrap as bs
from backend.results.aggregation import choice_sets as cs
from backend.results.aggregation import plackett_luce as pl
from backend.results.aggregation.counts import patterns
from backend.results.aggregation.simulate import sample_pl, simulate_study

THETA = np.array([1.0, 0.5, 0.0, -0.2, -0.6, -1.2])
THETA = THETA - THETA.mean()


def _centred(x):
    x = np.asarray(x, float)
    return x - x.mean()


def test_newton_equals_choix_on_expanded_weights():
    rng = np.random.default_rng(1)
    d = RankingData(rankings=sample_pl(THETA, 300, rng), raters=np.zeros(300, int), items=np.arange(300), n_systems=6)
    p = patterns(d)
    design = cs.choice_design(p, np.arange(6))
    assert design.n_sets <= 2 ** 6 - 6 - 1
    weights = rng.integers(0, 4, size=(5, p.U)).astype(float)
    theta, ok = cs.newton(design, weights)
    assert ok.all()
    for b in range(5):
        expanded = [p.rows[u].tolist() for u in range(p.U) for _ in range(int(weights[b, u]))]
        np.testing.assert_allclose(theta[b], _centred(choix.ilsr_rankings(6, expanded, tol=1e-12)), atol=1e-8)
    ilsr, _ = pl.ilsr_batched(pl.lsr_design(p, np.arange(6)), weights)
    np.testing.assert_allclose(theta, ilsr, atol=1e-7)


def test_regularised_fixed_point_is_choix_alpha():
    # 0 never loses: no finite MLE; choix's alpha keeps it finite, and Newton finds the same point.
    lists = [[0, 1, 2], [0, 2, 1], [0, 1, 2], [0, 2, 1], [0, 1, 2]]
    d = RankingData.from_lists(lists, n_systems=3)
    p = patterns(d)
    for alpha in (0.01, 0.3):
        theta, ok = cs.newton(cs.choice_design(p, np.arange(3)), p.counts[None], alpha=alpha)
        assert ok[0]
        np.testing.assert_allclose(theta[0], _centred(choix.ilsr_rankings(3, lists, alpha=alpha, tol=1e-12)), atol=1e-7)


def test_partial_lists_and_a_subset_of_systems():
    lists = [[0, 1, 2, 3], [2, 0], [3, 1, 0], [1, 2], [0, 3, 2], [2, 1, 3, 0], [3, 2]]
    d = RankingData.from_lists(lists, n_systems=4)
    p = patterns(d)
    theta, _ = cs.newton(cs.choice_design(p, np.arange(4)), p.counts[None])
    np.testing.assert_allclose(theta[0], _centred(choix.ilsr_rankings(4, lists, tol=1e-12)), atol=1e-8)
    np.testing.assert_allclose(pl.fit(d).theta, theta[0], atol=1e-8)
    # Fitting systems {1, 2, 3} only drops system 0 from every list, as lsr_design does.
    sub = np.array([1, 2, 3])
    t_sub, _ = cs.newton(cs.choice_design(p, sub), p.counts[None])
    t_ilsr, _ = pl.ilsr_batched(pl.lsr_design(p, sub), p.counts[None])
    np.testing.assert_allclose(t_sub, t_ilsr, atol=1e-7)


def test_ties_match_the_weighted_ilsr():
    if not hasattr(pl, "tie_orderings"):
        return  # ties arrive with the merged-candidates work
    d = RankingData.from_lists([[0, (1, 2), 3], [1, 0, 2, 3], [(0, 3), 2, 1], [3, 2, 1, 0]], n_systems=4)
    p = patterns(d)
    theta, ok = cs.newton(cs.choice_design(p, np.arange(4)), p.counts[None], alpha=0.01)
    ref, _ = pl.ilsr_batched(pl.lsr_design(p, np.arange(4)), p.counts[None], alpha=0.01)
    assert ok[0]
    np.testing.assert_allclose(theta, ref, atol=1e-7)


def test_bootstrap_refits_equal_ilsr_refits():
    d = simulate_study(THETA, n_items=60, raters_per_item=3, items_per_rater=6, rng=np.random.default_rng(3))
    p = patterns(d)
    fit = pl.fit(d)
    W = p.pattern_weights_T(bs.resample_weights(d, 40, "pigeonhole", np.random.default_rng(0)))
    design = cs.solver_design(p, fit.systems)
    assert isinstance(design, cs.ChoiceDesign)
    wins = (W @ p.wins).reshape(40, 6, 6)
    alpha = np.where(pl.strongly_connected(wins), 0.0, pl.DEFAULT_SPARSE_ALPHA)
    a, ok_a = cs.solve(design, W, initial=fit.theta, alpha=alpha)
    b, ok_b = pl.ilsr_batched(pl.lsr_design(p, fit.systems), W, initial=fit.theta, alpha=alpha)
    assert ok_a.all() and ok_b.all()
    np.testing.assert_allclose(a, b, atol=1e-6)


def test_many_choice_sets_fall_back_to_ilsr(monkeypatch):
    d = simulate_study(THETA, n_items=30, raters_per_item=2, items_per_rater=5, rng=np.random.default_rng(4))
    p = patterns(d)
    monkeypatch.setattr(cs, "MAX_SET_WORK", 1)
    design = cs.solver_design(p, np.arange(6))
    assert isinstance(design, pl.LSRDesign)
    theta, ok = cs.solve(design, p.counts[None])
    assert ok.all()
    np.testing.assert_allclose(theta[0], pl.fit(d).theta, atol=1e-6)
