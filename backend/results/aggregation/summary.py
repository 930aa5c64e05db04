"""Everything at once: `analyse(data, labels)` returns one JSON-ready dict (NaN -> None) that the results
page, the exports and the figures read. Messages explain what could not be computed and why."""
from __future__ import annotations

import math

import numpy as np

from . import agreement, bootstrap, plackett_luce, significance
from .counts import count_stats, patterns, per_item_mean_ranks
from .data import RankingData
from .metrics import metric_agreement

VERSION = 2  # 2: ties from merged candidates (docs/results.md, "Merged candidates")


def clean(x):
    """numpy -> plain Python, NaN/inf -> None (JSON has no NaN and the page must never show one)."""
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


def _names(labels, idx):
    return ", ".join(str(labels[i]) for i in idx)


def analyse(data: RankingData, labels=None, n_boot: int = 1000, scheme: str = "raters+items", seed: int = 0,
            level: float = 0.95, alpha_test: float = 0.05, sparse_alpha: float = plackett_luce.DEFAULT_SPARSE_ALPHA,
            metrics=None, pairs=None, progress=None) -> dict:
    """metrics: list of dicts {name, higher_is_better, item (n_items, n) array, system (n,) array or None}."""
    n = data.n_systems
    labels = list(labels) if labels is not None else [f"system {j + 1}" for j in range(n)]
    out = {"version": VERSION, "n_systems": n, "labels": labels, "n_rankings": data.m, "messages": []}
    complete = _overview(data, out)
    if data.m == 0:
        out["messages"].append({"level": "info", "key": "no_rankings",
                                "text": "No accepted rankings yet, so there is nothing to aggregate."})
        return clean(out)
    _never_ranked_message(out, labels)
    if len(out["ranked_systems"]) < 2:
        _one_system(data, labels, out)
        return clean(out)
    _data_messages(data, out)
    est = _estimates(data, labels, out, n_boot=n_boot, scheme=scheme, seed=seed, level=level,
                     sparse_alpha=sparse_alpha, progress=progress)
    per_item = _rank_tests(data, complete, out, alpha_test=alpha_test, pairs=pairs)
    _agreement(data, out)
    out["per_item_mean_rank"], out["per_item_n"] = per_item
    out["metrics"] = _metric_rows(data, est, metrics) if metrics else []
    return clean(out)


def _overview(data: RankingData, out: dict) -> np.ndarray:
    """How many rankings, raters and items, and of which shape; returns the mask of complete rankings."""
    n, ranked, lengths = data.n_systems, data.ranked_systems, data.lengths
    out["ranked_systems"] = ranked
    out["never_ranked"] = [j for j in range(n) if data.appearances[j] == 0]
    out["n_raters"] = len(np.unique(data.raters)) if data.m else 0
    out["n_items"] = len(np.unique(data.items)) if data.m else 0
    complete = data.complete_mask(ranked) if len(ranked) else np.zeros(data.m, bool)
    out["n_complete"] = int(complete.sum())
    out["n_partial"] = int(data.m - complete.sum())
    out["n_too_short"] = int((lengths < 2).sum())
    out["n_tied"] = int(data.tied_rankings.sum())
    return complete


def _never_ranked_message(out: dict, labels):
    if out["never_ranked"]:
        out["messages"].append({"level": "warning", "key": "never_ranked",
                                "text": f"Never ranked: {_names(labels, out['never_ranked'])}. No accepted ranking "
                                        "lists this system, so it is left out of every aggregate."})


def _one_system(data: RankingData, labels, out: dict):
    """Fewer than two systems ranked: only the rank counts, and why nothing is compared."""
    n, appear = data.n_systems, data.appearances
    seen = [j for j in range(n) if appear[j] > 0]
    only = _names(labels, seen) if seen else "none"
    out["messages"].append({"level": "warning", "key": "one_system",
                            "text": f"Only one system has been ranked ({only}). Rankings need at least two systems "
                                    "before anything can be compared."})
    p = patterns(data)
    s = count_stats(p, p.counts)
    out["histogram"] = {"share": s["hist_share"], "counts": s["hist_counts"]}
    out["summary"] = [{"system": j, "n_rankings": int(appear[j]), "mean_rank": s["mean_rank"][j]} for j in range(n)]


def _data_messages(data: RankingData, out: dict):
    """What the page should say about short, partial and tied rankings before any figure."""
    msgs = out["messages"]
    if out["n_too_short"]:
        msgs.append({"level": "info", "key": "too_short",
                     "text": f"{out['n_too_short']} rankings list fewer than two systems and carry no comparison."})
    if out["n_partial"]:
        msgs.append({"level": "info", "key": "partial",
                     "text": f"{out['n_partial']} of {data.m} rankings are partial lists (they rank only some of the "
                             "systems, e.g. from an import). They count towards the rank histogram, mean rank "
                             "(position within the list), Borda (systems beaten), win rates and PL; the rank-based "
                             f"tests and agreement statistics use the {out['n_complete']} complete rankings only."})
    if out["n_tied"]:
        msgs.append({"level": "info", "key": "ties",
                     "text": f"{out['n_tied']} of {data.m} rankings rank a merged candidate: several systems produced "
                             "the same candidate, raters saw it once, and its place is shared by those systems as a "
                             "tie. The rank histogram counts each of them at the shared (best) place of the tie; mean "
                             "rank uses the tie's mid-rank, Borda and win rates count half a point per tied pair, and "
                             "Plackett–Luce averages the likelihood over the orderings of the tie."})


def _estimates(data: RankingData, labels, out: dict, *, n_boot, scheme, seed, level, sparse_alpha, progress) -> dict:
    """Per-system estimates with their bootstrap intervals, the rank histogram and the win matrix; the
    Plackett–Luce fit's connectivity. Returns the point estimates."""
    fit = plackett_luce.fit(data, sparse_alpha=sparse_alpha)
    boot = bootstrap.cluster_bootstrap(data, n_boot=n_boot, scheme=scheme, seed=seed, fit=fit, level=level,
                                       sparse_alpha=sparse_alpha, progress=progress)
    est = bootstrap.point_estimates(data, fit)
    p = patterns(data)
    s = count_stats(p, p.counts)
    ci = {k: boot.ci(k) for k in boot.replicates}
    first_share = s["hist_share"][:, 0]
    summary = []
    for j in range(data.n_systems):
        row = {"system": j, "label": labels[j], "n_rankings": int(data.appearances[j]), "first_share": first_share[j]}
        for k in ("mean_rank", "borda", "borda_mean", "theta", "p_first"):
            row[k] = est[k][j] if k in est else None
            row[k + "_ci"] = [ci[k][0][j], ci[k][1][j]] if k in ci else [None, None]
        summary.append(row)
    out["summary"] = summary
    out["histogram"] = {"share": s["hist_share"], "counts": s["hist_counts"]}
    out["win"] = {"rate": s["win_rate"], "wins": s["wins"], "pairs": s["pairs"],
                  "ci_lo": ci["win_rate"][0], "ci_hi": ci["win_rate"][1]}
    out["bootstrap"] = {"n_boot": n_boot, "scheme": scheme, "level": level, "seed": seed,
                        "n_with_prior": boot.n_with_prior, "n_empty": boot.n_empty}
    out["pl"] = {"alpha": fit.alpha, "connected": fit.connected, "systems": fit.systems,
                 "never_lost": fit.never_lost, "never_won": fit.never_won}
    if not fit.connected:
        out["messages"].append(_pl_prior_message(fit, labels))
    return est


def _pl_prior_message(fit, labels) -> dict:
    who = []
    if fit.never_lost:
        who.append(f"never ranked below another system: {_names(labels, fit.never_lost)}")
    if fit.never_won:
        who.append(f"never ranked above another system: {_names(labels, fit.never_won)}")
    detail = "; ".join(who) if who else "the systems split into groups that were never compared"
    return {"level": "warning", "key": "pl_prior",
            "text": f"Plackett–Luce: the comparison graph is not strongly connected ({detail}), so the "
                    f"maximum-likelihood worths are not finite. A small prior (α = {fit.alpha:g}) keeps them "
                    "finite; read extreme worths as bounds, not estimates."}


def _rank_tests(data: RankingData, complete: np.ndarray, out: dict, *, alpha_test, pairs) -> tuple:
    """The Friedman test and the Holm-corrected Wilcoxon pairs on complete rankings, the item as the unit.
    Returns the per-item mean ranks they were computed from and each item's number of rankings."""
    n, ranked = data.n_systems, out["ranked_systems"]
    per_item, per_item_n = per_item_mean_ranks(data, mask=complete)
    per_item_r = per_item[:, ranked]
    fr = significance.friedman(per_item_r, alpha=alpha_test)
    if fr is None:
        n_blocks = int(np.isfinite(per_item_r).all(axis=1).sum())
        out["friedman"] = None
        out["messages"].append({"level": "info", "key": "friedman",
                                "text": "The Friedman test needs at least 2 items with complete rankings; there are "
                                        f"{n_blocks}."})
    else:
        out["friedman"] = {"statistic": fr.statistic, "df": fr.df, "p_value": fr.p_value, "n_items": fr.n_blocks,
                           "avg_ranks": [float(fr.avg_ranks[list(ranked).index(j)]) if j in ranked else None for j in range(n)],
                           "cd": fr.cd, "alpha": fr.alpha, "q_alpha": fr.q_alpha, "systems": ranked}
    if pairs is not None:
        pos = {int(s_): k for k, s_ in enumerate(ranked)}
        pairs_c = [(pos[a], pos[b]) for a, b in pairs if a in pos and b in pos]
    else:
        pairs_c = None
    tests = significance.wilcoxon_pairs(per_item_r, pairs=pairs_c, alpha=alpha_test)
    out["wilcoxon"] = [{"a": int(ranked[t.a]), "b": int(ranked[t.b]), "n_items": t.n_items, "n_nonzero": t.n_nonzero,
                        "median_diff": t.median_diff, "a_better": t.a_better, "b_better": t.b_better,
                        "statistic": t.statistic, "p_value": t.p_value, "p_holm": t.p_holm,
                        "significant": bool(np.isfinite(t.p_holm) and t.p_holm < alpha_test)} for t in tests]
    out["alpha_test"] = alpha_test
    return per_item, per_item_n


def _agreement(data: RankingData, out: dict):
    """Kendall's W, each rater's agreement with the consensus, and position bias."""
    ranked = out["ranked_systems"]
    w = agreement.agreement_w(data, ranked)
    out["kendall_w"] = None if w is None else {
        "overall": w.overall, "chi2": w.chi2, "p_value": w.p_value, "n_rankings": w.n_rankings,
        "per_item": w.per_item, "raters_per_item": w.raters_per_item, "mean_item_w": w.mean_item_w,
        "n_items_w": w.n_items_w, "chance_item_w": w.chance_item_w}
    ra = agreement.rater_agreement(data, ranked)
    out["raters"] = [{"rater": r, "tau": ra.rater_tau[r], "n_tau": int(ra.rater_n[r]),
                      "n_rankings": int(ra.rater_rankings[r]), "median_seconds": ra.rater_median_seconds[r],
                      "time_z": ra.rater_time_z[r]} for r in range(data.n_raters)]
    out["tau_per_ranking"] = ra.tau_per_ranking
    pb = agreement.position_bias(data)
    out["position_bias"] = None if pb is None else {
        "n_rankings": pb.n_rankings, "n_positions": pb.n_positions, "first_share": pb.first_share,
        "mean_rank": pb.mean_rank, "expected_first": pb.expected_first, "chi2": pb.chi2, "p_value": pb.p_value}


def _metric_rows(data: RankingData, est: dict, metrics) -> list:
    """Human vs metric: per item from all rankings (mean position), system-level from the mean rank."""
    per_item_all, _ = per_item_mean_ranks(data)
    rows = []
    for mt in metrics:
        ma = metric_agreement(mt["name"], per_item_all, est["mean_rank"], np.asarray(mt["item"], float),
                              higher_is_better=mt.get("higher_is_better", True), metric_system=mt.get("system"))
        rows.append({"metric": ma.metric, "higher_is_better": ma.higher_is_better,
                     "item_tau_mean": ma.item_tau_mean, "item_tau_n": ma.item_tau_n,
                     "item_tau_ci": list(ma.item_tau_ci), "system_tau": ma.system_tau, "system_p": ma.system_p,
                     "system_n": ma.system_n, "system_values": ma.metric_system_values})
    return rows
