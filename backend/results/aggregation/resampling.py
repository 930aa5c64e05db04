"""The cluster bootstrap of bootstrap.py for statistics of weighted observations other than rankings.

Pairwise comparisons, best-of-N choices and the fits of several criteria are each a statistic of per-row
weights, every row tagged with its rater and item. `replicates` draws the resample weights with
`bootstrap.resample_weights` (raters and items resampled as in the ranking bootstrap) and, for the default
"raters+items" scheme, applies the same two-way moment correction (V_raters + V_items − V_rows, never below
the larger one-way variance nor above the pigeonhole one), so every protocol's intervals mean the same thing.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .bootstrap import SCHEMES, percentile_ci, resample_weights, two_way_correction


@dataclass(frozen=True)
class Units:
    """The rater and item of each observation row (the resampling clusters)."""

    raters: np.ndarray
    items: np.ndarray
    n_raters: int
    n_items: int

    @property
    def m(self) -> int:
        return len(self.raters)


def units(raters, items) -> Units:
    r = np.asarray(raters, dtype=np.int64).reshape(-1)
    i = np.asarray(items, dtype=np.int64).reshape(-1)
    if r.shape != i.shape:
        raise ValueError(f"raters and items need one entry per row; got {r.shape} and {i.shape}")
    return Units(raters=r, items=i, n_raters=int(r.max() + 1) if r.size else 0,
                 n_items=int(i.max() + 1) if i.size else 0)


Statistic = Callable[[np.ndarray], dict]


def _draw(u: Units, statistic: Statistic, B: int, scheme: str, rng, chunk: int) -> dict:
    out: dict = {}
    done = 0
    while done < B:
        b = min(chunk, B - done)
        w = resample_weights(u, b, "rankings" if scheme == "rows" else scheme, rng).T   # (b, m)
        for k, v in statistic(w).items():
            out.setdefault(k, []).append(np.asarray(v, dtype=float))
        done += b
    return {k: np.concatenate(v, axis=0) for k, v in out.items()}


def replicates(u: Units, statistic: Statistic, point: dict, n_boot: int = 1000, scheme: str = "raters+items",
               seed: int = 0, chunk: int = 200, n_correction: int | None = None) -> dict:
    """{name: (n_boot, ...) replicates} of `statistic(weights (b, m)) -> {name: (b, ...)}`, NaN where a
    resample leaves a value undefined. `point` holds the full-data values (the centre of the two-way
    rescaling); "rankings" resamples whole rows as if independent."""
    if scheme not in SCHEMES:
        raise ValueError(f"unknown bootstrap scheme {scheme!r}; use one of {SCHEMES}")
    if u.m == 0 or n_boot <= 0:
        return {}
    rng = np.random.default_rng(seed)
    main = "pigeonhole" if scheme == "raters+items" else scheme
    reps = _draw(u, statistic, n_boot, main, rng, chunk)
    if scheme != "raters+items":
        return reps
    n_corr = min(n_boot, max(200, n_boot // 4)) if n_correction is None else n_correction
    if n_corr <= 0:
        return reps
    one_way = {s: _draw(u, statistic, n_corr, s, rng, chunk) for s in ("raters", "items", "rankings")}
    for k, rep in reps.items():
        reps[k], _ = two_way_correction(rep, {s: one_way[s][k] for s in one_way}, point[k])
    return reps


def interval(rep: np.ndarray | None, level: float = 0.95, min_share: float = 0.9):
    """Percentile interval (lo, hi) of replicates, as bootstrap.percentile_ci; (None, None) without them."""
    if rep is None:
        return None, None
    return percentile_ci(rep, level, min_share)
