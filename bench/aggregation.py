"""Aggregation benchmark: 10,000 rankings of 6 systems, 1,000 two-way cluster-bootstrap resamples.

Fast path (what the results page runs): distinct-ranking deduplication with per-resample weights,
vectorised counting (one sparse product per block of resamples) and batched I-LSR refits warm-started from
the full-data fit. Baseline, in the same run: the naive refit per resample — expand each resample into its
list of rankings, count with NumPy on that list, and refit `choix.ilsr_rankings` from scratch. The baseline
runs fewer resamples (--naive, default 20) and is extrapolated linearly to --boot; both paths see the same
resample weights for the first --naive resamples, and their PL estimates are checked to agree.

    .venv/bin/python bench/aggregation.py [--rankings 10000] [--boot 1000] [--naive 20]
    .venv/bin/python bench/aggregation.py --sushi     # issue 20: 5000 rankings of 10 systems, whole analyse()

--sushi times the whole `analyse()` on a sushi-size study (5,000 rankings of 10 systems from 250 raters on
1,000 items, 1,000 two-way resamples) as the page runs it, against the path of before issue 20 in the same run
(kept below: the full fit by `choix.ilsr_rankings`, every bootstrap refit by the I-LSR of `ilsr_batched`, copied
here, and the pair counts by their own sparse product), and the rater-aware fit with its bootstrap.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import choix

from backend.results.aggregation import bootstrap as bs
from backend.results.aggregation import plackett_luce as pl
from backend.results.aggregation.counts import count_stats, patterns
from backend.results.aggregation.simulate import simulate_study

THETA = np.array([1.0, 0.5, 0.0, -0.2, -0.6, -1.2])


def naive_resample(rankings: np.ndarray, w: np.ndarray, n: int) -> dict:
    """One resample the obvious way: materialise it, count, refit PL cold."""
    reps = np.repeat(rankings, w.astype(int), axis=0)
    pos = np.argsort(reps, axis=1) + 1                      # pos[r, j] = rank of system j
    mean_rank = pos.mean(axis=0)
    borda = (n - pos).sum(axis=0)
    wins = np.zeros((n, n))
    for a in range(n):
        for b in range(n):
            if a != b:
                wins[a, b] = (pos[:, a] < pos[:, b]).sum()
    hist = np.stack([(pos == k + 1).mean(axis=0) for k in range(n)], axis=1)
    theta = choix.ilsr_rankings(n, reps.tolist())
    return {"mean_rank": mean_rank, "borda": borda, "win_rate": wins / len(reps), "hist": hist,
            "theta": theta - theta.mean()}


def _ilsr_batched_before(design, weights, initial=None, alpha=0.0, max_iter=500, tol=1e-8):
    """plackett_luce.ilsr_batched as it was before issue 20 (the bootstrap's refit then)."""
    weights = np.atleast_2d(np.asarray(weights, dtype=float))
    if design.expand is not None:
        weights = np.asarray((design.expand.T @ weights.T).T)
    B, U = weights.shape
    k = design.k
    theta = np.zeros((B, k)) if initial is None else np.broadcast_to(np.asarray(initial, float), (B, k)).copy()
    alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (B,))
    cols = np.maximum(design.cols, 0)
    validf = design.valid.astype(float)
    L = cols.shape[1]
    Lm = design.winner_ok.shape[1]
    okf = design.winner_ok.astype(float)
    converged = np.zeros(B, dtype=bool)
    prev = theta - theta.mean(axis=1, keepdims=True)
    active = np.arange(B)
    for _ in range(max_iter):
        w = pl._exp_transform(theta[active])
        wa = weights[active]
        val = np.empty((len(active), U, Lm))
        tail = np.zeros((len(active), U))
        for i in range(L - 1, -1, -1):
            tail += w[:, cols[:, i]] * validf[:, i]
            if i < Lm:
                with np.errstate(divide="ignore", invalid="ignore"):
                    val[:, :, i] = np.where(okf[:, i] > 0, wa / tail, 0.0)
        chain = np.asarray(design.E_T @ val.reshape(len(active), -1).T).T.reshape(len(active), k, k)
        chain += alpha[active][:, None, None]
        chain -= np.eye(k)[None] * chain.sum(axis=2)[:, :, None]
        dist = pl._statdist(chain)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.log(dist)
        new -= new.mean(axis=1, keepdims=True)
        theta[active] = new
        done = np.abs(new - prev[active]).sum(axis=1) <= tol * k
        prev[active] = new
        converged[active[done]] = True
        active = active[~done]
        if len(active) == 0:
            break
    return theta, converged


def sushi(args):
    from unittest import mock

    from backend.results.aggregation import analyse, choice_sets
    from backend.results.aggregation import counts as counts_mod
    from backend.results.aggregation import rater_aware as ra
    from backend.results.aggregation.crowd_sim import crowd_study

    theta = np.linspace(1.0, -1.0, 10)
    d = simulate_study(theta, n_items=1000, raters_per_item=5, items_per_rater=20, rng=np.random.default_rng(args.seed))
    print(f"sushi-size: {d.m} rankings of {d.n_systems} systems, {len(np.unique(d.raters))} raters, {d.n_items} items "
          f"({patterns(d).U} distinct); {args.boot} resamples; {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}")
    t = time.perf_counter()
    new = analyse(d, n_boot=args.boot, seed=args.seed)
    t_new = time.perf_counter() - t

    # Before issue 20: choix for the full fit, I-LSR for every refit, pairs by their own product.
    d2 = simulate_study(theta, n_items=1000, raters_per_item=5, items_per_rater=20, rng=np.random.default_rng(args.seed))
    orig_count = counts_mod.count_stats

    def count_before(p, w):
        out = orig_count(p, w)
        both = p.rmul(np.asarray(w, float), "both").reshape(*np.asarray(w).shape[:-1], p.n, p.n)
        out["pairs"] = both
        return out

    with mock.patch.object(choice_sets, "solver_design", lambda p, s: pl.lsr_design(p, s)), \
            mock.patch.object(choice_sets, "solve", lambda design, w, **kw: _ilsr_batched_before(design, w, **kw)), \
            mock.patch.object(choice_sets, "newton", lambda *a, **k: (np.zeros((1, a[0].k)), np.zeros(1, bool))), \
            mock.patch.object(bs, "count_stats", count_before):
        t = time.perf_counter()
        old = analyse(d2, n_boot=args.boot, seed=args.seed)
        t_old = time.perf_counter() - t
    d_theta = max(abs((a["theta"] or 0) - (b["theta"] or 0)) for a, b in zip(new["summary"], old["summary"]))
    d_ci = max(abs((a["theta_ci"][i] or 0) - (b["theta_ci"][i] or 0)) for a, b in zip(new["summary"], old["summary"])
               for i in (0, 1))
    print(f"whole analyse(), as the page runs it: {t_new:.2f} s; before issue 20 (same data, same run): {t_old:.2f} s "
          f"-> RATIO {t_old / t_new:.1f}x; max |Δθ| {d_theta:.1e}, max |Δ CI end| {d_ci:.1e}")
    dc, _kind = crowd_study(theta, n_items=1000, raters_per_item=5, items_per_rater=20,
                           rng=np.random.default_rng(args.seed), random_share=0.1, biased_share=0.1)
    t = time.perf_counter()
    f = ra.fit(dc)
    t_fit = time.perf_counter() - t
    t = time.perf_counter()
    ra.bootstrap(f, n_boot=args.boot, seed=args.seed)
    t_boot = time.perf_counter() - t
    print(f"rater-aware fit (10% shuffling + 10% display-order raters): {t_fit:.2f} s ({f.n_iter} EM steps), "
          f"its bootstrap ({args.boot} resamples): {t_boot:.2f} s, together {t_fit + t_boot:.2f} s")
    print(f"  log-worths: true {np.round(theta - theta.mean(), 2).tolist()}")
    print(f"  rater-aware {np.round(f.theta, 2).tolist()}; unweighted {np.round(pl.fit(dc).theta, 2).tolist()}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rankings", type=int, default=10_000)
    ap.add_argument("--boot", type=int, default=1000)
    ap.add_argument("--naive", type=int, default=20, help="baseline resamples (extrapolated to --boot)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sushi", action="store_true", help="issue 20's sushi-size analysis against the path before it")
    args = ap.parse_args()
    if args.sushi:
        return sushi(args)
    raters_per_item, items_per_rater = 5, 20
    n_items = args.rankings // raters_per_item
    d = simulate_study(THETA - THETA.mean(), n_items=n_items, raters_per_item=raters_per_item,
                       items_per_rater=items_per_rater, rng=np.random.default_rng(args.seed))
    n = d.n_systems
    print(f"data: {d.m} rankings of {n} systems, {len(np.unique(d.raters))} raters, {d.n_items} items "
          f"({patterns(d).U} distinct rankings); {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")

    t = time.perf_counter()
    fit = pl.fit(d)
    t_fit = time.perf_counter() - t
    print(f"full-data PL fit (choix.ilsr_rankings): {t_fit:.2f} s (shared by both paths, not counted below)")

    # Fast path, exactly what the page runs (two-way with the moment correction: n_boot + 3 x n_boot/4 resamples).
    t = time.perf_counter()
    res = bs.cluster_bootstrap(d, n_boot=args.boot, scheme="raters+items", seed=args.seed, fit=fit)
    t_page = time.perf_counter() - t
    n_corr = min(args.boot, max(200, args.boot // 4))
    # Same number of resamples as the baseline would need (plain pigeonhole).
    t = time.perf_counter()
    bs.cluster_bootstrap(d, n_boot=args.boot, scheme="pigeonhole", seed=args.seed, fit=fit)
    t_fast = time.perf_counter() - t

    # Baseline: same weights for the first --naive resamples.
    rng = np.random.default_rng(args.seed + 1)
    W = bs.resample_weights(d, args.naive, "pigeonhole", rng)          # (m, B)
    t = time.perf_counter()
    naive = [naive_resample(d.rankings, W[:, b], n) for b in range(args.naive)]
    t_naive = time.perf_counter() - t
    t_naive_full = t_naive / args.naive * args.boot

    # Warm-started choix alone (no batching, no dedup), for reference.
    t = time.perf_counter()
    for b in range(min(args.naive, 10)):
        reps = np.repeat(d.rankings, W[:, b].astype(int), axis=0)
        choix.ilsr_rankings(n, reps.tolist(), initial_params=fit.theta)
    t_warm = (time.perf_counter() - t) / min(args.naive, 10) * args.boot

    # Agreement check on the shared weights.
    p = patterns(d)
    wp = p.pattern_weights_T(W)
    theta_fast, _ = pl.ilsr_batched(pl.lsr_design(p, fit.systems), wp, initial=fit.theta)
    stats = count_stats(p, wp)
    d_theta = max(np.abs(theta_fast[b] - naive[b]["theta"]).max() for b in range(args.naive))
    d_mr = max(np.abs(stats["mean_rank"][b] - naive[b]["mean_rank"]).max() for b in range(args.naive))
    d_win = max(np.nanmax(np.abs(stats["win_rate"][b] - naive[b]["win_rate"])[~np.eye(n, dtype=bool)])
                for b in range(args.naive))

    print(f"fast, {args.boot} two-way resamples (dedup + vectorised counting + batched warm I-LSR): {t_fast:.2f} s "
          f"({1000 * t_fast / args.boot:.2f} ms per resample)")
    print(f"fast, as on the results page ({args.boot} resamples + 3 x {n_corr} for the two-way correction): {t_page:.2f} s")
    print(f"naive refit per resample (expand + count + cold choix.ilsr_rankings): {t_naive:.2f} s for {args.naive} "
          f"resamples, {1000 * t_naive / args.naive:.0f} ms each -> extrapolated to {args.boot}: {t_naive_full:.0f} s")
    print(f"warm-started choix per resample, extrapolated to {args.boot}: {t_warm:.0f} s")
    print(f"same weights, fast vs naive: max |Δθ| = {d_theta:.1e}, max |Δ mean rank| = {d_mr:.1e}, max |Δ win rate| = {d_win:.1e}")
    print(f"RATIO naive / fast (same {args.boot} resamples): {t_naive_full / t_fast:.0f}x; "
          f"naive / page path: {t_naive_full / t_page:.0f}x")
    lo, hi = res.ci("theta")
    print("PL log-worth 95% CI (page path): " + ", ".join(f"[{a:+.3f}, {b:+.3f}]" for a, b in zip(lo, hi)))


if __name__ == "__main__":
    main()
