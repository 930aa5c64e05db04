"""Server-side figures (matplotlib, Agg) from an analysis payload. Every figure states the aggregate it
shows and how many accepted rankings (or items) stand behind it. SVG for the page, PNG or SVG to download."""
from __future__ import annotations

import io
import math
import re

import matplotlib

matplotlib.use("Agg")
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

RC = {"svg.fonttype": "none", "font.size": 10, "font.family": "DejaVu Sans", "axes.spines.top": False,
      "axes.spines.right": False, "axes.titlesize": 11, "axes.titleweight": "bold"}
ACCENT = "#2f6fdb"


def ordinal(k: int) -> str:
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def _ok(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def _ranked_order(payload) -> list[int]:
    """Ranked systems, best mean rank first."""
    ranked = payload.get("ranked_systems") or []
    mr = {row["system"]: row.get("mean_rank") for row in payload.get("summary", [])}
    return sorted(ranked, key=lambda j: (mr.get(j) if _ok(mr.get(j)) else 1e9, j))


def _label(payload, j):
    return payload["labels"][j]


def _fig(w, h):
    fig = Figure(figsize=(w, h), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _title(fig, text):
    """Figure title from the figure's left edge, so long titles are never clipped by the axes."""
    fig.suptitle(text, x=0.01, ha="left", fontweight="bold", fontsize=11)


def _n_text(n, what="accepted rankings"):
    return f"N = {n} {what}"


# ---------------------------------------------------------------- individual figures
def rank_distribution(payload):
    order = _ranked_order(payload)
    n = payload["n_systems"]
    share = payload["histogram"]["share"]
    k_max = max(1, len(payload.get("ranked_systems") or []))
    fig = _fig(8.6, 0.55 * len(order) + 1.9)
    ax = fig.add_subplot()
    cmap = colormaps["viridis_r"]
    cols = [cmap(0.08 + 0.84 * k / max(k_max - 1, 1)) for k in range(k_max)]
    ys = list(range(len(order)))[::-1]
    for y, j in zip(ys, order):
        left = 0.0
        for k in range(min(n, k_max)):
            v = share[j][k] or 0.0
            if v <= 0:
                continue
            ax.barh(y, v * 100, left=left, color=cols[k], edgecolor="white", linewidth=0.6)
            if v >= 0.06:
                lum = sum(cols[k][:3]) / 3
                ax.text(left + v * 50, y, f"{v * 100:.0f}%", ha="center", va="center", fontsize=8.5,
                        color="white" if lum < 0.55 else "#1d232a")
            left += v * 100
    appear = {row["system"]: row["n_rankings"] for row in payload["summary"]}
    ax.set_yticks(ys, [f"{_label(payload, j)}  (n={appear.get(j, 0)})" for j in order])
    ax.set_xlim(0, 100)
    ax.set_xlabel("share of the rankings that list the system (%)")
    from matplotlib.patches import Patch

    handles = [Patch(color=cols[k], label=ordinal(k + 1)) for k in range(k_max)]
    fig.legend(handles=handles, ncol=min(k_max, 10), loc="outside lower center", frameon=False,
               title="rank given (1st = best)", fontsize=9, title_fontsize=9)
    _title(fig, f"Rank distribution: share of rankings placing each system 1st … {ordinal(k_max)}\n"
                 f"{_n_text(payload['n_rankings'])}")
    return fig


def _ci_plot(payload, key, title, xlabel, scale=1.0, xlim=None, ref=None, ref_label=None, fmt="{:.2f}"):
    order = _ranked_order(payload)
    rows = {row["system"]: row for row in payload["summary"]}
    fig = _fig(8.0, 0.5 * len(order) + 1.5)
    ax = fig.add_subplot()
    ys = list(range(len(order)))[::-1]
    for y, j in zip(ys, order):
        row = rows[j]
        v = row.get(key)
        lo, hi = (row.get(key + "_ci") or [None, None])
        if not _ok(v):
            ax.text(0.02, y, "not estimable", transform=ax.get_yaxis_transform(), va="center", color="#5b6672", fontsize=9)
            continue
        if _ok(lo) and _ok(hi):
            ax.plot([lo * scale, hi * scale], [y, y], color=ACCENT, lw=2.2, solid_capstyle="butt")
            ax.plot([lo * scale] * 2, [y - 0.15, y + 0.15], color=ACCENT, lw=1.4)
            ax.plot([hi * scale] * 2, [y - 0.15, y + 0.15], color=ACCENT, lw=1.4)
            txt = f"{fmt.format(v * scale)}  [{fmt.format(lo * scale)}, {fmt.format(hi * scale)}]"
        else:
            txt = fmt.format(v * scale) + "  (no CI)"
        ax.plot([v * scale], [y], "o", color="#1d232a", ms=6, zorder=3)
        ax.annotate(txt, (1.0, y), xycoords=("axes fraction", "data"), xytext=(6, 0), textcoords="offset points",
                    va="center", fontsize=8.5, color="#1d232a")
    if ref is not None:
        ax.axvline(ref, color="#9aa4ae", ls="--", lw=1)
        if ref_label:
            ax.annotate(ref_label, (ref, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -2),
                        textcoords="offset points", fontsize=8, color="#5b6672", va="top")
    ax.set_yticks(ys, [_label(payload, j) for j in order])
    ax.set_ylim(-0.6, len(order) - 0.4)
    if xlim:
        ax.set_xlim(*xlim)
    ax.set_xlabel(xlabel)
    ax.grid(axis="x", color="#eceff2", lw=0.8)
    ax.set_axisbelow(True)
    _title(fig, title)
    return fig


def _boot_text(payload):
    b = payload.get("bootstrap") or {}
    return f"{_n_text(payload['n_rankings'])} · bootstrap over raters × items, {b.get('n_boot', 0)} resamples"


def _level(payload):
    return f"{round((payload.get('bootstrap') or {}).get('level', 0.95) * 100)}% CI"


def mean_rank(payload):
    k = len(payload["ranked_systems"])
    return _ci_plot(payload, "mean_rank",
                    f"Mean rank (1 = best, lower is better) with {_level(payload)}\n{_boot_text(payload)}",
                    "mean rank", xlim=(0.8, k + 0.2), ref=(k + 1) / 2, ref_label="no preference")


def pl_worth(payload):
    k = len(payload["pl"]["systems"])
    return _ci_plot(payload, "p_first",
                    f"Plackett–Luce worth, shown as P(ranked first), with {_level(payload)}\n{_boot_text(payload)}",
                    "P(ranked first) under the fitted Plackett–Luce model (%)", scale=100.0, xlim=(0, None),
                    ref=100.0 / k, ref_label="equal worth", fmt="{:.1f}")


def win_rate(payload):
    order = _ranked_order(payload)
    rate = payload["win"]["rate"]
    pairs = payload["win"]["pairs"]
    k = len(order)
    fig = _fig(1.05 * k + 3.2, 0.8 * k + 1.9)
    ax = fig.add_subplot()
    import numpy as np

    M = np.full((k, k), np.nan)
    for a_i, a in enumerate(order):
        for b_i, b in enumerate(order):
            v = rate[a][b]
            if a != b and _ok(v):
                M[a_i, b_i] = v * 100
    im = ax.imshow(np.ma.masked_invalid(M), cmap="RdBu", vmin=0, vmax=100, aspect="auto")
    for a_i, a in enumerate(order):
        for b_i, b in enumerate(order):
            if a == b:
                ax.text(b_i, a_i, "—", ha="center", va="center", color="#9aa4ae")
            elif math.isfinite(M[a_i, b_i]):
                v = M[a_i, b_i]
                ax.text(b_i, a_i, f"{v:.0f}%", ha="center", va="center", fontsize=9,
                        color="white" if abs(v - 50) > 30 else "#1d232a")
            else:
                ax.text(b_i, a_i, "never\ncompared", ha="center", va="center", fontsize=7, color="#5b6672")
    names = [_label(payload, j) for j in order]
    ax.set_xticks(range(k), names, rotation=30, ha="right")
    ax.set_yticks(range(k), names)
    ax.set_xlabel("… is ranked above this system (column)")
    ax.set_ylabel("this system (row) …")
    ax.spines[:].set_visible(False)
    cb = fig.colorbar(im, ax=ax, shrink=0.8)
    cb.set_label("win rate (%)")
    n_pairs = int(max((pairs[a][b] or 0) for a in order for b in order if a != b)) if k > 1 else 0
    _title(fig, f"Pairwise win rate: share of rankings with the row system above the column one\n"
                 f"{_n_text(payload['n_rankings'])} (up to {n_pairs} per pair)")
    return fig


def cliques(avg, cd):
    """Groups of systems (indices into avg, sorted by avg) whose average ranks differ by less than cd."""
    order = sorted(range(len(avg)), key=lambda i: avg[i])
    groups = []
    for s in range(len(order)):
        e = s
        while e + 1 < len(order) and avg[order[e + 1]] - avg[order[s]] < cd:
            e += 1
        if e > s:
            groups.append((s, e))
    kept = [g for g in groups if not any(o != g and o[0] <= g[0] and g[1] <= o[1] for o in groups)]
    return order, kept


def cd_diagram(payload):
    fr = payload["friedman"]
    systems = fr["systems"]
    avg = [fr["avg_ranks"][j] for j in systems]
    k = len(systems)
    cd = fr["cd"]
    order, groups = cliques(avg, cd)
    half = (k + 1) // 2
    rows = max(half, k - half)
    fig = _fig(8.6, 1.9 + 0.32 * rows + 0.18 * len(groups))
    ax = fig.add_subplot()
    ax.set_xlim(0.4, k + 0.6)
    top = 0.0
    ax.plot([1, k], [top, top], color="#1d232a", lw=1.2)
    for t in range(1, k + 1):
        ax.plot([t, t], [top, top + 0.12], color="#1d232a", lw=1)
        ax.text(t, top + 0.22, str(t), ha="center", va="bottom", fontsize=9)
    # CD bar above the axis
    ax.plot([1, 1 + cd], [top + 0.75, top + 0.75], color="#b3261e", lw=2)
    for x in (1, 1 + cd):
        ax.plot([x, x], [top + 0.68, top + 0.82], color="#b3261e", lw=1.4)
    ax.text(1 + cd / 2, top + 0.88, f"CD = {cd:.2f}", ha="center", va="bottom", fontsize=9, color="#b3261e")
    step = 0.32
    base = -0.35 - step * (len(groups) + 0.5)
    for pos, idx in enumerate(order):
        x = avg[idx]
        name = f"{_label(payload, systems[idx])} ({x:.2f})"
        if pos < half:
            y = base - step * pos
            ax.plot([x, x, 0.55], [top, y, y], color="#5b6672", lw=0.9)
            ax.text(0.5, y, name, ha="right", va="center", fontsize=9)
        else:
            y = base - step * (k - 1 - pos)
            ax.plot([x, x, k + 0.45], [top, y, y], color="#5b6672", lw=0.9)
            ax.text(k + 0.5, y, name, ha="left", va="center", fontsize=9)
    for g_i, (s, e) in enumerate(groups):
        y = -0.3 - step * (g_i + 0.6)
        ax.plot([avg[order[s]] - 0.04, avg[order[e]] + 0.04], [y, y], color="#1d232a", lw=3.2, solid_capstyle="round")
    ax.set_ylim(base - step * rows - 0.1, top + 1.25)
    ax.axis("off")
    _title(fig, f"Critical difference (Friedman + Nemenyi, α = {fr['alpha']:g}): average rank over items, 1 = best\n"
                 f"N = {fr['n_items']} items ({payload['n_complete']} complete rankings) · Friedman χ² = "
                 f"{fr['statistic']:.1f}, {_p(fr['p_value'])}\nthick bars join systems that are not significantly different")
    return fig


def _p(p):
    """'p = 0.021' or 'p < 0.001'."""
    if not _ok(p):
        return "p not defined"
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def agreement(payload):
    kw = payload.get("kendall_w") or {}
    per_item = [w for w in (kw.get("per_item") or []) if _ok(w)]
    taus = [r["tau"] for r in payload.get("raters", []) if _ok(r.get("tau"))]
    fig = _fig(9.0, 3.4)
    ax1, ax2 = fig.subplots(1, 2)
    if per_item:
        ax1.hist(per_item, bins=[i / 10 for i in range(11)], color=ACCENT, edgecolor="white")
        if _ok(kw.get("chance_item_w")):
            ax1.axvline(kw["chance_item_w"], color="#b3261e", ls="--", lw=1.2, label=f"chance ≈ {kw['chance_item_w']:.2f}")
        if _ok(kw.get("mean_item_w")):
            ax1.axvline(kw["mean_item_w"], color="#1d232a", lw=1.5, label=f"mean = {kw['mean_item_w']:.2f}")
        ax1.legend(frameon=False, fontsize=8.5)
    else:
        ax1.text(0.5, 0.5, "needs items with ≥ 2 complete rankings", ha="center", va="center",
                 transform=ax1.transAxes, color="#5b6672")
    ax1.set_xlim(0, 1)
    ax1.set_xlabel("Kendall's W over the item's raters")
    ax1.set_ylabel("items")
    ax1.set_title(f"Kendall's W per item (N = {len(per_item)} items)", loc="left", fontsize=10)
    if taus:
        ax2.hist(taus, bins=[-1 + i * 0.1 for i in range(21)], color="#6a8f3a", edgecolor="white")
        ax2.axvline(0, color="#b3261e", ls="--", lw=1.2, label="no agreement")
        ax2.legend(frameon=False, fontsize=8.5)
    else:
        ax2.text(0.5, 0.5, "needs items ranked by ≥ 2 raters", ha="center", va="center", transform=ax2.transAxes,
                 color="#5b6672")
    ax2.set_xlim(-1, 1)
    ax2.set_xlabel("mean Kendall τ_b with the leave-one-out item consensus")
    ax2.set_ylabel("raters")
    ax2.set_title(f"Per-rater agreement (N = {len(taus)} raters)", loc="left", fontsize=10)
    overall = kw.get("overall")
    fig.suptitle(f"Rater agreement · overall Kendall's W = {overall:.2f} · {_n_text(kw.get('n_rankings', 0), 'complete rankings')}"
                 if _ok(overall) else f"Rater agreement · {_n_text(kw.get('n_rankings', 0), 'complete rankings')}",
                 x=0.01, ha="left", fontweight="bold", fontsize=11)
    return fig


def position_bias(payload):
    pb = payload["position_bias"]
    L = pb["n_positions"]
    fig = _fig(7.2, 3.0)
    ax = fig.add_subplot()
    xs = list(range(1, L + 1))
    ax.bar(xs, [v * 100 for v in pb["first_share"]], color=ACCENT, width=0.65)
    ax.axhline(pb["expected_first"] * 100, color="#b3261e", ls="--", lw=1.2, label=f"no bias ({pb['expected_first'] * 100:.1f}%)")
    for x, v, mr in zip(xs, pb["first_share"], pb["mean_rank"]):
        ax.text(x, v * 100 + 0.6, f"{v * 100:.0f}%\nmean rank {mr:.2f}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(xs, [f"shown {ordinal(x)}" for x in xs])
    ax.set_ylabel("ranked first (%)")
    ax.set_ylim(0, max(max(pb["first_share"]) * 100 * 1.35, pb["expected_first"] * 200))
    ax.legend(frameon=False, fontsize=8.5, loc="upper right")
    _title(fig, f"Position bias: share of rankings won by the candidate at each display position\n"
                 f"{_n_text(pb['n_rankings'], 'complete rankings')} · χ² = {pb['chi2']:.1f}, {_p(pb['p_value'])}")
    return fig


def metric_agreement(payload):
    rows = payload["metrics"]
    fig = _fig(8.0, 0.7 * len(rows) + 1.8)
    ax = fig.add_subplot()
    ys = list(range(len(rows)))[::-1]
    for y, r in zip(ys, rows):
        if _ok(r["item_tau_mean"]):
            ax.barh(y + 0.18, r["item_tau_mean"], height=0.34, color=ACCENT)
            lo, hi = r["item_tau_ci"]
            if _ok(lo) and _ok(hi):
                ax.plot([lo, hi], [y + 0.18, y + 0.18], color="#1d232a", lw=1.2)
        if _ok(r["system_tau"]):
            ax.barh(y - 0.18, r["system_tau"], height=0.34, color="#e0a030")
    ax.axvline(0, color="#5b6672", lw=0.8)
    ax.set_xlim(-1, 1)
    ax.set_yticks(ys, [f"{r['metric']} ({'↑' if r['higher_is_better'] else '↓'} better)\n"
                       f"{r['item_tau_n']} items, {r['system_n']} systems" for r in rows])
    ax.set_xlabel("Kendall τ between the human ordering and the metric's ordering (1 = same order)")
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(color=ACCENT, label="item level: mean τ over items (line: 95% CI)"),
                       Patch(color="#e0a030", label="system level τ")],
              frameon=False, fontsize=8.5, loc="lower left")
    s = _protocol_first(payload)
    source = (f"{_protocol_n(s).split(' · ')[0]} (worth; per item: share won or picked)" if s
              else f"{_n_text(payload['n_rankings'])} (mean rank)")
    _title(fig, f"Human vs metric agreement\nhuman order from {source}")
    return fig


def rater_aware(payload):
    """Worths under the plain and the rater-aware fit side by side, and every rater's reliability η."""
    ra = payload["rater_aware"]
    order = _ranked_order(payload)
    rows = {row["system"]: row for row in payload["summary"]}
    fig = _fig(10.5, max(0.5 * len(order), 0.16 * len(ra["raters"]) * 0.5) + 2.0)
    ax, bx = fig.subplots(1, 2, width_ratios=[1.1, 1])
    ys = list(range(len(order)))[::-1]
    for y, j in zip(ys, order):
        for dy, v, ci, col, lab in ((0.16, rows[j].get("p_first"), rows[j].get("p_first_ci"), "#9aa4ae", "unweighted"),
                                    (-0.16, ra["p_first"][j], [ra["p_first_ci"][0][j], ra["p_first_ci"][1][j]], ACCENT,
                                     "rater-aware")):
            if not _ok(v):
                continue
            if ci and _ok(ci[0]) and _ok(ci[1]):
                ax.plot([ci[0] * 100, ci[1] * 100], [y + dy] * 2, color=col, lw=2.2, solid_capstyle="butt")
            ax.plot([v * 100], [y + dy], "o", color=col, ms=5.5, label=lab if y == ys[0] else None, zorder=3)
    ax.set_yticks(ys, [_label(payload, j) for j in order])
    ax.set_xlabel("P(ranked first) under the fit (%)")
    ax.legend(frameon=False, fontsize=8.5, loc="lower right")
    ax.grid(axis="x", color="#eceff2", lw=0.8)
    ax.set_title("Worths, both fits", fontsize=10, loc="left")
    raters = [r for r in ra["raters"] if _ok(r.get("eta"))]
    raters.sort(key=lambda r: r["eta"])
    att = payload.get("attention") or {}
    for i, r in enumerate(raters):
        lo, hi = (r.get("eta_ci") or [None, None])
        failed = (att.get(str(r["rater"])) or {}).get("failed", 0) > 0
        col = "#c0392b" if failed else ACCENT
        if _ok(lo) and _ok(hi):
            bx.plot([i, i], [lo, hi], color=col, lw=1.2, alpha=0.7)
        bx.plot([i], [r["eta"]], "o", color=col, ms=3.5)
    bx.set_ylim(-0.02, 1.02)
    bx.set_xlabel("raters, least reliable first (red: failed an attention check)")
    bx.set_ylabel("η = P(a ranking is informative)")
    bx.set_xticks([])
    bx.set_title("Rater reliability with 95% interval", fontsize=10, loc="left")
    pos = ra.get("position") or {}
    extra = ""
    if pos:
        fs = pos.get("first_share") or []
        extra = (f" · random rankings that follow the display: {100 * (pos.get('share_positional') or 0):.0f}%, "
                 f"first-shown put first {100 * (fs[0] or 0):.0f}% of those")
    _title(fig, "Rater-aware Plackett–Luce: each rater informative with probability η, random otherwise\n"
                f"{_n_text(payload['n_rankings'])} · {ra['bootstrap']['n_boot']} cluster-bootstrap resamples{extra}")
    return fig


# ---------------------------------------------------------------- registry
def _protocol_first(payload):
    """The first criterion's summary of a choice protocol (pairwise, best of N), or None."""
    pr = payload.get("protocol_results") or {}
    if not pr.get("choice") or not pr.get("criteria"):
        return None
    s = (pr.get("by_criterion") or {}).get(pr["criteria"][0]["key"])
    return s if s and s.get("fitted") else None


def _protocol_view(payload, s):
    """The summary in the shape _ci_plot reads: fitted systems ordered by worth, best first."""
    rows = [{**r, "mean_rank": -(r["share"] or 0.0)} for r in s["systems"]]
    return {"labels": payload["labels"], "ranked_systems": s["fitted_systems"], "summary": rows}


def _protocol_n(s):
    what = "answers"
    b = s.get("bootstrap") or {}
    n = round(s["n_answers"]) if "n_answers" in s else s.get("n_tasks")
    return f"{_n_text(n, 'accepted ' + what)} · bootstrap over raters × items, {b.get('n_boot', 0)} resamples"


def protocol_worth(payload):
    s = _protocol_first(payload)
    model = "Bradley–Terry with ties (Davidson)" if s["protocol"] == "pairwise" else "Plackett–Luce top-1 (best of N)"
    k = len(s["fitted_systems"])
    return _ci_plot(_protocol_view(payload, s), "share", f"{model} worth share with {_level(payload)}\n{_protocol_n(s)}",
                    "worth share: softmax of the log-worths (%)", scale=100.0, xlim=(0, None), ref=100.0 / k,
                    ref_label="equal worth", fmt="{:.1f}")


def protocol_shares(payload):
    """Per system, how its comparisons or showings were answered, as stacked shares."""
    s = _protocol_first(payload)
    view = _protocol_view(payload, s)
    order = _ranked_order(view)
    rows = {r["system"]: r for r in s["systems"]}
    if s["protocol"] == "pairwise":
        parts = [("preferred", lambda r: r["wins"], ACCENT), ("about the same", lambda r: r["ties"], "#9aa4ae"),
                 ("both bad", lambda r: r["both_bad"], "#c0504d"), ("the other preferred", lambda r: r["losses"], "#dfe5ec")]
        total = lambda r: r["n_comparisons"]
    else:
        parts = [("picked", lambda r: r["n_picked"], ACCENT),
                 ("all good", lambda r: (r["all_good_share"] or 0) * r["n_shown"], "#6aa84f"),
                 ("all bad", lambda r: (r["all_bad_share"] or 0) * r["n_shown"], "#c0504d"),
                 ("another picked", lambda r: r["n_shown"] * (1 - (r["pick_share"] or 0) - (r["all_good_share"] or 0)
                                                              - (r["all_bad_share"] or 0)), "#dfe5ec")]
        total = lambda r: r["n_shown"]
    fig = _fig(8.0, 0.5 * len(order) + 1.9)
    ax = fig.add_subplot()
    ys = list(range(len(order)))[::-1]
    lefts = [0.0] * len(order)
    for label, get, color in parts:
        widths = [100 * get(rows[j]) / (total(rows[j]) or 1) for j in order]
        ax.barh(ys, widths, left=lefts, color=color, label=label, height=0.6)
        lefts = [a + b for a, b in zip(lefts, widths)]
    ax.set_yticks(ys, [_label(payload, j) for j in order])
    ax.set_xlim(0, 100)
    ax.set_xlabel("share of the system's " + ("comparisons" if s["protocol"] == "pairwise" else "showings") + " (%)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.25 if len(order) > 2 else -0.4), ncol=4, frameon=False, fontsize=8.5)
    _title(fig, "How each system's " + ("comparisons" if s["protocol"] == "pairwise" else "showings") +
           f" were answered\n{_protocol_n(s)}")
    return fig


def _have_comparison(p):
    return len(p.get("ranked_systems") or []) >= 2 and p.get("summary") and p.get("win")


FIGURES = {
    "rank_distribution": ("Rank distribution", rank_distribution, lambda p: bool(p.get("histogram")) and _have_comparison(p)),
    "mean_rank": ("Mean rank with CI", mean_rank, _have_comparison),
    "pl_worth": ("Plackett–Luce worth with CI", pl_worth, lambda p: _have_comparison(p) and bool(p.get("pl"))),
    "win_rate": ("Win-rate heat map", win_rate, _have_comparison),
    "cd_diagram": ("Critical-difference diagram", cd_diagram, lambda p: bool(p.get("friedman"))),
    "agreement": ("Rater agreement", agreement, lambda p: bool(p.get("kendall_w"))),
    "position_bias": ("Position bias", position_bias, lambda p: bool(p.get("position_bias"))),
    "metric_agreement": ("Human vs metric", metric_agreement, lambda p: bool(p.get("metrics"))),
    "rater_aware": ("Rater-aware fit", rater_aware, lambda p: _have_comparison(p) and bool(p.get("rater_aware"))),
    "protocol_worth": ("Worth share with CI", protocol_worth, lambda p: _protocol_first(p) is not None),
    "protocol_shares": ("Answers per system", protocol_shares, lambda p: _protocol_first(p) is not None),
}


PROTOCOL_FIGURES = ("protocol_worth", "protocol_shares")  # pairwise and best of N only, never a ranking study


def available(payload) -> list[str]:
    return [name for name, (_, _, ok) in FIGURES.items() if ok(payload)]


def build(payload, name):
    if name not in FIGURES or not FIGURES[name][2](payload):
        raise KeyError(name)
    with matplotlib.rc_context({**RC, "svg.hashsalt": f"motioneval-{name}"}):
        return FIGURES[name][1](payload)


def to_svg(fig, name="fig") -> str:
    buf = io.StringIO()
    with matplotlib.rc_context({**RC, "svg.hashsalt": f"motioneval-{name}"}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    svg = buf.getvalue()
    # Inline-ready: no XML prolog/doctype; ids prefixed so several figures can share one page.
    svg = svg[svg.index("<svg"):]
    # matplotlib's RDF/Dublin Core block is not valid inside HTML (the Nu Html Checker rejects every element).
    svg = re.sub(r"\s*<metadata>.*?</metadata>", "", svg, count=1, flags=re.DOTALL)
    svg = re.sub(r'id="([^"]+)"', rf'id="{name}-\1"', svg)
    svg = re.sub(r'url\(#([^)]+)\)', rf'url(#{name}-\1)', svg)
    svg = re.sub(r'xlink:href="#([^"]+)"', rf'xlink:href="#{name}-\1"', svg)
    svg = re.sub(r'href="#([^"]+)"', rf'href="#{name}-\1"', svg) if 'xlink:href' not in svg else svg
    return svg


def to_png(fig, dpi=200) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def render_all(payload) -> dict:
    return {name: to_svg(build(payload, name), name) for name in available(payload)}


def standalone_svg(inline_svg: str) -> str:
    return '<?xml version="1.0" encoding="utf-8" standalone="no"?>\n' + inline_svg
