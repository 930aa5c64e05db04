"""Computing a study's results: the analysis parameters, the aggregation with its labels, and storing it
with its figures in an AggregateResult row. Used inline by the results pages (backend.results.service)
and by the `web`-queue task (backend.results.tasks).

Settings (Django settings or environment variables of the same name):
- RESULTS_BOOTSTRAP (default 1000): bootstrap resamples.
- RESULTS_BOOTSTRAP_SCHEME (default "raters+items").
- RESULTS_RATER_AWARE (default 1): also fit the rater-aware Plackett–Luce model (aggregation/rater_aware.py).
"""
from __future__ import annotations

import logging
import os
import time

import numpy as np
from django.conf import settings
from django.utils import timezone

from . import protocols
from .aggregation import analyse, clean, plackett_luce, rater_aware
from .figures import render_all
from .loading import EXCLUDED_STATUSES, StudyData, load_study
from .models import AggregateResult

log = logging.getLogger(__name__)


def setting(name: str, default):
    value = getattr(settings, name, None)
    if value is None:
        value = os.environ.get(name)
    if value is None:
        return default
    return type(default)(value)


def analysis_params(study) -> dict:
    return {"n_boot": setting("RESULTS_BOOTSTRAP", 1000), "scheme": setting("RESULTS_BOOTSTRAP_SCHEME", "raters+items"),
            "seed": int(study.seed or 0) % (2 ** 32), "level": 0.95, "alpha_test": 0.05,
            "rater_aware": setting("RESULTS_RATER_AWARE", 1)}


def quiz_scores(sd: StudyData) -> dict:
    """rater index -> share of gold quiz questions answered right (raters who took the quiz)."""
    from backend.raters.models import Qualification

    index = {r.id: k for k, r in enumerate(sd.raters)}
    rows = Qualification.objects.filter(study=sd.study, via=Qualification.Via.QUIZ, rater_id__in=list(index))
    return {index[q.rater_id]: float(q.score) for q in rows if q.score is not None}


def rater_aware_payload(sd: StudyData, payload: dict) -> dict | None:
    """The rater-aware fit beside the plain one (None when there is nothing to compare)."""
    if not payload.get("pl") or len(payload.get("ranked_systems") or []) < 2:
        return None
    p = sd.params
    base = plackett_luce.fit(sd.data)
    tau = [r.get("tau") for r in payload.get("raters") or []]
    out = rater_aware.summarise(sd.data, payload["labels"], n_boot=p["n_boot"], seed=p["seed"], level=p["level"],
                                attention=sd.attention, quiz=quiz_scores(sd), tau=tau, base=base)
    return clean(out)


def load(study) -> StudyData:
    return load_study(study, analysis_params(study))


def compute_payload(sd: StudyData, progress=None) -> dict:
    """The analysis plus the labels the page and exports need (all JSON)."""
    p = sd.params
    labels = [s.name for s in sd.systems] or ["(no systems yet)"]
    choice = protocols.is_choice(sd.study)
    # A choice protocol has no rankings: the ranking analysis runs on none, and its section replaces it.
    data = sd.data.subset(np.zeros(sd.data.m, dtype=bool)) if choice else sd.data
    payload = analyse(data, labels=labels, n_boot=p["n_boot"], scheme=p["scheme"], seed=p["seed"], level=p["level"],
                      alpha_test=p["alpha_test"], metrics=None if choice else sd.metrics, progress=progress)
    payload["protocol_results"] = protocols.payload(sd, sd.twins)
    if choice:
        payload["messages"] = [m for m in payload["messages"] if m["key"] != "no_rankings"]
        payload["metrics"] = payload["protocol_results"]["metrics"]
        payload["n_raters"] = len(np.unique(sd.data.raters)) if sd.data.m else 0
        payload["n_items"] = len(np.unique(sd.data.items)) if sd.data.m else 0
        first = payload["protocol_results"]["by_criterion"][payload["protocol_results"]["criteria"][0]["key"]]
        payload["raters"] = [{"rater": r["rater"], "tau": r["tau"], "n_tau": round(r["n"])} for r in first["raters"]]
    payload["systems_meta"] = [{"id": s.id, "name": s.name, "kind": s.kind, "kind_label": s.get_kind_display()}
                               for s in sd.systems]
    payload["items_meta"] = [{"id": it.id, "external_id": it.external_id} for it in sd.items]
    payload["raters_meta"] = [{"id": r.id, "label": f"{r.provider}:{r.external_id}", "assignment_id": a.id,
                               "review": a.review, "status": a.status}
                              for r, a in zip(sd.raters, sd.assignments)]
    payload["status_counts"] = sd.status_counts
    payload["excluded"] = [{"status": s, "label": label, "count": sd.status_counts.get(s, 0)} for s, label in EXCLUDED_STATUSES]
    payload["n_excluded"] = sd.n_excluded
    payload["n_pending"] = sd.status_counts.get("pending", 0)
    payload["attention"] = {str(k): v for k, v in sd.attention.items()}
    payload["per_rater_status"] = {str(k): v for k, v in sd.per_rater_status.items()}
    payload["params"] = p
    payload["rater_aware"] = rater_aware_payload(sd, payload) if p.get("rater_aware", 1) else None
    payload["fingerprint"] = sd.fingerprint
    payload["task_ids"] = sd.task_ids
    return payload


def candidate_words(study, limit: int = 500) -> list[dict]:
    """Model captions realised at generation, with the model's own words (Candidate.raw_text), for the page."""
    from backend.studies.models import Candidate

    rows = (Candidate.objects.filter(item__study=study).exclude(raw_text="").select_related("item", "system")
            .order_by("item_id", "system_id")[:limit])
    return [{"item": c.item.external_id or str(c.item_id), "system": c.system.name, "text": c.text,
             "raw_text": c.raw_text} for c in rows]


def run_and_store(result: AggregateResult, sd: StudyData, progress=None) -> AggregateResult:
    """Compute, render the figures and store them in `result` (status done, or failed with the error)."""
    t0 = time.perf_counter()
    result.status = AggregateResult.Status.RUNNING
    result.save(update_fields=["status"])
    try:
        payload = compute_payload(sd, progress=progress)
        result.figures = render_all(payload)
        from .views import page_data  # here: the views import this module

        # what the page shows, beside its figures: its first load then renders stored rows (issue 18, point 13)
        payload["page"] = page_data(payload, candidate_words(sd.study))
        result.payload = payload
        result.status = AggregateResult.Status.DONE
        result.error = ""
    except Exception as exc:  # stored and shown on the page; the traceback goes to the log
        log.exception("aggregation of %s failed", sd.study.slug)
        result.status = AggregateResult.Status.FAILED
        result.error = f"{type(exc).__name__}: {exc}"
    result.seconds = time.perf_counter() - t0
    result.finished_at = timezone.now()
    result.n_rankings = sd.n_accepted
    result.save()
    if result.status == AggregateResult.Status.DONE:
        AggregateResult.objects.filter(study=sd.study).exclude(pk=result.pk).filter(
            status__in=[AggregateResult.Status.DONE, AggregateResult.Status.FAILED]).delete()
    return result
