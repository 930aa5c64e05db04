"""Do two sets of system worths agree? Per-criterion questions side by side, and mixed designs.

A worth model is one protocol's fit as a statistic of per-row weights (`pairwise.point_and_statistic`,
`best_of_n.point_and_statistic`, `ranking_model` here), its rows tagged with rater and item. Several models
are resampled *together*: their rows are concatenated into one set of clusters and every resample weights a
rater and an item the same in every model, so

- per-criterion: the criteria of one task (same rater, same item) move together, and the interval of their
  correlation reflects the dependence between the answers to the two questions;
- mixed designs (`Study.compare_with`): the two studies' raters are different clusters, their items are the
  same (matched by external id) and resampled jointly, as a paired design.

Agreement is Kendall's τ_b and Spearman's ρ between the two worth vectors over the systems both fitted, with
percentile intervals from the cluster bootstrap (resampling.replicates).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy import stats

from . import choice_sets, resampling
from . import plackett_luce as pl
from .counts import count_stats, patterns
from .data import RankingData


@dataclass
class WorthModel:
    """One fit as a statistic: stat(weights (B, m)) -> {"theta": (B, n), ...}; point: the full-data values."""

    raters: np.ndarray
    items: np.ndarray
    stat: object
    point: dict


def ranking_model(data: RankingData) -> WorthModel:
    """The Plackett–Luce fit of rankings (as plackett_luce.fit and the ranking bootstrap) as a WorthModel."""
    n = data.n_systems
    f = pl.fit(data) if data.m else None
    p = patterns(data)
    d = choice_sets.solver_design(p, f.systems) if f is not None else None

    def stat(w: np.ndarray) -> dict:
        B = w.shape[0]
        theta = np.full((B, n), np.nan)
        if f is not None:
            wp = p.pattern_weights_T(w.T)
            wins = count_stats(p, wp)["wins"][:, f.systems][:, :, f.systems]
            alpha = np.where(pl.strongly_connected(wins), f.alpha, max(f.alpha, pl.DEFAULT_SPARSE_ALPHA))
            th, ok = choice_sets.solve(d, wp, initial=f.theta, alpha=alpha)
            absent = (wp @ p.present)[:, f.systems] <= 0
            theta[:, f.systems] = np.where(absent | ~ok[:, None], np.nan, th)
        return {"theta": theta}

    point = {"theta": np.full(n, np.nan)}
    if f is not None:
        point["theta"][f.systems] = f.theta
    return WorthModel(raters=data.raters, items=data.items, stat=stat, point=point)


def rank_correlation(a, b) -> tuple[float, float, int]:
    """(Kendall τ_b, Spearman ρ, systems compared) between two worth vectors over their common finite entries;
    NaN with fewer than three systems or a constant vector."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.ptp(a[ok]) == 0 or np.ptp(b[ok]) == 0:
        return float("nan"), float("nan"), int(ok.sum())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(stats.kendalltau(a[ok], b[ok]).statistic), float(stats.spearmanr(a[ok], b[ok]).statistic), int(ok.sum())


def _joint(models: dict, align: dict):
    """Concatenate the models' rows; the statistic splits the weights back and aligns every theta to the
    common system list (align[key]: index of each common system in that model's theta, -1 when absent)."""
    keys = list(models)
    sizes = [len(models[k].raters) for k in keys]
    bounds = np.cumsum([0] + sizes)
    raters = np.concatenate([models[k].raters for k in keys]) if keys else np.zeros(0, np.int64)
    items = np.concatenate([models[k].items for k in keys]) if keys else np.zeros(0, np.int64)

    def aligned(theta, key):
        idx = np.asarray(align[key])
        out = np.full(theta.shape[:-1] + (len(idx),), np.nan)
        ok = idx >= 0
        out[..., ok] = theta[..., idx[ok]]
        return out

    def stat(w):
        thetas = {k: aligned(models[k].stat(w[:, bounds[i]:bounds[i + 1]])["theta"], k) for i, k in enumerate(keys)}
        out = {f"theta:{k}": v for k, v in thetas.items()}
        for a, b in combinations(keys, 2):
            tr = np.array([rank_correlation(x, y)[:2] for x, y in zip(thetas[a], thetas[b])]).reshape(-1, 2)
            out[f"tau:{a}|{b}"], out[f"rho:{a}|{b}"] = tr[:, 0], tr[:, 1]
        return out

    point = {f"theta:{k}": aligned(models[k].point["theta"], k) for k in keys}
    for a, b in combinations(keys, 2):
        t, r, _ = rank_correlation(point[f"theta:{a}"], point[f"theta:{b}"])
        point[f"tau:{a}|{b}"], point[f"rho:{a}|{b}"] = np.float64(t), np.float64(r)
    return resampling.units(raters, items), stat, point


def compare(models: dict, align: dict, labels: list, n_boot: int = 1000, scheme: str = "raters+items",
            seed: int = 0, level: float = 0.95) -> dict:
    """Worths of every model side by side over the common systems `labels`, and τ_b / ρ for every pair of
    models with bootstrap intervals. models: {key: WorthModel}; align: {key: [index in that model's theta of
    each common system, or -1]}; the rater and item indices must already name the shared clusters."""
    u, stat, point = _joint(models, align)
    reps = resampling.replicates(u, stat, point, n_boot=n_boot, scheme=scheme, seed=seed) if u.m else {}
    keys = list(models)
    table = []
    for j, name in enumerate(labels):
        row = {"system": j, "label": name}
        for k in keys:
            lo, hi = resampling.interval(reps.get(f"theta:{k}"), level)
            row[k] = {"theta": point[f"theta:{k}"][j], "ci": [None, None] if lo is None else [lo[j], hi[j]]}
        table.append(row)
    pairs = []
    for a, b in combinations(keys, 2):
        entry = {"a": a, "b": b, "n_systems": rank_correlation(point[f"theta:{a}"], point[f"theta:{b}"])[2]}
        for m in ("tau", "rho"):
            name = f"{m}:{a}|{b}"
            lo, hi = resampling.interval(reps.get(name), level)
            entry[m] = float(point[name])
            entry[m + "_ci"] = [None, None] if lo is None else [float(lo), float(hi)]
        pairs.append(entry)
    return {"keys": keys, "labels": list(labels), "systems": table, "pairs": pairs,
            "bootstrap": {"n_boot": n_boot if u.m else 0, "scheme": scheme, "level": level, "seed": seed}}
