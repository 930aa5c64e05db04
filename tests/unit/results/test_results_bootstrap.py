"""Cluster bootstrap: resampling units, determinism, and coverage of the 95 % intervals."""
import time

import numpy as np
import pytest

from backend.results.aggregation import RankingData
from backend.results.aggregation import bootstrap as bs
from backend.results.aggregation import plackett_luce as pl
from backend.results.aggregation.counts import count_stats, patterns
from backend.results.aggregation.simulate import simulate_study

THETA = np.array([1.0, 0.5, 0.0, -0.2, -0.6, -1.2])
THETA = THETA - THETA.mean()


def _study(seed, n_items=40, **kw):
    return simulate_study(THETA, n_items=n_items, raters_per_item=3, items_per_rater=5, rng=np.random.default_rng(seed), **kw)


def test_weights_resample_whole_raters_and_items():
    d = _study(0)
    rng = np.random.default_rng(0)
    w = bs.resample_weights(d, 50, "raters", rng)              # (m, B)
    for b in range(50):
        for r in np.unique(d.raters):
            assert len(set(w[d.raters == r, b])) == 1           # all of a rater's rankings move together
    assert np.allclose(w.sum(axis=0) / d.m, 1, atol=0.6)
    w2 = bs.resample_weights(d, 20, "raters+items", rng)
    assert (w2 >= 0).all() and (w2 == np.round(w2)).all()
    w3 = bs.resample_weights(d, 20, "rankings", rng)
    assert np.allclose(w3.sum(axis=0), d.m)


def test_same_seed_same_intervals_and_point_estimate_inside():
    d = _study(1)
    a = bs.cluster_bootstrap(d, 200, seed=5)
    b = bs.cluster_bootstrap(d, 200, seed=5)
    for k in ("mean_rank", "theta", "win_rate", "p_first", "borda"):
        np.testing.assert_array_equal(np.nan_to_num(a.replicates[k]), np.nan_to_num(b.replicates[k]))
    fit = pl.fit(d)
    lo, hi = a.ci("theta")
    assert ((lo <= fit.theta) & (fit.theta <= hi)).all()
    p = patterns(d)
    mr = count_stats(p, p.counts)["mean_rank"]
    lo, hi = a.ci("mean_rank")
    assert ((lo <= mr) & (mr <= hi)).all()
    lo, hi = a.ci("win_rate")
    off = ~np.eye(6, dtype=bool)
    assert (lo[off] >= 0).all() and (hi[off] <= 1).all()


def test_progress_is_reported():
    d = _study(2, n_items=10)
    seen = []
    bs.cluster_bootstrap(d, 250, chunk=100, progress=lambda done, total: seen.append((done, total)))
    assert seen[-1][0] == seen[-1][1]
    assert [s[0] for s in seen] == sorted(s[0] for s in seen)


def test_partial_and_sparse_data_do_not_crash():
    d = RankingData.from_lists([[0, 1, 2], [2, 0], [1, 2], [0, 1]], raters=[0, 1, 1, 2], items=[0, 0, 1, 1], n_systems=4)
    res = bs.cluster_bootstrap(d, 100, seed=0)
    lo, hi = res.ci("mean_rank")
    assert np.isnan(lo[3]) and np.isnan(hi[3])               # never ranked: no interval, not a number
    assert np.isfinite(res.replicates["theta"][:, :3]).any()


def test_unknown_scheme():
    with pytest.raises(ValueError):
        bs.cluster_bootstrap(_study(0, n_items=5), 10, scheme="pairs")


@pytest.mark.slow
@pytest.mark.parametrize("item_sd, rater_sd, reps", [(0.0, 0.0, 100), (0.7, 0.7, 60)], ids=["iid", "rater+item-effects"])
def test_coverage_of_95_percent_intervals_is_near_nominal(item_sd, rater_sd, reps):
    """Rankings simulated from a known PL model (6 systems; 40 items x 3 raters, 5 items per rater), seeded
    repetitions of 400 resamples: the two-way intervals for the PL log-worths and the mean ranks cover the
    truth close to 95 % of the time. With rater and item random effects the target is the pooled-PL
    pseudo-truth, estimated from 60,000 rankings of the same process."""
    t0 = time.perf_counter()
    big = _study(1, n_items=20000, item_sd=item_sd, rater_sd=rater_sd)
    truth = {"theta": pl.fit(big).theta}
    p = patterns(big)
    truth["mean_rank"] = count_stats(p, p.counts)["mean_rank"]
    if item_sd == 0 and rater_sd == 0:
        np.testing.assert_allclose(truth["theta"], THETA, atol=0.03)
    covered = {"raters+items": {"theta": [], "mean_rank": []}, "pigeonhole": {"theta": []}}
    for rep in range(reps):
        d = _study(100 + rep, item_sd=item_sd, rater_sd=rater_sd)
        fit = pl.fit(d)
        for scheme, stats_ in covered.items():
            res = bs.cluster_bootstrap(d, 400, scheme=scheme, seed=rep, fit=fit)
            for k in stats_:
                lo, hi = res.ci(k)
                stats_[k].append(((lo <= truth[k]) & (truth[k] <= hi)).mean())
    cov = {s: {k: round(float(np.mean(v)), 3) for k, v in st.items()} for s, st in covered.items()}
    print(f"coverage ({item_sd=}, {rater_sd=}, {reps} reps): {cov} in {time.perf_counter() - t0:.1f} s")
    assert 0.85 <= cov["raters+items"]["theta"] <= 0.99
    assert 0.85 <= cov["raters+items"]["mean_rank"] <= 0.99
    assert cov["pigeonhole"]["theta"] >= cov["raters+items"]["theta"]   # the raw two-way bootstrap is conservative
