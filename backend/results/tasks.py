"""`web`-queue Celery tasks (the backend's Celery app autodiscovers this module)."""
from __future__ import annotations

import logging
import time

from backend.celery import app
from backend.studies.models import Study

from .computing import analysis_params, run_and_store
from .loading import load_study
from .models import AggregateResult

log = logging.getLogger(__name__)


# Bound to the backend's app, not shared_task: a shared task sends through whichever app is current, and in a
# process that also made another Celery app (a probe, a test's model-worker client) that is the wrong broker.
@app.task(bind=True, name="backend.results.aggregate_study", acks_late=True)
def aggregate_study(self, study_id: int, fingerprint: str, params: dict | None = None) -> dict:
    """Aggregate a study into its AggregateResult row, reporting PROGRESS {done, total} as the bootstrap
    advances. `params` are the analysis parameters of the page that queued it (so the worker's own
    settings do not matter). Idempotent: a row already done is left alone. If the data changed after
    queueing, the current data are aggregated under their own fingerprint and the stale queued row is
    removed (the page then reloads onto the newer result)."""
    study = Study.objects.get(pk=study_id)
    sd = load_study(study, params or analysis_params(study))
    if sd.fingerprint != fingerprint:
        AggregateResult.objects.filter(study=study, fingerprint=fingerprint,
                                       status__in=[AggregateResult.Status.QUEUED, AggregateResult.Status.RUNNING]).delete()
    row, _ = AggregateResult.objects.get_or_create(study=study, fingerprint=sd.fingerprint,
                                                   defaults={"n_rankings": sd.n_accepted})
    if row.status == AggregateResult.Status.DONE:
        return {"status": "done", "fingerprint": row.fingerprint, "skipped": True}
    if self.request.id and row.task_id != self.request.id:
        row.task_id = self.request.id
        row.save(update_fields=["task_id"])
    last = {"t": 0.0}

    def progress(done: int, total: int):
        row.done, row.total = done, total
        now = time.monotonic()
        if done < total and now - last["t"] < 0.25:
            return
        last["t"] = now
        try:
            self.update_state(state="PROGRESS", meta={"done": done, "total": total})
        except Exception as exc:  # noqa: BLE001 — a result-backend hiccup must not lose the aggregation
            log.warning("progress update failed: %s", exc)  # the row below still records progress
        AggregateResult.objects.filter(pk=row.pk).update(done=done, total=total)

    run_and_store(row, sd, progress=progress)
    return {"status": row.status, "fingerprint": row.fingerprint, "requested": fingerprint, "seconds": row.seconds}


@app.task(name="backend.results.refresh_allocation", acks_late=True)
def refresh_allocation(study_id: int) -> dict:
    """Refit an adaptively allocated study (inline, here on the web worker) and store its systems' overlap
    scores for the rater pool (backend/results/allocation.py). Sent by backend/raters/adaptive.py."""
    from .allocation import store_scores
    from .service import get_results  # here: service imports this module

    study = Study.objects.get(pk=study_id)
    if not study.adaptive_allocation:
        return {"status": "off"}
    result, sd = get_results(study, inline=True)
    if result.status != AggregateResult.Status.DONE:
        return {"status": result.status, "error": result.error}
    scores = store_scores(study, result.payload, sd.n_accepted)
    return {"status": "done", "n_rankings": sd.n_accepted, "systems": len(scores)}
