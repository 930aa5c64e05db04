"""Rater agreement and rater quality: Kendall's W, leave-one-out agreement with the consensus,
time per task, position bias."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from .data import RankingData


def _tie_sum(ranks: np.ndarray) -> np.ndarray:
    """Σ (t³ − t) over tie groups, per row; 0 for rows that are permutations of 1..n."""
    m, n = ranks.shape
    srt = np.sort(ranks, axis=1)
    perm = np.all(srt == np.arange(1, n + 1)[None], axis=1)
    out = np.zeros(m)
    for r in np.flatnonzero(~perm):
        _, t = np.unique(srt[r], return_counts=True)
        out[r] = float((t ** 3 - t).sum())
    return out


def kendalls_w(ranks: np.ndarray) -> float:
    """Kendall's W for ranks (m judges, n objects), ranks 1..n per row (ties as mid-ranks).
    W = 12 S / (m²(n³ − n) − m Σ T); NaN with fewer than 2 judges or 2 objects, or when every
    judge ties everything."""
    ranks = np.asarray(ranks, dtype=float)
    if ranks.ndim != 2:
        return float("nan")
    m, n = ranks.shape
    if m < 2 or n < 2:
        return float("nan")
    R = ranks.sum(axis=0)
    S = float(((R - R.mean()) ** 2).sum())
    T = float(_tie_sum(ranks).sum())
    den = m * m * (n ** 3 - n) - m * T
    return float(12 * S / den) if den > 0 else float("nan")


def kendalls_w_groups(ranks: np.ndarray, groups: np.ndarray, n_groups: int) -> np.ndarray:
    """Kendall's W within each group of rows (e.g. the raters of one item), vectorised; NaN for groups
    with fewer than 2 rows."""
    ranks = np.asarray(ranks, dtype=float)
    m, n = ranks.shape
    out = np.full(n_groups, np.nan)
    if m == 0 or n < 2:
        return out
    R = np.zeros((n_groups, n))
    np.add.at(R, groups, ranks)
    cnt = np.bincount(groups, minlength=n_groups).astype(float)
    T = np.bincount(groups, weights=_tie_sum(ranks), minlength=n_groups)
    S = ((R - R.mean(axis=1, keepdims=True)) ** 2).sum(axis=1)
    den = cnt ** 2 * (n ** 3 - n) - cnt * T
    ok = (cnt >= 2) & (den > 0)
    out[ok] = 12 * S[ok] / den[ok]
    return out


@dataclass
class WResult:
    overall: float            # W over all complete rankings, each ranking a judge
    chi2: float               # m (n − 1) W
    p_value: float
    n_rankings: int
    per_item: np.ndarray      # (n_items,) W over each item's complete rankings (NaN: fewer than 2)
    raters_per_item: np.ndarray
    mean_item_w: float        # mean of the defined per-item W
    n_items_w: int
    chance_item_w: float      # E[W] under random rankings for the typical item: 1/k


def agreement_w(data: RankingData, systems: np.ndarray) -> WResult | None:
    """Kendall's W over complete rankings (rankings listing every system in `systems`)."""
    systems = np.asarray(systems)
    n = len(systems)
    if n < 2:
        return None
    mask = data.complete_mask(systems)
    ranks_all = data.positions[mask][:, systems]
    # Re-rank within the systems (identity for complete rankings of exactly these systems).
    ranks_all = stats.rankdata(ranks_all, axis=1) if len(ranks_all) else ranks_all
    m = int(mask.sum())
    w = kendalls_w(ranks_all) if m >= 2 else float("nan")
    chi2 = m * (n - 1) * w if np.isfinite(w) else float("nan")
    p = float(stats.chi2.sf(chi2, n - 1)) if np.isfinite(chi2) else float("nan")
    items = data.items[mask]
    counts = np.bincount(items, minlength=data.n_items)
    per = kendalls_w_groups(ranks_all, items, data.n_items)
    ok = np.isfinite(per)
    k_typ = float(np.median(counts[counts >= 2])) if (counts >= 2).any() else float("nan")
    return WResult(overall=w, chi2=chi2, p_value=p, n_rankings=m, per_item=per, raters_per_item=counts,
                   mean_item_w=float(per[ok].mean()) if ok.any() else float("nan"), n_items_w=int(ok.sum()),
                   chance_item_w=1 / k_typ if np.isfinite(k_typ) and k_typ > 0 else float("nan"))


def tau_b_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Kendall's τ_b between matching rows of x and y (r, n), vectorised; NaN where undefined."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    iu = np.triu_indices(x.shape[1], 1)
    sx = np.sign(x[:, :, None] - x[:, None, :])[:, iu[0], iu[1]]
    sy = np.sign(y[:, :, None] - y[:, None, :])[:, iu[0], iu[1]]
    num = (sx * sy).sum(axis=1)
    den = np.sqrt((sx ** 2).sum(axis=1) * (sy ** 2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


@dataclass
class RaterAgreement:
    tau_per_ranking: np.ndarray   # (m,) τ_b with the leave-one-out item consensus (NaN: not computable)
    rater_tau: np.ndarray         # (n_raters,) mean τ over the rater's rankings
    rater_n: np.ndarray           # rankings that entered rater_tau
    rater_rankings: np.ndarray    # accepted rankings per rater
    rater_median_seconds: np.ndarray
    rater_time_z: np.ndarray      # z-score of the rater's median log-time against all tasks


def rater_agreement(data: RankingData, systems: np.ndarray) -> RaterAgreement:
    """Each complete ranking against the mean ranks of the *other* complete rankings of its item."""
    systems = np.asarray(systems)
    mask = data.complete_mask(systems) if len(systems) >= 2 else np.zeros(data.m, bool)
    tau = np.full(data.m, np.nan)
    if mask.any():
        ranks = data.positions[:, systems]
        ranks = np.where(mask[:, None], ranks, 0.0)
        items = data.items
        sums = np.zeros((data.n_items, len(systems)))
        np.add.at(sums, items[mask], ranks[mask])
        cnt = np.bincount(items[mask], minlength=data.n_items).astype(float)
        idx = np.flatnonzero(mask & (cnt[items] >= 2))
        if len(idx):
            loo = (sums[items[idx]] - ranks[idx]) / (cnt[items[idx]] - 1)[:, None]
            tau[idx] = tau_b_rows(ranks[idx], loo)
    R = data.n_raters
    ok = np.isfinite(tau)
    tsum = np.bincount(data.raters[ok], weights=tau[ok], minlength=R)
    tn = np.bincount(data.raters[ok], minlength=R)
    with np.errstate(invalid="ignore", divide="ignore"):
        rater_tau = np.where(tn > 0, tsum / np.maximum(tn, 1), np.nan)
    med = np.full(R, np.nan)
    z = np.full(R, np.nan)
    if data.seconds is not None:
        sec = data.seconds
        good = np.isfinite(sec) & (sec > 0)
        if good.any():
            logs = np.log(sec[good])
            mu, sd = logs.mean(), logs.std()
            for r in np.unique(data.raters[good]):
                s = sec[good & (data.raters == r)]
                med[r] = float(np.median(s))
                if sd > 0:
                    z[r] = float((np.log(med[r]) - mu) / sd)
    return RaterAgreement(tau_per_ranking=tau, rater_tau=rater_tau, rater_n=tn,
                          rater_rankings=np.bincount(data.raters, minlength=R), rater_median_seconds=med,
                          rater_time_z=z)


@dataclass
class PositionBias:
    n_rankings: int
    n_positions: int
    first_share: np.ndarray   # (L,) share of rankings whose winner was shown at display index k
    mean_rank: np.ndarray     # (L,) mean rank given to the candidate shown at display index k
    expected_first: float     # 1/L under no bias
    chi2: float               # goodness of fit of first-place counts to uniform
    p_value: float


def position_bias(data: RankingData) -> PositionBias | None:
    """Uses complete rankings whose shown order has the modal length (display indices comparable).

    The rank is the candidate's place among the candidates shown (1..L). A merged candidate stands for several
    tied systems; `shown` names one of them (its own system), and its place counts once."""
    if data.shown is None or data.m == 0:
        return None
    shown = data.shown
    L_shown = (shown >= 0).sum(axis=1)
    if not len(L_shown):
        return None
    L = int(np.bincount(L_shown).argmax())
    n_groups = data.lengths - (0 if data.ties is None else data.ties.sum(axis=1))
    mask = (L_shown == L) & (n_groups == L)
    if L < 2 or not mask.any():
        return None
    sh = shown[mask][:, :L]
    placed = np.take_along_axis(data.shared_positions[mask], np.maximum(sh, 0), axis=1)
    keep = np.isfinite(placed).all(axis=1)            # every shown candidate is in the ranking
    if not keep.any():
        return None
    placed = placed[keep]
    # (r, L): rank given to the candidate at display k, among the shown candidates
    rank_at = 1.0 + (placed[:, None, :] < placed[:, :, None]).sum(axis=2)
    first = (rank_at == 1).sum(axis=0)
    m = int(keep.sum())
    chi = stats.chisquare(first) if m >= 1 else None
    return PositionBias(n_rankings=m, n_positions=L, first_share=first / m, mean_rank=rank_at.mean(axis=0),
                        expected_first=1 / L, chi2=float(chi.statistic) if chi is not None else float("nan"),
                        p_value=float(chi.pvalue) if chi is not None else float("nan"))
