"""Rankings drawn from a known Plackett–Luce model (Gumbel-max trick), for tests, benchmarks and demos."""
from __future__ import annotations

import numpy as np

from .data import RankingData


def sample_pl(theta, m: int, rng: np.random.Generator) -> np.ndarray:
    """(m, n) rankings best-first from PL with log-worths theta: sort θ + Gumbel noise descending."""
    theta = np.asarray(theta, dtype=float)
    g = rng.gumbel(size=(m, len(theta)))
    return np.argsort(-(theta[None, :] + g), axis=1)


def crossed_design(n_items: int, raters_per_item: int, items_per_rater: int) -> tuple[np.ndarray, np.ndarray]:
    """(item, rater) of each of the n_items·raters_per_item ratings: each item by distinct raters, each rater on
    about `items_per_rater` items (slots are assigned so that consecutive slots of one item differ)."""
    m = n_items * raters_per_item
    items = np.repeat(np.arange(n_items), raters_per_item)
    slots = np.arange(m)
    n_raters = max(int(np.ceil(m / items_per_rater)), raters_per_item)
    raters = (slots % raters_per_item) * int(np.ceil(n_raters / raters_per_item)) + (slots // raters_per_item) // items_per_rater
    return items, np.unique(raters, return_inverse=True)[1].reshape(-1)


def simulate_study(theta, n_items: int, raters_per_item: int, items_per_rater: int, rng: np.random.Generator,
                   item_sd: float = 0.0, rater_sd: float = 0.0,
                   shown_random: bool = True) -> RankingData:
    """A crossed design like a real study: each item is ranked by `raters_per_item` distinct raters,
    each rater ranks `items_per_rater` items. `item_sd` and `rater_sd` add item- and rater-level variation of the worths (random effects)."""
    theta = np.asarray(theta, dtype=float)
    n = len(theta)
    items, raters = crossed_design(n_items, raters_per_item, items_per_rater)
    m = len(items)
    item_theta = theta[None, :] + item_sd * rng.standard_normal((n_items, n))
    rater_dev = rater_sd * rng.standard_normal((int(raters.max()) + 1, n))
    g = rng.gumbel(size=(m, n))
    rankings = np.argsort(-(item_theta[items] + rater_dev[raters] + g), axis=1)
    shown = np.array([rng.permutation(n) for _ in range(m)]) if shown_random else np.tile(np.arange(n), (m, 1))
    seconds = rng.lognormal(mean=np.log(40), sigma=0.4, size=m)
    return RankingData(rankings=rankings, raters=raters, items=items, n_systems=n, shown=shown, seconds=seconds)


def simulate_choices(theta, n_items: int, raters_per_item: int, items_per_rater: int, shown: int,
                     rng: np.random.Generator, item_sd: float = 0.0) -> dict:
    """A crossed design of choice tasks (pairwise: shown=2; best of N: shown=N): each task shows `shown` of the n
    systems, a random subset in random order, and the rater picks one by PL top-1 (Gumbel-max over the shown).
    Returns {"items", "raters" (m,), "shown" (m, shown) system indices, "pick" (m,) display index}."""
    theta = np.asarray(theta, dtype=float)
    n = len(theta)
    items, raters = crossed_design(n_items, raters_per_item, items_per_rater)
    m = len(items)
    item_theta = theta[None, :] + item_sd * rng.standard_normal((n_items, n))
    subsets = np.argsort(rng.random((m, n)), axis=1)[:, :shown]
    utility = np.take_along_axis(item_theta[items], subsets, axis=1) + rng.gumbel(size=(m, shown))
    return {"items": items, "raters": raters, "shown": subsets, "pick": np.argmax(utility, axis=1)}
