"""Compute-or-fetch for the results page: small studies inline, large ones in a `web`-queue Celery task.

Settings (Django settings or environment variables of the same name):
- RESULTS_INLINE_MAX_RANKINGS (default 5000): studies with more accepted rankings aggregate in Celery.
- RESULTS_BOOTSTRAP (default 1000): bootstrap resamples.
- RESULTS_BOOTSTRAP_SCHEME (default "raters+items").
"""
from __future__ import annotations

import logging
import os
import time

from django.conf import settings
from django.db import IntegrityError, transaction
from django.utils import timezone

from .aggregation import analyse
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
            "seed": int(study.seed or 0) % (2 ** 32), "level": 0.95, "alpha_test": 0.05}


def inline_limit() -> int:
    return setting("RESULTS_INLINE_MAX_RANKINGS", 5000)


def load(study) -> StudyData:
    return load_study(study, analysis_params(study))


def compute_payload(sd: StudyData, progress=None) -> dict:
    """The analysis plus the labels the page and exports need (all JSON)."""
    p = sd.params
    labels = [s.name for s in sd.systems] or ["(no systems yet)"]
    payload = analyse(sd.data, labels=labels, n_boot=p["n_boot"], scheme=p["scheme"], seed=p["seed"], level=p["level"],
                      alpha_test=p["alpha_test"], metrics=sd.metrics, progress=progress)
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
    payload["fingerprint"] = sd.fingerprint
    payload["task_ids"] = sd.task_ids
    return payload


def run_and_store(result: AggregateResult, sd: StudyData, progress=None) -> AggregateResult:
    """Compute, render the figures and store them in `result` (status done, or failed with the error)."""
    from .figures import render_all

    t0 = time.perf_counter()
    result.status = AggregateResult.Status.RUNNING
    result.save(update_fields=["status"])
    try:
        payload = compute_payload(sd, progress=progress)
        result.figures = render_all(payload)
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


def _row(sd: StudyData) -> tuple[AggregateResult, bool]:
    try:
        with transaction.atomic():
            return AggregateResult.objects.get_or_create(study=sd.study, fingerprint=sd.fingerprint,
                                                         defaults={"n_rankings": sd.n_accepted})
    except IntegrityError:
        return AggregateResult.objects.get(study=sd.study, fingerprint=sd.fingerprint), False


def get_results(study, inline: bool | None = None, sd: StudyData | None = None) -> tuple[AggregateResult, StudyData]:
    """The stored result for the study's current data. Not stored yet: compute it here when the study is
    small (or inline=True), otherwise queue the Celery task once and return the queued row."""
    sd = sd or load(study)
    result, created = _row(sd)
    if result.status == AggregateResult.Status.DONE:
        return result, sd
    if inline or (inline is None and sd.n_accepted <= inline_limit()):
        return run_and_store(result, sd), sd
    if created:
        queue(result, sd.params)
    return result, sd


def queue(result: AggregateResult, params: dict | None = None) -> None:
    from .tasks import aggregate_study

    result.total = 0
    result.done = 0
    try:
        async_result = aggregate_study.apply_async(args=[result.study_id, result.fingerprint, params or {}],
                                                   queue="web", retry=False)
        result.task_id = async_result.id
        result.status = AggregateResult.Status.QUEUED
        result.save(update_fields=["task_id", "status", "done", "total"])
    except Exception as exc:  # noqa: BLE001 — any broker failure: say so on the page, offer "compute here"
        log.warning("could not queue aggregation: %s", exc)
        result.status = AggregateResult.Status.FAILED
        result.error = f"Could not reach the task queue ({type(exc).__name__}). Compute the results on this page instead."
        result.save(update_fields=["status", "error", "done", "total"])
