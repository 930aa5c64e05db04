"""Cluster bootstrap over raters and items — never over the pairs broken out of one ranking.

Schemes
- "raters+items" (default, two-way): the pigeonhole bootstrap for crossed designs (Owen 2007): raters and
  items are resampled independently with replacement and a ranking by rater r of item i gets weight
  c_r · d_i (c, d: multinomial resample counts). That carries both sources of dependence (a rater's taste
  across items, an item's difficulty across raters) but counts the residual noise twice, so its raw
  intervals are conservative (~99 % for a nominal 95 %). We rescale each statistic's replicates about the
  point estimate so their variance is the two-way moment estimate V_raters + V_items − V_rankings
  (never below the larger one-way variance nor above the pigeonhole one), from three smaller one-way
  bootstraps. Simulated coverage is then close to nominal with and without rater/item effects (docs/results.md).
- "pigeonhole": the raw, conservative two-way intervals.
- "raters" / "items": one-way cluster bootstrap over that unit only.
- "rankings": whole rankings resampled as if independent (ignores clustering; for comparison).

Speed: every counting statistic is linear in per-ranking features, so a block of resamples is a weight
matrix (B, distinct rankings) times a feature matrix; the PL refits of a block run together, warm-started
from the full-data fit, as a batched Newton solve over the distinct choice sets (`choice_sets`; the same
fixed point as choix's I-LSR), or with `plackett_luce.ilsr_batched` when there are too many choice sets.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from . import choice_sets
from . import plackett_luce as pl
from .counts import count_stats, patterns
from .data import RankingData

SCHEMES = ("raters+items", "pigeonhole", "raters", "items", "rankings")
STATS = ("mean_rank", "borda", "borda_mean", "win_rate", "hist_share", "theta", "p_first")


def percentile_ci(rep: np.ndarray, level: float, min_share: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval (lo, hi) over resamples `rep` (B, ...), NaN where a resample leaves it undefined;
    NaN too where fewer than `min_share` of the resamples define it."""
    shape = rep.shape[1:]
    if rep.shape[0] == 0:
        return np.full(shape, np.nan), np.full(shape, np.nan)
    a = (1 - level) / 2
    share = np.isfinite(rep).mean(axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanpercentile(rep, [100 * a, 100 * (1 - a)], axis=0)
    bad = share < min_share
    return np.where(bad, np.nan, lo), np.where(bad, np.nan, hi)


@dataclass
class BootstrapResult:
    n_boot: int
    scheme: str
    level: float
    seed: int
    replicates: dict = field(default_factory=dict)   # name -> (B, ...) arrays, NaN where undefined
    scale: dict = field(default_factory=dict)        # name -> two-way rescaling factor applied ("raters+items")
    n_with_prior: int = 0                            # resamples whose PL fit needed the sparse prior
    n_empty: int = 0                                 # resamples that drew no ranking at all

    def ci(self, name: str, min_share: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
        """Percentile interval (lo, hi) for a statistic; NaN where fewer than `min_share` of the
        resamples define it."""
        return percentile_ci(self.replicates[name], self.level, min_share)


def _unit_counts(ids: np.ndarray, size: int, B: int, rng) -> np.ndarray:
    """(size, B) resample counts for the units present in `ids` (absent units keep 0): each column is a
    multinomial draw of len(present) units with equal probability."""
    present = np.unique(ids)
    out = np.zeros((size, B))
    K = len(present)
    if K:
        draws = rng.integers(0, K, size=(B, K)) + K * np.arange(B)[:, None]
        out[present] = np.bincount(draws.ravel(), minlength=B * K).reshape(B, K).T
    return out


def resample_weights(data: RankingData, B: int, scheme: str, rng) -> np.ndarray:
    """(m, B) per-ranking bootstrap weights (one column per resample)."""
    if scheme == "rankings":
        return _unit_counts(np.arange(data.m), data.m, B, rng)
    w = np.ones((data.m, B))
    if scheme in ("raters", "pigeonhole", "raters+items"):
        w *= _unit_counts(data.raters, data.n_raters, B, rng)[data.raters]
    if scheme in ("items", "pigeonhole", "raters+items"):
        w *= _unit_counts(data.items, data.n_items, B, rng)[data.items]
    return w


def _run(data, p, fit, design, B, scheme, rng, chunk, sparse_alpha, tick, res):
    n = data.n_systems
    reps = {k: [] for k in STATS}
    done = 0
    while done < B:
        b = min(chunk, B - done)
        wp = p.pattern_weights_T(resample_weights(data, b, scheme, rng))
        empty = wp.sum(axis=1) <= 0
        res.n_empty += int(empty.sum())
        s = count_stats(p, wp)
        for k in ("mean_rank", "borda", "borda_mean", "win_rate", "hist_share"):
            v = s[k].copy()
            v[empty] = np.nan
            reps[k].append(v)
        if design is not None:
            sysidx = fit.systems
            wins = s["wins"][:, sysidx][:, :, sysidx]
            connected = pl.strongly_connected(wins)
            alpha = np.where(connected, fit.alpha, max(fit.alpha, sparse_alpha))
            res.n_with_prior += int((~connected & ~empty).sum())
            theta_c, _ = choice_sets.solve(design, wp, initial=fit.theta, alpha=alpha)
            absent = s["appearances"][:, sysidx] <= 0
            e = np.exp(theta_c - theta_c.max(axis=1, keepdims=True))
            theta = np.full((b, n), np.nan)
            pf = np.full((b, n), np.nan)
            theta[:, sysidx] = np.where(absent, np.nan, theta_c)
            pf[:, sysidx] = np.where(absent, np.nan, e / e.sum(axis=1, keepdims=True))
            theta[empty] = np.nan
            pf[empty] = np.nan
            reps["theta"].append(theta)
            reps["p_first"].append(pf)
        done += b
        tick(b)
    return {k: np.concatenate(v, axis=0) for k, v in reps.items() if v}


def point_estimates(data: RankingData, fit: pl.PLFit | None) -> dict:
    p = patterns(data)
    s = count_stats(p, p.counts)
    est = {k: s[k] for k in ("mean_rank", "borda", "borda_mean", "win_rate", "hist_share")}
    if fit is not None:
        theta = np.full(data.n_systems, np.nan)
        pf = np.full(data.n_systems, np.nan)
        theta[fit.systems] = fit.theta
        pf[fit.systems] = fit.p_first
        est["theta"], est["p_first"] = theta, pf
    return est


def _nanvar(x):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanvar(x, axis=0)


def two_way_correction(rep: np.ndarray, one_way: dict, centre) -> tuple[np.ndarray, np.ndarray]:
    """Shrink pigeonhole replicates `rep` towards `centre` so their variance is the two-way moment estimate
    V_raters + V_items − V_rows (never below the larger one-way variance, never above the pigeonhole one).
    `one_way` holds the "raters", "items" and "rankings" replicates of the same statistic. Returns the
    corrected replicates and the scale applied. Every protocol's bootstrap uses this one rule."""
    v_pig = _nanvar(rep)
    v_r, v_i, v_0 = (_nanvar(one_way[s]) for s in ("raters", "items", "rankings"))
    v = np.maximum(v_r + v_i - v_0, np.maximum(v_r, v_i))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.sqrt(np.clip(np.where(v_pig > 0, v / v_pig, 1.0), 0.0, 1.0))
    scale = np.where(np.isfinite(scale), scale, 1.0)
    centre = np.asarray(centre, dtype=float)
    return np.where(np.isfinite(centre), centre + scale * (rep - centre), rep), scale


def cluster_bootstrap(data: RankingData, n_boot: int = 1000, scheme: str = "raters+items", seed: int = 0,
                      fit: pl.PLFit | None = None, level: float = 0.95, chunk: int = 100,
                      sparse_alpha: float = pl.DEFAULT_SPARSE_ALPHA, progress=None,
                      with_pl: bool = True, n_correction: int | None = None) -> BootstrapResult:
    """Resample, recompute every aggregate, keep the replicates.

    Replicates: mean_rank, borda, borda_mean (n,), win_rate (n, n), hist_share (n, n), and with PL,
    theta (centred log-worth) and p_first (n,), NaN for systems outside the fit or absent from a resample.
    `progress(done, total)` is called after each block. For "raters+items", `n_correction` resamples
    (default max(200, n_boot // 4), at most n_boot) of each one-way scheme estimate the rescaling.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"unknown bootstrap scheme {scheme!r}; use one of {SCHEMES}")
    rng = np.random.default_rng(seed)
    p = patterns(data)
    if with_pl and fit is None:
        fit = pl.fit(data, sparse_alpha=sparse_alpha)
    design = choice_sets.solver_design(p, fit.systems) if (with_pl and fit is not None) else None
    res = BootstrapResult(n_boot=n_boot, scheme=scheme, level=level, seed=seed)
    n_corr = 0
    if scheme == "raters+items":
        n_corr = min(n_boot, max(200, n_boot // 4)) if n_correction is None else n_correction
    total = n_boot + 3 * n_corr
    state = {"done": 0}

    def tick(b):
        state["done"] += b
        if progress is not None:
            progress(state["done"], total)

    main = "pigeonhole" if scheme == "raters+items" else scheme
    res.replicates = _run(data, p, fit, design, n_boot, main, rng, chunk, sparse_alpha, tick, res)
    if scheme == "raters+items" and n_corr > 0 and data.m:
        side = BootstrapResult(n_boot=n_corr, scheme="side", level=level, seed=seed)
        one_way = {s: _run(data, p, fit, design, n_corr, s, rng, chunk, sparse_alpha, tick, side)
                   for s in ("raters", "items", "rankings")}
        est = point_estimates(data, fit)
        for k, rep in res.replicates.items():
            res.replicates[k], res.scale[k] = two_way_correction(rep, {s: one_way[s][k] for s in one_way}, est[k])
    return res
