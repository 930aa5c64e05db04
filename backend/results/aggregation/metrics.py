"""Human vs automatic metric: Kendall's τ_b between the human ordering and a metric's ordering,
per item (averaged over items) and per system."""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

from .agreement import tau_b_rows


@dataclass
class MetricAgreement:
    metric: str
    higher_is_better: bool
    item_tau_mean: float      # mean over items of τ_b(human per-item order, metric order)
    item_tau_n: int           # items where τ was defined (≥ 2 systems with both, not all tied)
    item_tau_ci: tuple        # normal-approximation 95 % interval of the mean over items
    system_tau: float         # τ_b(human system order, metric's system-level order)
    system_p: float
    system_n: int             # systems with both a human and a metric value
    metric_system_values: np.ndarray  # (n,) metric value per system used at system level (NaN: none)


def metric_agreement(metric: str, human_item: np.ndarray, human_system: np.ndarray, metric_item: np.ndarray,
                     higher_is_better: bool = True, metric_system: np.ndarray | None = None) -> MetricAgreement:
    """human_item (n_items, n) per-item mean rank (lower = better, NaN: not ranked);
    human_system (n,) system-level human score where lower = better (mean rank, or −PL worth);
    metric_item (n_items, n) metric values (NaN: missing); metric_system (n,) optional system-level
    values (e.g. FID, which has no per-item value) — when absent the mean of metric_item over items is used."""
    hi = np.asarray(human_item, float)
    mi = np.asarray(metric_item, float)
    sign = 1.0 if higher_is_better else -1.0
    # Human "goodness" = −rank; metric goodness = ±value. τ between goodness vectors, over common systems.
    taus = []
    for i in range(hi.shape[0]):
        ok = np.isfinite(hi[i]) & np.isfinite(mi[i])
        if ok.sum() >= 2:
            t = tau_b_rows(-hi[i, ok][None], sign * mi[i, ok][None])[0]
            if np.isfinite(t):
                taus.append(t)
    taus = np.asarray(taus)
    mean = float(taus.mean()) if len(taus) else float("nan")
    if len(taus) >= 2:
        half = 1.96 * taus.std(ddof=1) / np.sqrt(len(taus))
        ci = (mean - half, mean + half)
    else:
        ci = (float("nan"), float("nan"))
    if metric_system is None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            ms = np.nanmean(mi, axis=0) if mi.size else np.full(len(human_system), np.nan)
    else:
        ms = np.asarray(metric_system, float)
        if mi.size:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                fallback = np.nanmean(mi, axis=0)
            ms = np.where(np.isfinite(ms), ms, fallback)
    hs = np.asarray(human_system, float)
    ok = np.isfinite(hs) & np.isfinite(ms)
    st, sp = float("nan"), float("nan")
    if ok.sum() >= 2:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = stats.kendalltau(-hs[ok], sign * ms[ok])
        st, sp = float(r.statistic), float(r.pvalue)
    return MetricAgreement(metric=metric, higher_is_better=higher_is_better, item_tau_mean=mean,
                           item_tau_n=len(taus), item_tau_ci=ci, system_tau=st, system_p=sp,
                           system_n=int(ok.sum()), metric_system_values=ms)
