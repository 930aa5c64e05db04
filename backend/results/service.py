"""Compute-or-fetch for the results page: small studies inline, large ones in a `web`-queue Celery task.

Settings (Django settings or environment variables of the same name):
- RESULTS_INLINE_MAX_RANKINGS (default 5000): studies with more accepted rankings aggregate in Celery.
"""
from __future__ import annotations

import logging

from django.db import IntegrityError, transaction

from .computing import load, run_and_store, setting
from .loading import StudyData
from .models import AggregateResult
from .tasks import aggregate_study

log = logging.getLogger(__name__)


def inline_limit() -> int:
    return setting("RESULTS_INLINE_MAX_RANKINGS", 5000)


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
