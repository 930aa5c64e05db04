"""Adaptive allocation (simulation-only): the selection rule, and adaptive vs uniform on simulated studies."""
import numpy as np

from backend.results.aggregation import adaptive as ad


def test_overlap_and_next_items():
    lo, hi = np.array([0.0, 0.4, 0.5, 2.0]), np.array([1.0, 1.2, 0.9, 3.0])
    s = ad.overlap_scores(lo, hi)
    np.testing.assert_allclose(s, [1.0, 1.0, 0.8, 0.0])
    members = np.array([[1, 1, 0, 0], [0, 0, 1, 1], [0, 1, 1, 0], [1, 0, 0, 1]], bool)
    assert ad.next_items(members, lo, hi, np.zeros(4), 2).tolist() == [0, 2]
    # Ties go to the item with the fewest ratings.
    assert ad.next_items(np.ones((3, 4), bool), lo, hi, np.array([5, 1, 3]), 3).tolist() == [1, 2, 0]
    assert ad.overlap_scores(np.array([np.nan, 0.0]), np.array([np.nan, 1.0])).tolist() == [0.0, 0.0]


def test_adaptive_narrows_the_close_systems_and_widens_the_clear_ones():
    theta = np.array([1.0, 0.2, 0.1, 0.0, -0.1, -1.2])
    theta = theta - theta.mean()
    out = {}
    for mode in (True, False):
        runs = [ad.simulate(theta, n_items=60, rounds=6, per_round=30, adaptive=mode, rng=np.random.default_rng(s),
                            subset=3, n_boot=60) for s in range(8)]
        out[mode] = {"width": np.mean([(r["hi"] - r["lo"]) / 2 for r in runs], axis=0),
                     "ratings": np.mean([r["system_ratings"] for r in runs], axis=0),
                     "err": np.mean([r["theta"] - theta for r in runs], axis=0)}
    middle, ends = [1, 2, 3, 4], [0, 5]
    a, u = out[True], out[False]
    assert a["ratings"][middle].mean() > 1.1 * u["ratings"][middle].mean()
    assert a["width"][middle].mean() < u["width"][middle].mean()
    assert a["width"][ends].mean() > u["width"][ends].mean()
    assert np.isfinite(a["err"]).all() and np.isfinite(u["err"]).all()
