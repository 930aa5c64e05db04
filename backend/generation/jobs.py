"""Starting, retrying and reporting generation jobs: the one path for studies and the visitor demo
(docs/generation.md).

A study's job is split into batches of BATCH_SIZE items, one ``worker.generate`` / ``worker.describe`` message
each on the ``batch`` queue; a visitor's request is a job without a study and one batch (a ``demo.*`` task on the
``interactive`` queue). Every message is linked to ``generation.store_batch`` (success) and
``generation.batch_failed`` (failure) on the ``web`` queue, so the worker never touches the database and no web
request ever waits for a result: pages poll the job (``status``). Study batches carry item pks and are rebuilt
from the items when (re)sent (clips travel as media paths); study-less batches keep their kwargs in the row.
"""
from __future__ import annotations

import os

from celery.result import AsyncResult
from django.db import transaction
from django.utils import timezone

from backend import broker
from backend.celery import app
from backend.generation.models import GenerationBatch, GenerationJob
from backend.generation.systems import TASK_FOR
from backend.studies import status as study_status
from backend.studies.models import Candidate, Item, Study, System

BATCH_SIZE = int(os.environ.get("MOTIONEVAL_GENERATION_BATCH", "32"))
# Study-less jobs: the visitor demo's tasks (worker/demo_tasks.py), one batch each.
REQUEST_TASKS = ("demo.generate", "demo.describe", "demo.token_gallery")
UNAVAILABLE = "generation service unavailable"
STALL_SECONDS = 15


class GenerationRefused(ValueError):
    """The request cannot be started; the message says why (nothing was queued)."""


class ServiceUnavailable(RuntimeError):
    """Redis (the generation service's broker) cannot be reached; the message says so and why."""


def _unavailable(exc) -> ServiceUnavailable:
    return ServiceUnavailable(f"{UNAVAILABLE}: the task queue cannot be reached ({exc}); nothing was lost, "
                              f"try again when it is back")


def check_service():
    """Raise ServiceUnavailable unless the broker answers (quickly: pages must not hang on a dead Redis)."""
    try:
        with app.connection_for_write() as conn:
            conn.ensure_connection(max_retries=1, interval_start=0, interval_step=0, timeout=2)
    except Exception as exc:  # kombu and redis raise many kinds; the message says which
        raise _unavailable(exc) from exc


# --- starting --------------------------------------------------------------------------------------------

def eligible_items(study: Study):
    """Regular items a model can fill: with a motion (caption ranking) or a description (motion ranking)."""
    items = Item.objects.filter(study=study).regular().select_related("motion").order_by("id")
    return items.exclude(motion=None) if study.kind == Study.Kind.CAPTION_RANKING else items.exclude(text="")


def missing_items(study: Study, system: System | None) -> list[Item]:
    """Regular items without this system's candidate and not already in an active job of it (a system not
    created yet lacks them all)."""
    if system is None:
        return list(eligible_items(study))
    have = set(Candidate.objects.filter(item__study=study, system=system).values_list("item_id", flat=True))
    busy = set()
    for ids in GenerationBatch.objects.filter(job__study=study, job__system=system,
                                              job__state__in=GenerationJob.ACTIVE).values_list("request_ids",
                                                                                              flat=True):
        busy.update(int(i) for i in ids)
    return [i for i in eligible_items(study) if i.pk not in have and i.pk not in busy]


def start_for_study(study: Study, system: System, user=None) -> GenerationJob | None:
    """Queue one system's generation over the study's items that lack its candidate; None when none lack it."""
    if system.kind != System.Kind.BUILTIN or system.generator not in TASK_FOR:
        raise GenerationRefused(f"{system} is not a built-in model system")
    want = System.Generator.MOTION2TEXT if study.kind == Study.Kind.CAPTION_RANKING else System.Generator.TEXT2MOTION
    if system.generator != want:
        raise GenerationRefused(f"{system} generates {system.get_generator_display()}; this study needs "
                                f"{System.Generator(want).label}")
    if study.status not in study_status.GENERATION_OPEN:
        raise GenerationRefused(f"the study is {study.get_status_display().lower()}: candidates can only be "
                                f"generated before it goes live")
    check_service()
    items = missing_items(study, system)
    if not items:
        return None
    params = dict(system.decoding)
    if system.generator == System.Generator.TEXT2MOTION or params.get("method") == "sample":
        params.setdefault("seed", int(study.seed) % 2 ** 31)
    if system.generator == System.Generator.MOTION2TEXT:  # the study's choice, kept with the job
        params["realise"] = bool(study.realise_model_captions)
    with transaction.atomic():
        job = GenerationJob.objects.create(requested_by=user, study=study, system=system,
                                           task_name=TASK_FOR[system.generator], checkpoint=system.checkpoint,
                                           params=params, queue=broker.BATCH, total=len(items))
        for k in range(0, len(items), BATCH_SIZE):
            GenerationBatch.objects.create(job=job, index=k // BATCH_SIZE,
                                           request_ids=[str(i.pk) for i in items[k:k + BATCH_SIZE]])
        study_status.start_generating(study.pk)
    send_batches(job, job.batches.all())
    return job


def start_request(task_name: str, kwargs: dict, *, checkpoint: str = "", queue: str = broker.INTERACTIVE,
                  user=None) -> GenerationJob:
    """A job without a study (the visitor demo): one batch that sends ``task_name(**kwargs)``; its result lands in
    ``job.outputs[0]`` once the web queue has stored it. Raises ServiceUnavailable when Redis is away."""
    if task_name not in REQUEST_TASKS:
        raise GenerationRefused(f"unknown request task {task_name!r}")
    check_service()
    with transaction.atomic():
        job = GenerationJob.objects.create(requested_by=user if user and user.is_authenticated else None,
                                           task_name=task_name, checkpoint=checkpoint or kwargs.get("checkpoint", ""),
                                           params={}, queue=queue, total=1)
        GenerationBatch.objects.create(job=job, index=0, request_ids=["0"], payload={"kwargs": kwargs})
    send_batches(job, job.batches.all())
    job.refresh_from_db()
    return job


def batch_kwargs(job: GenerationJob, batch: GenerationBatch) -> dict:
    """The message's kwargs. Study clips go by media path (the workers share the media folder), not inline."""
    if job.study_id is None:
        return dict(batch.payload["kwargs"])
    kwargs = {"checkpoint": job.checkpoint, **job.params}
    items = Item.objects.select_related("motion").in_bulk([int(i) for i in batch.request_ids])
    present = [rid for rid in batch.request_ids if int(rid) in items]
    if job.task_name == "worker.describe":
        kwargs["clips"] = [{"request_id": rid, "path": items[int(rid)].motion.joints.name} for rid in present]
    else:
        kwargs["texts"] = [items[int(rid)].text for rid in present]
        kwargs["request_ids"] = present
    return kwargs


def send_batches(job: GenerationJob, batches):
    """Send each batch as one message; a broker failure marks the unsent batches failed (retry resends)."""
    for batch in batches:
        try:
            result = broker.send(job.task_name, kwargs=batch_kwargs(job, batch), queue=job.queue,
                                  link=app.signature("generation.store_batch", kwargs={"batch_id": batch.pk},
                                                     queue="web"),
                                  link_error=app.signature("generation.batch_failed",
                                                           kwargs={"batch_id": batch.pk}, queue="web"))
        except broker.QueueUnavailable as exc:
            GenerationBatch.objects.filter(pk=batch.pk).update(state=GenerationBatch.State.FAILED,
                                                               error=f"{UNAVAILABLE}: {exc}")
            continue
        GenerationBatch.objects.filter(pk=batch.pk).update(task_id=result.id, state=GenerationBatch.State.QUEUED,
                                                           error="", sent_at=timezone.now(),
                                                           attempts=batch.attempts + 1)
    finish_if_done(job.pk)


def retry(job: GenerationJob) -> int:
    """Resend the job's failed batches; returns how many were resent."""
    check_service()
    failed = list(job.batches.filter(state=GenerationBatch.State.FAILED))
    if not failed:
        return 0
    with transaction.atomic():
        GenerationJob.objects.filter(pk=job.pk).update(state=GenerationJob.State.QUEUED, error="", finished_at=None)
        if job.study_id:
            study_status.start_generating(job.study_id)
    send_batches(job, failed)
    return len(failed)


# --- finishing -------------------------------------------------------------------------------------------

def finish_if_done(job_id: int):
    """When no batch is queued any more: the job is done (or failed, with the batches' reasons), and its study
    leaves ``generating`` once none of its jobs runs (ready when nothing stops publishing, else draft)."""
    with transaction.atomic():
        job = GenerationJob.objects.select_for_update().get(pk=job_id)
        batches = list(job.batches.all())
        if any(b.state == GenerationBatch.State.QUEUED for b in batches):
            return
        failed = [b for b in batches if b.state == GenerationBatch.State.FAILED]
        job.state = GenerationJob.State.FAILED if failed else GenerationJob.State.DONE
        job.error = "; ".join(sorted({b.error for b in failed}))[:4000]
        job.finished_at = timezone.now()
        job.save(update_fields=["state", "error", "finished_at"])
        if job.study_id and not GenerationJob.objects.filter(study_id=job.study_id,
                                                             state__in=GenerationJob.ACTIVE).exists():
            study_status.finish_generating(Study.objects.select_for_update().get(pk=job.study_id))


# --- reporting -------------------------------------------------------------------------------------------

def _live(batch: GenerationBatch) -> tuple[str, int]:
    """(Celery state, items done) of a queued batch, from the result backend."""
    if not batch.task_id:
        return "PENDING", 0
    res = AsyncResult(batch.task_id, app=app)
    state, info = res.state, res.info
    done = int(info.get("done", 0)) if state == "PROGRESS" and isinstance(info, dict) else 0
    return state, done


def status(job: GenerationJob) -> dict:
    """The job endpoint's answer. Reads only the database when the broker is away (``service`` says so)."""
    batches = list(job.batches.all())
    service = {"available": True, "message": ""}
    in_flight = 0
    rows = []
    started = False
    for b in batches:
        row = {"index": b.index, "state": b.state, "size": len(b.request_ids), "done": 0, "error": b.error,
               "worker": b.worker, "attempts": b.attempts}
        if b.state == GenerationBatch.State.STORED:
            row["done"] = row["size"]
        elif b.state == GenerationBatch.State.QUEUED and service["available"]:
            try:
                celery_state, done = _live(b)
            except Exception as exc:  # noqa: BLE001 - an unreachable Redis: report, do not fail the page
                service = {"available": False, "message": str(_unavailable(exc))}
            else:
                row["celery_state"], row["done"] = celery_state, done
                started |= celery_state in ("STARTED", "PROGRESS", "RETRY")
                in_flight += done
        rows.append(row)
    if started and job.state == GenerationJob.State.QUEUED:
        GenerationJob.objects.filter(pk=job.pk, state=GenerationJob.State.QUEUED).update(
            state=GenerationJob.State.RUNNING, started_at=job.started_at or timezone.now())
        job.refresh_from_db()
    warning = ""
    if job.is_active and service["available"] and not started:
        waited = (timezone.now() - job.created_at).total_seconds()
        if waited > STALL_SECONDS and not broker.on_queue(job.queue):
            warning = f"No {job.queue} worker is running, so the job is waiting: {broker.start_hint(job.queue)}."
    end = job.finished_at or timezone.now()
    return {
        "job": str(job.uid), "state": job.state, "task": job.task_name, "queue": job.queue, "checkpoint": job.checkpoint,
        "study": job.study.slug if job.study_id else None, "system": job.system.name if job.system_id else None,
        "total": job.total, "stored": job.stored, "done": min(job.total, job.stored + in_flight),
        "failed_items": len(job.item_errors), "item_errors": job.item_errors[:50], "error": job.error,
        "warning": warning, "batches": rows, "outputs": job.outputs if job.study_id is None else None,
        "created_at": job.created_at.isoformat(), "started_at": job.started_at and job.started_at.isoformat(),
        "finished_at": job.finished_at and job.finished_at.isoformat(),
        "elapsed_s": round((end - job.created_at).total_seconds(), 2), "model_seconds": round(job.model_seconds, 3),
        "can_retry": job.state == GenerationJob.State.FAILED, "service": service,
    }
