"""Simulated crowds for the rater-aware fit, the planner and the allocation tests: known worths, a share of
raters answering at random (uniformly, or keeping to the display order), display orders randomised per task
or fixed per item (as in legacy MTurk batches, where every assignment of a HIT shows the same order)."""
from __future__ import annotations

import numpy as np

from .data import RankingData
from .simulate import crossed_design


def crowd_study(theta, n_items: int, raters_per_item: int, items_per_rater: int, rng: np.random.Generator,
                random_share: float = 0.0, biased_share: float = 0.0, bias_strength: float = 2.0,
                order: str = "task", item_sd: float = 0.0, fixed_order=None) -> tuple[RankingData, np.ndarray]:
    """A crossed design (as simulate.simulate_study) whose raters are of three kinds: informative (PL over
    θ, plus item effects of sd `item_sd`), random (uniform over orderings: `random_share` of the raters) and
    position-biased random (PL over the display positions with log-worths −bias_strength·position:
    `biased_share`). order = "task" (a fresh random display order per task), "item" (one per item) or "fixed"
    (`fixed_order`, default system order, for every task).
    Returns (data, kind) with kind per rater: 0 informative, 1 random, 2 position-biased."""
    theta = np.asarray(theta, dtype=float)
    n = len(theta)
    items, raters = crossed_design(n_items, raters_per_item, items_per_rater)
    m = len(items)
    R = int(raters.max()) + 1
    kind = np.zeros(R, dtype=np.int64)
    perm = rng.permutation(R)
    n_rand, n_bias = round(random_share * R), round(biased_share * R)
    kind[perm[:n_rand]] = 1
    kind[perm[n_rand:n_rand + n_bias]] = 2
    if order == "item":
        item_order = np.array([rng.permutation(n) for _ in range(n_items)])
        shown = item_order[items]
    elif order == "fixed":   # one order for every task (a batch file that never shuffled its columns)
        shown = np.tile(np.arange(n) if fixed_order is None else np.asarray(fixed_order), (m, 1))
    else:
        shown = np.array([rng.permutation(n) for _ in range(m)])
    util = theta[None, :] + item_sd * rng.standard_normal((n_items, n))[items]
    g = rng.gumbel(size=(m, n))
    good = np.argsort(-(util + g), axis=1)
    # Random raters: uniform orderings of the shown candidates; biased ones: PL over display positions.
    uni = np.argsort(rng.random((m, n)), axis=1)
    pos_pref = np.argsort(-(-bias_strength * np.arange(n)[None, :] + rng.gumbel(size=(m, n))), axis=1)
    biased = np.take_along_axis(shown, pos_pref, axis=1)
    kr = kind[raters]
    rankings = np.where((kr == 0)[:, None], good, np.where((kr == 1)[:, None], uni, biased))
    seconds = rng.lognormal(mean=np.log(40), sigma=0.4, size=m)
    return RankingData(rankings=rankings, raters=raters, items=items, n_systems=n, shown=shown, seconds=seconds), kind
