"""Counting aggregates: rank histogram, mean rank, Borda, pairwise win rates.

Every statistic here is linear in per-ranking indicator features, so it is computed from the *distinct*
rankings (at most n! of them) and a weight per distinct ranking. The same code then serves the full data
(weights = multiplicities) and a whole block of bootstrap resamples at once (weights (B, U)) with a
single matrix product.

Ties (systems sharing one merged candidate's place, docs/results.md "Merged candidates"): the rank histogram
counts the shared rank (each tied system at the group's best place: 1, 2, 2, 4); mean rank, Borda and win
rates average over the orderings of the tie: the mid-rank (1, 2.5, 2.5, 4), half a point of Borda for each
system tied with, half a win each way in a tied pair (so W_ab + W_ba = 1 still holds).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from .data import RankingData, tie_ranks


@dataclass(frozen=True)
class Patterns:
    """Distinct ranking rows and their indicator features.

    rows     (U, L) distinct rankings (-1 padded)
    inverse  (m,) index of each ranking's row in `rows`
    counts   (U,) multiplicity of each row
    hist     (U, n*n) one-hot of (system j, position k): the shared position for tied systems
    pos      (U, n) 1-based position of each system (mid-rank when tied), 0 where not listed
    present  (U, n) 1 where listed
    points   (U, n) Borda points: number of listed systems ranked below j, ½ for each one tied with j
    wins     (U, n*n) wins[a*n+b] = 1 when a is listed above b, ½ when they are tied
    both     (U, n*n) 1 when a and b are both listed (a != b)
    ties     (U, L) bool or None: the rows' tie flags (RankingData.ties)
    """

    n: int
    rows: np.ndarray
    inverse: np.ndarray
    counts: np.ndarray
    hist: np.ndarray
    pos: np.ndarray
    present: np.ndarray
    points: np.ndarray
    wins: np.ndarray
    both: np.ndarray
    ties: np.ndarray | None = None
    _sp: dict = field(default_factory=dict, repr=False, compare=False)

    def rmul(self, w: np.ndarray, name: str) -> np.ndarray:
        """w (..., U) @ feature `name` (U, F), through a cached sparse transpose: these features are mostly
        zeros, and sparse products never start BLAS threads (which thrash on a busy machine)."""
        if name not in self._sp:
            self._sp[name] = sparse.csr_matrix(getattr(self, name).T)
        w = np.asarray(w, dtype=float)
        if w.ndim == 1:
            return self._sp[name] @ w
        return np.asarray(self._sp[name] @ w.T).T

    @property
    def U(self) -> int:
        return int(self.rows.shape[0])

    def pattern_weights(self, ranking_weights: np.ndarray) -> np.ndarray:
        """Sum per-ranking weights (m,) or (B, m) into per-pattern weights (U,) or (B, U)."""
        w = np.asarray(ranking_weights, dtype=float)
        if w.ndim == 1:
            return np.bincount(self.inverse, weights=w, minlength=self.U)
        return self.pattern_weights_T(w.T)

    def pattern_weights_T(self, w_mb: np.ndarray) -> np.ndarray:
        """Per-ranking weights laid out (m, B) -> per-pattern weights (B, U), via a sparse (U, m) sum."""
        if "sum" not in self._sp:
            m = len(self.inverse)
            self._sp["sum"] = sparse.csr_matrix((np.ones(m), (self.inverse, np.arange(m))), shape=(self.U, m))
        return np.asarray(self._sp["sum"] @ w_mb).T


def patterns(data: RankingData) -> Patterns:
    if "patterns" in data._cache:
        return data._cache["patterns"]
    n = data.n_systems
    L = data.rankings.shape[1]
    ties = None
    if data.m:
        # Distinct (ranking, tie flags) rows: the flags ride along as extra columns.
        key = data.rankings if data.ties is None else np.hstack([data.rankings, data.ties.astype(np.int64)])
        rows, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
        if data.ties is not None:
            rows, ties = rows[:, :L], rows[:, L:].astype(bool)
    else:
        rows = np.zeros((0, L), dtype=np.int64)
        inverse = np.zeros(0, dtype=np.int64)
        counts = np.zeros(0, dtype=np.int64)
    U = rows.shape[0]
    shared_col, mid_col = tie_ranks(rows, ties)
    pos = np.zeros((U, n))
    shared = np.zeros((U, n))
    r_idx, k_idx = np.nonzero(rows >= 0)
    pos[r_idx, rows[r_idx, k_idx]] = mid_col[r_idx, k_idx]
    shared[r_idx, rows[r_idx, k_idx]] = shared_col[r_idx, k_idx]
    present = (pos > 0).astype(float)
    length = present.sum(axis=1, keepdims=True)
    points = np.where(present > 0, length - pos, 0.0)
    hist = np.zeros((U, n * n))
    hist[r_idx, rows[r_idx, k_idx] * n + shared_col[r_idx, k_idx].astype(np.int64) - 1] = 1.0
    pa = pos[:, :, None]
    pb = pos[:, None, :]
    both = (present[:, :, None] * present[:, None, :]) * (1 - np.eye(n))[None]
    wins = both * ((pa < pb) + 0.5 * (pa == pb))
    p = Patterns(n=n, rows=rows, inverse=inverse, counts=counts.astype(float), hist=hist, pos=pos,
                 present=present, points=points, wins=wins.reshape(U, n * n), both=both.reshape(U, n * n), ties=ties)
    data._cache["patterns"] = p
    return p


def _div(num, den):
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


def count_stats(p: Patterns, w: np.ndarray) -> dict:
    """All counting statistics for pattern weights w (U,) or (B, U). Leading axis B is kept."""
    w = np.asarray(w, dtype=float)
    n = p.n
    lead = w.shape[:-1]
    appear = p.rmul(w, "present")
    hist = p.rmul(w, "hist").reshape(*lead, n, n)
    wins = p.rmul(w, "wins").reshape(*lead, n, n)
    # #(a and b both listed) = wins_ab + wins_ba (ties count ½ each way): one sparse product fewer.
    both = wins + np.swapaxes(wins, -1, -2)
    points = p.rmul(w, "points")
    return {
        "appearances": appear,
        "hist_counts": hist,
        "hist_share": _div(hist, appear[..., :, None]),
        "mean_rank": _div(p.rmul(w, "pos"), appear),
        "borda": points,
        "borda_mean": _div(points, appear),
        "wins": wins,
        "pairs": both,
        "win_rate": _div(wins, both),
    }


def per_item_mean_ranks(data: RankingData, mask=None) -> tuple[np.ndarray, np.ndarray]:
    """(n_items, n) mean rank of each system over the rankings of each item (NaN where unseen) and the
    (n_items,) number of rankings per item. `mask` selects rankings (e.g. complete ones only)."""
    mask = np.ones(data.m, dtype=bool) if mask is None else np.asarray(mask)
    pos = np.nan_to_num(data.positions[mask])
    pres = data.present[mask].astype(float)
    items = data.items[mask]
    sums = np.zeros((data.n_items, data.n_systems))
    cnt = np.zeros((data.n_items, data.n_systems))
    np.add.at(sums, items, pos)
    np.add.at(cnt, items, pres)
    per_item = np.bincount(items, minlength=data.n_items)
    return _div(sums, cnt), per_item
