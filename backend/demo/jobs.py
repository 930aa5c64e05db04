"""Demo requests on the generation service's one path: each request is a generation job without a study
(backend/generation/jobs.py) on the ``interactive`` queue, stored by the web queue when it finishes.

No web request waits for a model: the submit answers at once, the page polls the request, and each poll reads
the database (and the task's progress, one Redis read). The first poll that sees the job done records the
request's own rows (its motions, its gallery) from the job's stored result, once (the request row is locked and
its status checked). Identical requests share one DemoRequest: its key is the sha256 of the canonical
parameters, so a repeated request is answered from what is stored.
"""
import hashlib
import json

from celery.result import AsyncResult
from django.db import transaction
from django.utils import timezone

from backend import broker
from backend.celery import app
from backend.demo.models import DemoMotion, DemoRequest
from backend.generation import jobs as generation
from backend.generation.models import GenerationJob
from backend.studies.models import MotionClip

TASKS = {DemoRequest.Kind.GENERATE: "demo.generate", DemoRequest.Kind.DESCRIBE: "demo.describe",
         DemoRequest.Kind.TOKENS: "demo.token_gallery"}
STALL_SECONDS = 10  # waiting longer than this with no interactive worker alive: say the workers are down
WORKERS_DOWN = ("The model workers are not running right now, so nothing can be generated. Your request is "
                "kept and runs as soon as they are back; " + broker.start_hint(broker.INTERACTIVE) + ".")
REFUSED_DOWN = ("The demo's model worker is not running right now, so nothing can be generated. Please try "
                "again in a minute.")


def request_key(kind: str, params: dict) -> str:
    return hashlib.sha256(json.dumps([kind, params], sort_keys=True).encode()).hexdigest()


def cached(kind: str, params: dict) -> DemoRequest | None:
    """A finished or still running identical request, if any (failed ones are tried again)."""
    return (DemoRequest.objects.filter(kind=kind, key=request_key(kind, params))
            .exclude(status=DemoRequest.Status.FAILED).order_by("created_at").first())


def workers_up() -> bool:
    """Whether an interactive worker is alive (the worker inventory: one Redis read, no broadcast)."""
    return bool(broker.on_queue(broker.INTERACTIVE))


def submit(kind: str, params: dict, visitor: str, *, notices=(), source=None, task_kwargs=None) -> DemoRequest:
    """Create the request and its job. Raises QueueUnavailable (nothing stored) when Redis is down."""
    kwargs = task_kwargs if task_kwargs is not None else params
    try:
        job = generation.start_request(TASKS[kind], kwargs, queue=broker.INTERACTIVE)
    except generation.ServiceUnavailable as exc:
        raise broker.QueueUnavailable(str(exc)) from exc
    req = DemoRequest.objects.create(kind=kind, key=request_key(kind, params), params=params, visitor=visitor,
                                     notices=list(notices), source=source, job=job)
    if job.state == GenerationJob.State.FAILED:  # the message could not be sent: say so now
        refresh(req)
    return req


def _store(req: DemoRequest, value: dict) -> None:
    """The request's own rows from its job's stored result (motions are clips already, written by the web queue)."""
    if req.kind == DemoRequest.Kind.GENERATE:
        uids = [m["clip"] for entry in value["texts"] for m in entry.get("motions", [])]
        clips = {str(c.uid): c for c in MotionClip.objects.filter(uid__in=uids)}
        texts = []
        for ti, entry in enumerate(value["texts"]):
            for si, m in enumerate(entry.get("motions", [])):
                clip = clips[m["clip"]]
                DemoMotion.objects.create(request=req, text_index=ti, sample_index=si, text=entry["text"], clip=clip)
            texts.append({k: v for k, v in entry.items() if k != "motions"})
        req.result = {"checkpoint": value["checkpoint"], "texts": texts}
    elif req.kind == DemoRequest.Kind.TOKENS:
        from backend.demo.tokens import store_gallery
        req.result = store_gallery(req, value)
    else:
        req.result = value


def _progress(job: GenerationJob) -> dict:
    """The running task's own progress {state, done, total, stage} (one read of the result backend)."""
    progress = {"state": "PENDING", "done": 0, "total": 0, "stage": ""}
    batch = job.batches.first()
    if batch is None or not batch.task_id:
        return progress
    try:
        res = AsyncResult(batch.task_id, app=app)
        state, info = res.state, res.info
    except Exception:  # noqa: BLE001 - the result backend away: nothing new to report
        return progress
    progress["state"] = state
    if state == "PROGRESS" and isinstance(info, dict):
        progress.update(done=int(info.get("done", 0)), total=int(info.get("total", 0)),
                        stage=str(info.get("stage", "")))
    return progress


def refresh(req: DemoRequest) -> dict:
    """Bring a pending request up to date with its job; returns the live progress {state, done, total, stage}."""
    if not req.pending:
        return {}
    job = GenerationJob.objects.get(pk=req.job_id) if req.job_id else None
    if job is None:  # a request whose job was never created: nothing will ever answer it
        DemoRequest.objects.filter(pk=req.pk).update(
            status=DemoRequest.Status.FAILED, error="the request was never sent", finished_at=timezone.now())
        req.refresh_from_db()
        return {}
    if job.is_active:
        progress = _progress(job)
        if progress["state"] in ("STARTED", "PROGRESS") and req.status == DemoRequest.Status.QUEUED:
            DemoRequest.objects.filter(pk=req.pk).update(status=DemoRequest.Status.RUNNING)
            req.status = DemoRequest.Status.RUNNING
        return progress
    with transaction.atomic():
        locked = DemoRequest.objects.select_for_update().get(pk=req.pk)
        if locked.pending:
            if job.state == GenerationJob.State.DONE and job.outputs:
                try:
                    _store(locked, job.outputs[0])
                    locked.status = DemoRequest.Status.DONE
                except (ValueError, KeyError, TypeError) as exc:
                    locked.status, locked.error = DemoRequest.Status.FAILED, f"the result could not be stored: {exc}"
            else:
                locked.status = DemoRequest.Status.FAILED
                locked.error = job.error or "the model worker returned nothing"
            locked.finished_at = timezone.now()
            locked.save()
    req.refresh_from_db()
    return {}


def queue_position(req: DemoRequest) -> int:
    """1 + the pending demo requests created before this one (0 once it runs)."""
    if req.status != DemoRequest.Status.QUEUED:
        return 0
    ahead = DemoRequest.objects.filter(status__in=[DemoRequest.Status.QUEUED, DemoRequest.Status.RUNNING],
                                       created_at__lt=req.created_at).exclude(pk=req.pk)
    for other in ahead.order_by("created_at")[:20]:  # ones nobody polls any more still get settled
        refresh(other)
    return 1 + ahead.filter(status__in=[DemoRequest.Status.QUEUED, DemoRequest.Status.RUNNING]).count()


def stalled_message(req: DemoRequest, progress: dict) -> str:
    if req.status == DemoRequest.Status.QUEUED and progress.get("state", "PENDING") == "PENDING" and \
            (timezone.now() - req.created_at).total_seconds() > STALL_SECONDS and not workers_up():
        return WORKERS_DOWN
    return ""
