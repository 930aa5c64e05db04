"""Adaptive allocation: hand out next the items whose systems' intervals overlap most.

`overlap_scores(lo, hi)` scores each system by how much its worth interval overlaps the others' (the summed
length of the overlaps); `next_items(...)` ranks the open items by the summed score of the systems among their
candidates, most overlapping first, ties by the fewest ratings so far. This is uncertainty sampling in the spirit
of active ranking (ASAP, Mikhailiuk et al. 2021, gfxdisp/asap), simplified to whole items, since every item here
ranks the same systems unless candidates are missing or merged.

`simulate(...)` runs a study in rounds: after each round it refits PL with a bootstrap and either hands out the
most-overlapping items (adaptive) or items in a random order with the fewest ratings first (uniform); it
returns the final worths and interval widths, so the tests (tests/unit/results/test_results_adaptive.py) and
docs/results.md compare bias and width. It is simulation-only: the assignment code (backend/raters) still hands
out items uniformly. Chatbot Arena went back to uniform sampling because informed pairing biased its fit.
"""
from __future__ import annotations

import numpy as np

from . import bootstrap as bs
from . import plackett_luce as pl
from .data import RankingData
from .simulate import sample_pl


def overlap_scores(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) summed overlap length of each system's interval with every other system's (NaN intervals: 0)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    ok = np.isfinite(lo) & np.isfinite(hi)
    lo, hi = np.where(ok, lo, 0.0), np.where(ok, hi, 0.0)
    ov = np.clip(np.minimum(hi[:, None], hi[None, :]) - np.maximum(lo[:, None], lo[None, :]), 0.0, None)
    ov[~ok, :] = 0.0
    ov[:, ~ok] = 0.0
    np.fill_diagonal(ov, 0.0)
    return ov.sum(axis=1)


def next_items(item_systems, lo, hi, ratings_so_far, k: int) -> np.ndarray:
    """The k items to hand out next: item_systems (I, n) bool (the systems an item's candidates show),
    ratings_so_far (I,). Most-overlapping first; ties by fewest ratings, then by index."""
    score = np.asarray(item_systems, float) @ overlap_scores(lo, hi)
    order = np.lexsort((np.arange(len(score)), np.asarray(ratings_so_far), -score))
    return order[:k]


def simulate(theta, n_items: int, rounds: int, per_round: int, adaptive: bool, rng: np.random.Generator,
             subset: int | None = None, n_boot: int = 100, warmup: int = 1) -> dict:
    """A study in rounds. Each item shows `subset` of the n systems (default all: then adaptive sampling can
    only favour items by their rating count); each round hands out `per_round` ratings (one rater each)."""
    theta = np.asarray(theta, float)
    n = len(theta)
    subset = n if subset is None else subset
    item_sys = np.array([rng.choice(n, subset, replace=False) for _ in range(n_items)])
    members = np.zeros((n_items, n), dtype=bool)
    members[np.arange(n_items)[:, None], item_sys] = True
    rows, items, raters, counts = [], [], [], np.zeros(n_items, int)
    lo = hi = None
    rater = 0
    for rd in range(rounds):
        if adaptive and rd >= warmup and lo is not None:
            pick = next_items(members, lo, hi, counts, per_round)
        else:
            pick = np.lexsort((rng.random(n_items), counts))[:per_round]
        for i in pick:
            order = sample_pl(theta[item_sys[i]], 1, rng)[0]
            rows.append(item_sys[i][order])
            items.append(i)
            raters.append(rater)
            rater += 1
            counts[i] += 1
        d = RankingData(rankings=np.array(rows), raters=np.array(raters), items=np.array(items), n_systems=n,
                        n_items=n_items)
        f = pl.fit(d)
        res = bs.cluster_bootstrap(d, n_boot=n_boot, seed=int(rng.integers(1 << 30)), fit=f, scheme="items")
        lo_, hi_ = res.ci("theta")
        lo = np.full(n, np.nan)
        hi = np.full(n, np.nan)
        lo[f.systems], hi[f.systems] = lo_[f.systems], hi_[f.systems]
    theta_hat = np.full(n, np.nan)
    theta_hat[f.systems] = f.theta
    return {"theta": theta_hat, "lo": lo, "hi": hi, "counts": counts, "members": members,
            "system_ratings": members[np.array(items)].sum(axis=0)}
