"""The study planner page (`/results/<slug>/planner/`): how many raters a study needs, before publishing or
after a pilot. Owned by the results app; the study page links to it."""
from __future__ import annotations

import numpy as np
from django.shortcuts import render

from backend.studies.access import VIEW, study_view

from .aggregation import planner
from .figures import RC, _fig, to_svg


def _float_list(text, default):
    try:
        vals = [float(x) for x in str(text).replace(";", ",").split(",") if x.strip()]
        return vals or default
    except ValueError:
        return default


def curve_svg(p: planner.Plan, target: float | None, labels) -> str:
    import matplotlib

    with matplotlib.rc_context(RC):
        fig = _fig(7.5, 3.6)
        ax = fig.add_subplot()
        xs = [pt.n_raters for pt in p.points]
        hw = np.array([pt.half_width for pt in p.points])
        ax.plot(xs, np.nanmax(hw, axis=1), "o-", color="#2f6fdb", label="widest system")
        ax.plot(xs, np.nanmin(hw, axis=1), "o--", color="#9aa4ae", label="narrowest system")
        if target:
            ax.axhline(target, color="#c0392b", lw=1, ls=":", label=f"target ±{target:g}")
        ax.set_xscale("log")
        ax.set_xlabel(f"raters ({p.n_items} items, {p.items_per_rater} per rater)")
        ax.set_ylabel("95% half-width of a log-worth")
        ax.legend(frameon=False, fontsize=8.5)
        ax.grid(color="#eceff2", lw=0.8)
        fig.suptitle(f"Predicted interval half-width, {p.n_sims} simulated studies per point", x=0.01, ha="left",
                     fontsize=11, fontweight="bold")
        return to_svg(fig, "planner")


def pilot_fit(sd):
    """The pilot's worth fit in the study's own protocol (first question), or None before any answer."""
    from backend.raters import answers

    from . import protocols
    from .aggregation import best_of_n as bn
    from .aggregation import pairwise as pw
    from .aggregation import plackett_luce as pl

    study = sd.study
    if not answers.is_choice(study):
        return pl.fit(sd.data) if sd.data.m else None
    key = answers.first_key(study)
    if study.protocol == study.Protocol.PAIRWISE:
        d = protocols.pairwise_data(sd, key)
        return pw.fit(d) if d.m else None
    d = protocols.best_of_n_data(sd, key)
    return bn.fit(d) if d.m else None


@study_view(VIEW)
def planner_page(request, study):
    from backend.studies.protocols import shown_per_task

    from .computing import load

    q = request.GET
    n_items = max(1, int(q.get("items") or study.items.filter(is_gold=False, check_kind="").count() or 20))
    per_rater = max(1, int(q.get("per_rater") or getattr(study, "items_per_assignment", 0) or 10))
    target = float(q.get("target") or 0.3)
    item_sd = float(q.get("item_sd") or 0.0)
    n_sys = max(2, int(q.get("systems") or study.candidates_per_item or 6))
    gaps = _float_list(q.get("gaps"), [0.3] * (n_sys - 1))
    source = "assumed"
    sd = load(study)
    fit = pilot_fit(sd)
    # The choice protocols are planned as what their tasks show (pairwise: 2 of the systems), not as rankings.
    shown = shown_per_task(study, n_sys) if study.protocol != study.Protocol.RANKING else None
    labels = [s.name for s in sd.systems]
    current = len(np.unique(sd.data.raters)) if sd.data.m else 0
    if fit is not None and len(fit.systems) >= 2 and q.get("use") != "assumed":
        theta = fit.theta
        labels = [labels[j] for j in fit.systems]
        source = "pilot"
    else:
        theta = planner.worths_from_gaps(gaps)
        labels = [f"system {j + 1}" for j in range(len(theta))]
    pair = None
    if q.get("a") and q.get("b"):
        a, b = int(q["a"]), int(q["b"])
        if 0 <= a < len(theta) and 0 <= b < len(theta) and a != b:
            pair = (a, b)
    shown = None if shown is None else min(shown, len(theta))
    p = planner.plan(theta, n_items, per_rater, n_sims=30, item_sd=item_sd, pair=pair, seed=int(study.seed or 0),
                     shown=shown)
    meets = p.first_meeting(target_half_width=target)
    power_meets = p.first_meeting(target_power=float(q.get("power") or 0.8)) if pair else None
    ctx = {"study": study, "plan": p, "shown": shown, "target": target, "meets": meets, "source": source, "labels": labels,
           "theta": theta, "current_raters": current, "more": None if meets is None else max(0, meets.n_raters - current),
           "svg": curve_svg(p, target, labels), "n_items": n_items, "per_rater": per_rater, "item_sd": item_sd,
           "gaps": ", ".join(f"{g:g}" for g in gaps), "pair": pair, "power_meets": power_meets,
           "pair_names": [labels[i] for i in pair] if pair else [],
           "rows": [{"pt": pt, "widest": float(np.nanmax(pt.half_width))} for pt in p.points]}
    return render(request, "results/planner.html", ctx)
