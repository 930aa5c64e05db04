"""Rater-aware Plackett–Luce: simulated crowds with random and position-biased raters, intervals, and a
cross-check against crowd-kit's NoisyBradleyTerry on the same rankings broken into pairs."""
import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.special import expit
from scipy.stats import kendalltau, spearmanr

from backend.results.aggregation import RankingData
from backend.results.aggregation import plackett_luce as pl
from backend.results.aggregation import rater_aware as ra
from backend.results.aggregation.crowd_sim import crowd_study

THETA = np.array([1.0, 0.5, 0.35, 0.2, -0.5, -1.0])
THETA = THETA - THETA.mean()
TRUE_ORDER = np.argsort(-THETA)


def _crowd(seed, **kw):
    args = {"n_items": 60, "raters_per_item": 5, "items_per_rater": 12, "random_share": 0.1, "biased_share": 0.1, "order": "item"}
    args.update(kw)
    return crowd_study(THETA, rng=np.random.default_rng(seed), **args)


def test_recovers_the_true_order_where_the_unweighted_fit_errs():
    # 20 % of raters answer at random: half shuffle, half keep the display order (fixed per item, as in a legacy
    # MTurk batch). Over 16 simulated studies the rater-aware fit is closer to the true worths and gets the exact
    # order more often; where the unweighted fit errs it mostly recovers it, and it seldom breaks a right one.
    err0, err1, fixed, broken, exact0, exact1 = [], [], 0, 0, 0, 0
    for seed in range(16):
        d, _ = _crowd(seed)
        f0, f1 = pl.fit(d), ra.fit(d)
        assert f1.converged
        e0, e1 = (np.argsort(-f0.theta) == TRUE_ORDER).all(), (np.argsort(-f1.theta) == TRUE_ORDER).all()
        exact0, exact1 = exact0 + e0, exact1 + e1
        fixed += (not e0) and e1
        broken += e0 and not e1
        err0.append(np.abs(f0.theta - THETA).mean())
        err1.append(np.abs(f1.theta - THETA).mean())
    assert np.mean(err1) < 0.75 * np.mean(err0)
    assert exact1 > exact0
    assert fixed >= 2 and fixed > 2 * broken


def test_reliability_separates_random_raters_and_position_bias_is_estimated():
    d, kind = _crowd(3, order="task")
    f = ra.fit(d)
    assert np.nanmedian(f.eta[kind == 0]) > 0.9
    assert np.nanmedian(f.eta[kind == 2]) < 0.4          # they keep the display order
    assert np.nanmedian(f.eta[kind == 1]) < np.nanmedian(f.eta[kind == 0])
    assert np.nanmedian(f.rho[kind == 2]) > 0.5
    # The positional class puts the first-shown candidate first most often (simulated bias: −2 per position).
    share = f.random_first_share
    assert share.argmax() == 0 and share[0] > 0.6
    assert not f.problem.position_confounded


def test_clean_crowd_gives_the_plain_fit():
    d, _kind = _crowd(5, random_share=0.0, biased_share=0.0, order="task")
    f0, f1 = pl.fit(d), ra.fit(d)
    # The same order; the worths a little stretched (the mixture reads a few surprising rankings as random).
    assert (np.argsort(-f1.theta) == np.argsort(-f0.theta)).all()
    assert np.abs(f1.theta - f0.theta).mean() < 0.1
    assert np.abs(f1.theta - THETA).mean() < np.abs(f0.theta - THETA).mean() + 0.05
    assert np.nanmedian(f1.eta) > 0.9


def test_fixed_display_order_leaves_the_positional_class_out():
    d, _ = _crowd(1, order="fixed")
    f = ra.fit(d)
    assert f.problem.position_confounded and f.gamma is None and f.rho is None
    assert np.isfinite(f.theta).all()


def test_bootstrap_intervals_and_absent_raters():
    d, _kind = _crowd(2, n_items=30, order="task")
    f = ra.fit(d)
    a = ra.bootstrap(f, n_boot=120, seed=4)
    b = ra.bootstrap(f, n_boot=120, seed=4)
    np.testing.assert_array_equal(np.nan_to_num(a.replicates["theta"]), np.nan_to_num(b.replicates["theta"]))
    lo, hi = a.ci("theta")
    assert ((lo <= f.theta) & (f.theta <= hi)).all()
    eta = a.replicates["eta"]
    assert np.isnan(eta).any()                              # raters not drawn have no η in that resample
    lo, hi = a.ci("eta")
    ok = np.isfinite(lo)
    assert ok.mean() > 0.9 and ((lo[ok] >= 0) & (hi[ok] <= 1)).all()
    sc = ra.bootstrap(f, n_boot=120, seed=4, scale={"theta": np.full(6, 0.5)})
    np.testing.assert_allclose(sc.replicates["theta"] - f.theta, 0.5 * (a.replicates["theta"] - f.theta), atol=1e-12)


def test_ties_and_partial_lists_fit():
    lists = [[0, (1, 2), 3], [1, 0, 2, 3], [(0, 3), 2, 1], [3, 2, 1, 0], [0, 1], [2, 0, 1, 3]] * 4
    d = RankingData.from_lists(lists, raters=np.arange(24) % 6, items=np.arange(24) // 2, n_systems=4)
    f = ra.fit(d)
    assert np.isfinite(f.theta).all() and f.gamma is None   # no display order known


def _pairs(d):
    """Every ranking broken into the pairs it determines, left = the candidate shown first."""
    pos = np.argsort(d.shown, axis=1)
    rows = []
    for k in range(d.m):
        r = d.rankings[k]
        for i in range(len(r)):
            for j in range(i + 1, len(r)):
                a, b = r[i], r[j]
                left, right = (a, b) if pos[k, a] < pos[k, b] else (b, a)
                rows.append((int(d.raters[k]), int(left), int(right), int(a)))
    return rows


def test_agrees_with_crowdkit_noisy_bradley_terry_on_pairs():
    crowdkit = pytest.importorskip("crowdkit.aggregation", reason="crowd-kit (dev extra) is not installed")
    import pandas as pd

    NBT = crowdkit.NoisyBradleyTerry
    theta = np.array([1.2, 0.6, 0.0, -0.6, -1.2])
    d, kind = crowd_study(theta, n_items=60, raters_per_item=5, items_per_rater=12, rng=np.random.default_rng(1),
                          random_share=0.1, biased_share=0.1)
    rows = _pairs(d)
    f = ra.fit(d)
    # Systems: crowd-kit's own fit orders them as the rater-aware PL does.
    nbt = NBT(n_iter=100).fit(pd.DataFrame(rows, columns=["worker", "left", "right", "label"]))
    scores = nbt.scores_.reindex(range(5)).to_numpy()
    assert kendalltau(scores, f.theta)[0] == pytest.approx(1.0)
    # Skills: crowd-kit 1.4.2's analytic gradient puts the skill and bias entries one index off (and the last
    # score's entry is overwritten), so its skills barely leave their random start. We maximise crowd-kit's own
    # likelihood (NoisyBradleyTerry._compute_log_likelihood, the same model) with a numerical gradient instead.
    data = np.array([[r[1], r[2], r[3]] for r in rows]) + 1
    workers = np.array([r[0] for r in rows])
    L, W = 5, d.n_raters
    x0 = np.random.default_rng(0).random(1 + L + 2 * W)
    res = minimize(NBT._compute_log_likelihood, x0, args=(data, workers, L, W, 1e-5), method="L-BFGS-B",
                   options={"maxiter": 400})
    skills = expit(res.x[1 + L + W:])
    assert kendalltau(expit(res.x[1:L + 1]), f.theta)[0] == pytest.approx(1.0)
    assert spearmanr(skills, f.eta)[0] > 0.6
    # Both put the random raters at the bottom.
    assert skills[kind > 0].mean() < 0.5 < skills[kind == 0].mean()
    assert f.eta[kind > 0].mean() < 0.6 < f.eta[kind == 0].mean()
