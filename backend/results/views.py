"""The results page, its figures, exports, metric upload and progress endpoint (researchers only)."""
from __future__ import annotations

import logging

from django.contrib import messages
from django.http import Http404, HttpResponse, JsonResponse
from django.shortcuts import redirect, render
from django.urls import reverse
from django.utils.safestring import mark_safe
from django.views.decorators.http import require_POST

from backend.studies.access import EDIT, VIEW, study_view

from . import computing, exports, figures, protocols, service
from .loading import EXCLUDED_STATUSES
from .metric_upload import parse_and_store
from .models import AggregateResult, MetricScore

FIGURE_TEXT = {
    "rank_distribution": ("Rank distribution", "rank histogram",
                          ("For each system, the share of the accepted rankings that placed it 1st, 2nd, … — the figure "
                          "the TM2T/T2M papers report.")),
    "mean_rank": ("Mean rank with confidence intervals", "mean rank",
                  "Mean position (1 = best) with 95% cluster-bootstrap intervals (raters and items resampled)."),
    "pl_worth": ("Plackett–Luce worth with confidence intervals", "Plackett–Luce worth",
                 ("Worth under the fitted Plackett–Luce model, shown as the probability of being ranked first, with "
                 "95% cluster-bootstrap intervals; the centred log-worths are in the table.")),
    "win_rate": ("Pairwise win rates", "pairwise win rate",
                 ("Share of the rankings listing both systems that put the row system above the column system "
                 "(every ranking contributes all its pairs; the two cells of a pair sum to 100%).")),
    "cd_diagram": ("Critical-difference diagram", "Friedman average rank over items",
                   ("Average within-item rank (each item's raters averaged first); systems joined by a bar are not "
                   "significantly different by the Nemenyi test.")),
    "agreement": ("Rater agreement", "Kendall's W and leave-one-out τ",
                  ("Left: Kendall's W among each item's raters (chance level ≈ 1/k). Right: each rater's mean Kendall "
                  "τ with the consensus of the other raters of the same items.")),
    "position_bias": ("Position bias", "first place by display position",
                      ("How often the candidate shown at each display position was ranked first; with randomised or "
                      "counterbalanced orders this should be flat.")),
    "rater_aware": ("Rater-aware Plackett–Luce", "rater-aware PL worth and rater reliability",
                    ("Left: P(ranked first) under the plain fit (grey) and under the rater-aware fit (blue), in which "
                     "each rater's ranking is informative with probability η and random otherwise (uniform, or "
                     "following the display order), with 95% cluster-bootstrap intervals. Right: each rater's η.")),
    "protocol_worth": ("Worth with confidence intervals", "worth share",
                       ("Each system's worth under the protocol's model — Bradley–Terry with ties (Davidson) for "
                        "pairwise answers, Plackett–Luce top-1 for best of N — as its share of the total worth, with "
                        "95% cluster-bootstrap intervals (raters and items resampled); the log-worths are in the table.")),
    "protocol_shares": ("Answers per system", "share of answers",
                        ("How the comparisons (pairwise) or showings (best of N) of each system were answered: "
                         "preferred or picked, about the same, all good, both or all bad, or the other way.")),
    "metric_agreement": ("Human vs automatic metrics", "Kendall τ, human vs metric",
                         ("Kendall τ between the human ordering (mean rank) and each metric's ordering: averaged over "
                         "items, and over the systems' overall scores.")),
}
EXPORTS = {
    "rankings.csv": ("text/csv", "Raw rankings (one row per task, CSV)"),
    "rankings.json": ("application/json", "Raw rankings (JSON)"),
    "candidates.csv": ("text/csv", "Candidates: the text raters saw and the model's own words (CSV)"),
    "summary.csv": ("text/csv", "Per-system summary with CIs (CSV)"),
    "summary.json": ("application/json", "Per-system summary with CIs and tests (JSON)"),
    "paper_histogram.csv": ("text/csv", "Paper table, rank-histogram style (CSV)"),
    "paper_histogram.tex": ("text/plain", "Paper table, rank-histogram style (LaTeX)"),
    "paper_pairwise.csv": ("text/csv", "Paper table, pairwise-preference style (CSV)"),
    "paper_pairwise.tex": ("text/plain", "Paper table, pairwise-preference style (LaTeX)"),
    "snapshot.json": ("application/json", "Frozen study snapshot with content hash (JSON)"),
    "answers.csv": ("text/csv", "Raw answers of every protocol, one row per task and question (CSV)"),
    "answers.json": ("application/json", "Raw answers of every protocol (JSON)"),
    "preferences.jsonl": ("application/jsonl", "Preference pairs for DPO / reward-model training (JSON lines)"),
    "protocol_summary.json": ("application/json", "This protocol's statistics: worths, shares, criteria, mixed design (JSON)"),
}
log = logging.getLogger(__name__)
PAYLOAD_EXPORTS = {"summary.csv", "summary.json", "paper_histogram.csv", "paper_histogram.tex",
                   "paper_pairwise.csv", "paper_pairwise.tex"}



def review_url(study, assignment_id):
    """Link to the researcher's review of an assignment."""
    return reverse("review:assignment", kwargs={"slug": study.slug, "pk": assignment_id})


def _rater_rows(payload):
    stats = {r["rater"]: r for r in payload.get("raters") or []}
    rows = []
    for r, meta in enumerate(payload.get("raters_meta") or []):
        st = (payload.get("per_rater_status") or {}).get(str(r), {})
        att = (payload.get("attention") or {}).get(str(r), {})
        s = stats.get(r, {})
        excluded = {k: v for k, v in st.items() if k not in ("accepted", "pending")}
        flags = []
        if s.get("tau") is not None and s["tau"] < 0:
            flags.append("disagrees with the consensus")
        if s.get("time_z") is not None and s["time_z"] < -2:
            flags.append("much faster than others")
        if att.get("failed"):
            flags.append("failed an attention check")
        rows.append({"index": r, "label": meta["label"], "review": meta["review"], "assignment_id": meta["assignment_id"],
                     "accepted": st.get("accepted", 0),
                     "excluded": sum(excluded.values()), "excluded_detail": excluded, "pending": st.get("pending", 0),
                     "att_passed": att.get("passed", 0), "att_failed": att.get("failed", 0),
                     "tau": s.get("tau"), "n_tau": s.get("n_tau", 0), "median_seconds": s.get("median_seconds"),
                     "time_z": s.get("time_z"), "flags": flags})
    rows.sort(key=lambda x: (x["tau"] is None, x["tau"] if x["tau"] is not None else 0, x["label"]))
    return rows


def _figure_n(payload, name):
    if name.startswith("protocol_"):
        return figures._protocol_n(figures._protocol_first(payload)).split(" · ")[0].removeprefix("N = ")
    if name == "cd_diagram":
        return f"{payload['friedman']['n_items']} items ({payload['n_complete']} complete rankings)"
    if name in ("agreement", "position_bias"):
        n = (payload.get("kendall_w") or {}).get("n_rankings") if name == "agreement" else payload["position_bias"]["n_rankings"]
        return f"{n} complete rankings"
    return f"{payload['n_rankings']} accepted rankings"


def build_context(study, result: AggregateResult, sd) -> dict:
    ctx = {"study": study, "result": result, "n_accepted": sd.n_accepted, "n_excluded": sd.n_excluded,
           "status_counts": sd.status_counts, "n_pending": sd.status_counts.get("pending", 0),
           "study_url": reverse("studies:detail", kwargs={"slug": study.slug}),
           "review_index_url": reverse("review:list", kwargs={"slug": study.slug}),
           "inline_limit": service.inline_limit(), "choice_protocol": protocols.is_choice(study)}
    excluded = [{"label": label, "count": sd.status_counts.get(s, 0)} for s, label in EXCLUDED_STATUSES]
    ctx["excluded"] = excluded
    ctx["excluded_shown"] = [e for e in excluded if e["count"]]
    n_att = sum(v["passed"] + v["failed"] for v in sd.attention.values())
    ctx["attention_total"] = n_att
    ctx["attention_failed"] = sum(v["failed"] for v in sd.attention.values())
    if result.status != AggregateResult.Status.DONE:
        return ctx
    p = result.payload
    ctx["payload"] = p
    ctx["messages_list"] = p.get("messages", [])
    ctx["has_comparison"] = bool(p.get("summary")) and bool(p.get("win"))
    # The rows and figure list were written by the aggregation (computing.run_and_store) beside the SVGs, so the
    # first load of a result does no analysis work; a row stored before that has them built here.
    page = p.get("page") or page_data(p)
    ctx["summary"] = page["summary"]
    ctx["never_ranked"] = page["never_ranked"]
    figs = []
    for f in page["figures"]:
        svg = (result.figures or {}).get(f["name"])
        if not svg:
            continue
        figs.append({**f, "svg": mark_safe(svg),
                     "svg_url": reverse("results:figure", kwargs={"slug": study.slug, "name": f["name"], "fmt": "svg"}),
                     "png_url": reverse("results:figure", kwargs={"slug": study.slug, "name": f["name"], "fmt": "png"})})
    ctx["figures"] = figs
    ctx["wilcoxon"] = page["wilcoxon"]
    ctx["friedman"] = p.get("friedman")
    ctx["kendall_w"] = p.get("kendall_w")
    if page["position_rows"] is not None:
        ctx["position_rows"] = page["position_rows"]
    ctx["position_bias"] = p.get("position_bias")
    ctx["candidate_words"] = page.get("candidate_words") or []
    ctx["metric_rows"] = p.get("metrics") or []
    ctx["metric_names"] = sorted(set(MetricScore.objects.filter(study=study).values_list("metric", flat=True)))
    ctx["raters"] = [{**r, "review_url": review_url(study, r["assignment_id"])} for r in page["raters"]]
    ctx["protocol"] = page.get("protocol")
    ctx["exports"] = [{"name": n, "label": label, "url": reverse("results:export", kwargs={"slug": study.slug, "name": n}),
                       "available": (n not in PAYLOAD_EXPORTS or ctx["has_comparison"])
                       and (n != "protocol_summary.json" or bool(ctx["protocol"]))}
                      for n, (_, label) in EXPORTS.items()]
    ctx["bootstrap"] = p.get("bootstrap")
    ctx["pl"] = p.get("pl")
    ctx["rater_aware"] = page["rater_aware"]
    return ctx


def page_data(p: dict, candidate_words: list | None = None) -> dict:
    """What the results page shows of an analysis payload, as JSON: the ordered summary rows, the figure list
    (the SVGs are stored beside it), the test, position and rater rows, the rater-aware tables and the model
    captions realised from their words. Written by the aggregation (computing.run_and_store) into
    ``payload["page"]``."""
    meta = p.get("systems_meta") or []
    has_comparison = bool(p.get("summary")) and bool(p.get("win"))
    order = figures._ranked_order(p) if has_comparison else []
    rows = {r["system"]: r for r in p.get("summary") or []}
    labels = p.get("labels") or []
    pb = p.get("position_bias")
    return {
        "summary": [{**rows[j], "name": meta[j]["name"], "kind": meta[j]["kind_label"]} for j in order],
        "never_ranked": [labels[j] for j in p.get("never_ranked", []) if j < len(meta)],
        "figures": [{"name": name, "title": FIGURE_TEXT[name][0], "aggregate": FIGURE_TEXT[name][1],
                     "text": FIGURE_TEXT[name][2], "n": _figure_n(p, name)} for name in figures.available(p)],
        "wilcoxon": [{**t, "a_name": labels[t["a"]], "b_name": labels[t["b"]]} for t in p.get("wilcoxon") or []],
        "position_rows": [{"k": k + 1, "first": pb["first_share"][k], "mean_rank": pb["mean_rank"][k]}
                          for k in range(pb["n_positions"])] if pb else None,
        "raters": _rater_rows(p),
        "rater_aware": _rater_aware_context(p, meta),
        "candidate_words": list(candidate_words or []),
        "protocol": protocol_page(p),
    }


def protocol_page(p: dict) -> dict | None:
    """The protocol section's rows (templates/results/_protocol.html), or None for a plain ranking study."""
    pr = p.get("protocol_results")
    if not pr:
        return None
    meta = p.get("systems_meta") or []
    names = [m["name"] for m in meta] or p.get("labels") or []
    questions = {c["key"]: c["question"] for c in pr["criteria"]}
    sections = []
    for key, s in (pr.get("by_criterion") or {}).items():
        fitted = set(s.get("fitted_systems") or [])
        rows = sorted((r for r in s["systems"] if r["system"] in fitted or r.get("n_comparisons") or r.get("n_shown")),
                      key=lambda r: (r["theta"] is None, -(r["theta"] or 0)))
        order = [r["system"] for r in rows]
        matrix = None
        if s["protocol"] == "pairwise":
            m = s["matrix"]
            matrix = [{"name": names[a], "cells": [None if a == b else
                                                   {"n": m["n"][a][b], "win": m["win_share"][a][b],
                                                    "tie": m["tie_share"][a][b], "both_bad": m["both_bad_share"][a][b]}
                                                   for b in order]} for a in order]
        sections.append({"key": key, "question": questions.get(key, ""), "summary": s, "rows": rows,
                         "matrix": matrix, "column_names": [names[j] for j in order]})
    comparison = pr.get("comparison")
    mixed = pr.get("mixed") or []
    return {"protocol": pr["protocol"], "label": pr["protocol_label"], "choice": pr["choice"], "sections": sections,
            "criteria": pr["criteria"], "comparison": _comparison_rows(comparison, questions) if comparison else None,
            "mixed": [_comparison_rows(m, {}) | {k: m[k] for k in ("study", "title", "protocol_label", "n_shared_items")}
                      | {"protocol_short": SHORT_PROTOCOL.get(m["protocol"], m["protocol"])} for m in mixed]}


SHORT_PROTOCOL = {"ranking": "ranking", "pairwise": "pairwise", "best_of_n": "best-of-N"}


def _comparison_rows(c: dict, questions: dict) -> dict:
    keys = c["keys"]
    rows = sorted(({"label": r["label"], "cells": [r[k] for k in keys]} for r in c["systems"]
                   if any(r[k]["theta"] is not None for k in keys)),
                  key=lambda r: (r["cells"][0]["theta"] is None, -(r["cells"][0]["theta"] or 0)))
    heads = [questions.get(k) or k for k in keys]
    return {"heads": heads, "rows": rows, "bootstrap": c["bootstrap"],
            "pairs": [{**pr, "a_label": questions.get(pr["a"]) or pr["a"], "b_label": questions.get(pr["b"]) or pr["b"]}
                      for pr in c["pairs"]]}


def _rater_aware_context(p, meta):
    ra = p.get("rater_aware")
    if not ra:
        return None
    rows = {r["system"]: r for r in p.get("summary") or []}
    systems = [{"name": meta[j]["name"] if j < len(meta) else p["labels"][j], "plain": rows.get(j, {}).get("theta"),
                "plain_ci": rows.get(j, {}).get("theta_ci"), "theta": ra["theta"][j],
                "theta_ci": [ra["theta_ci"][0][j], ra["theta_ci"][1][j]], "p_first": ra["p_first"][j],
                "p_first_ci": [ra["p_first_ci"][0][j], ra["p_first_ci"][1][j]]}
               for j in ra["order"]]
    labels = {r: m["label"] for r, m in enumerate(p.get("raters_meta") or [])}
    att = p.get("attention") or {}
    raters = sorted(({**r, "label": labels.get(r["rater"], f"rater {r['rater'] + 1}"),
                      "att": att.get(str(r["rater"])) or {}} for r in ra["raters"] if r.get("eta") is not None),
                    key=lambda r: r["eta"])
    return {**ra, "system_rows": systems, "rater_rows": raters}


@study_view(VIEW)
def results_page(request, study):
    result, sd = service.get_results(study)
    return render(request, "results/page.html", build_context(study, result, sd))


@study_view(VIEW)
@require_POST
def compute(request, study):
    """Aggregate here and now (e.g. no `web` worker is running)."""
    result, _ = service.get_results(study, inline=True)
    if result.status == AggregateResult.Status.FAILED:
        messages.error(request, f"Aggregation failed: {result.error}")
    return redirect("results:detail", slug=study.slug)


@study_view(VIEW, json=True)
def progress(request, study):
    qs = AggregateResult.objects.filter(study=study)
    rid = request.GET.get("result")
    row = qs.filter(pk=rid).first() if rid and rid.isdigit() else qs.first()
    if row is None:
        # The row was superseded (the data changed while it waited): reloading shows the current state.
        return JsonResponse({"status": "superseded" if rid else "none", "ready": bool(rid), "done": 0, "total": 0,
                             "fraction": 0.0})
    done, total = row.done, row.total
    if row.status in (AggregateResult.Status.QUEUED, AggregateResult.Status.RUNNING) and row.task_id:
        try:
            from celery.result import AsyncResult

            info = AsyncResult(row.task_id).info
            if isinstance(info, dict) and "done" in info:
                done, total = max(done, int(info["done"])), int(info.get("total") or total)
        except Exception as exc:  # noqa: BLE001 — the stored row's progress is enough
            log.debug("no live progress for %s: %s", row.task_id, exc)
    return JsonResponse({"status": row.status, "ready": row.status == AggregateResult.Status.DONE,
                         "failed": row.status == AggregateResult.Status.FAILED, "error": row.error,
                         "done": done, "total": total, "fraction": (done / total) if total else 0.0,
                         "n_rankings": row.n_rankings})


def _done_payload(study):
    result, sd = service.get_results(study, inline=True)
    if result.status != AggregateResult.Status.DONE:
        raise Http404(f"aggregation failed: {result.error}")
    return result, sd


@study_view(VIEW)
def figure(request, study, name, fmt):
    if fmt not in ("svg", "png") or name not in figures.FIGURES:
        raise Http404("unknown figure")
    result, _ = _done_payload(study)
    if name not in figures.available(result.payload):
        raise Http404("this figure is not available for this study yet")
    if fmt == "svg":
        svg = (result.figures or {}).get(name) or figures.to_svg(figures.build(result.payload, name), name)
        resp = HttpResponse(figures.standalone_svg(svg), content_type="image/svg+xml")
    else:
        resp = HttpResponse(figures.to_png(figures.build(result.payload, name)), content_type="image/png")
    resp["Content-Disposition"] = f'attachment; filename="{study.slug}-{name}.{fmt}"'
    return resp


@study_view(VIEW)
def export(request, study, name):
    if name not in EXPORTS:
        raise Http404("unknown export")
    ctype, _ = EXPORTS[name]
    if name == "rankings.csv":
        body = exports.rankings_csv(study)
    elif name == "rankings.json":
        body = exports.rankings_json(study)
    elif name == "candidates.csv":
        body = exports.candidates_csv(study)
    elif name == "snapshot.json":
        body = exports.snapshot_json(study, computing.analysis_params(study))
    elif name in ("answers.csv", "answers.json"):
        body = exports.answers_csv(study) if name == "answers.csv" else exports.answers_json(study)
    elif name == "preferences.jsonl":
        body = exports.preferences_jsonl(study)
    elif name == "protocol_summary.json":
        result, _ = _done_payload(study)
        if not result.payload.get("protocol_results"):
            return HttpResponse("Not available: this study is a ranking of one question without a protocol twin; "
                                "its statistics are in summary.json.\n", status=409,
                                content_type="text/plain; charset=utf-8")
        body = exports.protocol_summary_json(result.payload)
    else:
        result, _ = _done_payload(study)
        p = result.payload
        if not (p.get("summary") and p.get("win")):
            msg = " ".join(m["text"] for m in p.get("messages", [])) or "Nothing to compare yet."
            return HttpResponse(f"Not available yet: {msg}\n", status=409, content_type="text/plain; charset=utf-8")
        style = "histogram" if "histogram" in name else "pairwise"
        body = {"summary.csv": lambda: exports.summary_csv(p), "summary.json": lambda: exports.summary_json(p),
                "paper_histogram.csv": lambda: exports.paper_csv(p, style),
                "paper_pairwise.csv": lambda: exports.paper_csv(p, style),
                "paper_histogram.tex": lambda: exports.paper_latex(p, style),
                "paper_pairwise.tex": lambda: exports.paper_latex(p, style)}[name]()
    resp = HttpResponse(body, content_type=f"{ctype}; charset=utf-8")
    resp["Content-Disposition"] = f'attachment; filename="{study.slug}-{name}"'
    return resp


@study_view(EDIT)
@require_POST
def upload_metrics(request, study):
    f = request.FILES.get("scores")
    if f is None:
        messages.error(request, "Choose a CSV file with columns item, system, metric, value.")
        return redirect("results:detail", slug=study.slug)
    if f.size > computing.setting("MAX_UPLOAD_BYTES", 50 * 1024 * 1024):
        messages.error(request, "That file is larger than the upload limit.")
        return redirect("results:detail", slug=study.slug)
    res = parse_and_store(study, f.read(), direction=request.POST.get("direction", "auto"))
    if res.errors:
        shown = res.errors[:10]
        more = f" … and {len(res.errors) - 10} more" if len(res.errors) > 10 else ""
        messages.error(request, "Nothing was stored. " + " | ".join(shown) + more)
    else:
        messages.success(request, f"Stored {res.stored} scores for {', '.join(res.metrics)}.")
    return redirect(reverse("results:detail", kwargs={"slug": study.slug}) + "#metrics")


@study_view(EDIT)
@require_POST
def delete_metric(request, study):
    metric = request.POST.get("metric", "")
    n, _ = MetricScore.objects.filter(study=study, metric=metric).delete()
    messages.success(request, f"Deleted {n} scores of {metric}." if n else f"No scores named {metric!r}.")
    return redirect(reverse("results:detail", kwargs={"slug": study.slug}) + "#metrics")
