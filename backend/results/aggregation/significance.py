"""Tests with the item as the unit: Friedman over items, Nemenyi critical difference, Wilcoxon
signed-rank on per-item mean ranks with Holm correction.

Each item contributes one block: the mean rank of every system over that item's complete rankings.
Averaging over an item's raters first avoids pseudo-replication (k raters of one item are not k
independent observations of the systems).
"""
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass
class FriedmanResult:
    statistic: float
    df: int
    p_value: float
    n_blocks: int
    avg_ranks: np.ndarray     # average within-block rank of each system (1 = best), the CD diagram's axis
    cd: float                 # Nemenyi critical difference at `alpha`
    alpha: float
    q_alpha: float


def block_matrix(per_item: np.ndarray) -> np.ndarray:
    """Rows of per_item (n_items, n) with every system defined: the complete blocks."""
    per_item = np.asarray(per_item, dtype=float)
    return per_item[np.isfinite(per_item).all(axis=1)]


def friedman_statistic(blocks: np.ndarray) -> tuple[float, np.ndarray]:
    """χ²_F with the tie correction (as scipy.stats.friedmanchisquare) and average ranks."""
    N, k = blocks.shape
    r = stats.rankdata(blocks, axis=1)
    R = r.mean(axis=0)
    ties = 0.0
    for row in r:
        _, t = np.unique(row, return_counts=True)
        ties += (t ** 3 - t).sum()
    c = 1 - ties / (k * (k * k - 1) * N)
    chi2 = (12 * N / (k * (k + 1)) * np.sum(R ** 2) - 3 * N * (k + 1)) / c if c > 0 else 0.0
    return float(chi2), R


def nemenyi_q(k: int, alpha: float = 0.05) -> float:
    """q_α = studentized range quantile / √2 (Demšar 2006: 2.343, 2.569, 2.728, 2.850 for k = 3..6)."""
    if k < 2:
        return float("nan")
    return float(stats.studentized_range.ppf(1 - alpha, k, np.inf) / math.sqrt(2))


def friedman(per_item: np.ndarray, alpha: float = 0.05) -> FriedmanResult | None:
    """Friedman test over the complete blocks; None with fewer than 2 blocks or 2 systems."""
    blocks = block_matrix(per_item)
    N, k = blocks.shape if blocks.ndim == 2 else (0, 0)
    if N < 2 or k < 2:
        return None
    chi2, R = friedman_statistic(blocks)
    p = float(stats.chi2.sf(chi2, k - 1))
    q = nemenyi_q(k, alpha)
    cd = q * math.sqrt(k * (k + 1) / (6 * N))
    return FriedmanResult(statistic=chi2, df=k - 1, p_value=p, n_blocks=N, avg_ranks=R, cd=cd, alpha=alpha, q_alpha=q)


def holm(pvalues) -> np.ndarray:
    """Holm step-down adjusted p-values (NaN stays NaN)."""
    p = np.asarray(pvalues, dtype=float)
    out = np.full_like(p, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = len(ok)
    if m == 0:
        return out
    order = ok[np.argsort(p[ok], kind="stable")]
    running = 0.0
    for rank, idx in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[idx]))
        out[idx] = running
    return out


@dataclass
class PairTest:
    a: int
    b: int
    n_items: int          # items where both systems have a mean rank
    n_nonzero: int        # items with a non-zero difference (the ones the test uses)
    median_diff: float    # median of r̄_a − r̄_b (negative: a ranked better)
    a_better: int         # items where a had the better (lower) mean rank
    b_better: int
    statistic: float      # Wilcoxon T (NaN when no non-zero difference)
    p_value: float        # two-sided; 1.0 when every difference is zero
    p_holm: float = float("nan")


def wilcoxon_pairs(per_item: np.ndarray, pairs=None, alpha: float = 0.05) -> list[PairTest]:
    """Wilcoxon signed-rank over items of d_i = r̄_a,i − r̄_b,i for each pair (default: all pairs),
    Holm-adjusted across the pairs tested."""
    per_item = np.asarray(per_item, dtype=float)
    k = per_item.shape[1] if per_item.ndim == 2 else 0
    if pairs is None:
        pairs = list(itertools.combinations(range(k), 2))
    out = []
    for a, b in pairs:
        ok = np.isfinite(per_item[:, a]) & np.isfinite(per_item[:, b])
        d = per_item[ok, a] - per_item[ok, b]
        nz = d[d != 0]
        if len(d) == 0:
            out.append(PairTest(a, b, 0, 0, float("nan"), 0, 0, float("nan"), float("nan")))
            continue
        if len(nz) == 0:
            stat, p = float("nan"), 1.0
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = stats.wilcoxon(nz)
            stat, p = float(r.statistic), float(r.pvalue)
        out.append(PairTest(a, b, len(d), len(nz), float(np.median(d)), int((d < 0).sum()),
                            int((d > 0).sum()), stat, p))
    adj = holm([t.p_value for t in out])
    for t, q in zip(out, adj):
        t.p_holm = float(q)
    return out
