"""Demo requests on the model workers: submit (or answer from the cache), follow, store the result.

One Celery round trip per request: the task is sent by name to the `models` queue, and the first poll that
sees it finished stores the result (idempotently: the request row is locked and its status checked, so two
polls racing store it once). Identical requests share one DemoRequest: its key is the sha256 of the
canonical parameters, so a repeated request is answered from what is stored.
"""
import hashlib
import json
import time

from celery.result import AsyncResult
from django.core.cache import cache
from django.db import transaction
from django.utils import timezone

from backend import workers
from backend.celery import app
from backend.demo.clips import store_clip
from backend.demo.models import DemoMotion, DemoRequest
from backend.studies.clip_views import clip_bytes
from worker.motion.wire import decode_joints

TASKS = {DemoRequest.Kind.GENERATE: "demo.generate", DemoRequest.Kind.DESCRIBE: "demo.describe",
         DemoRequest.Kind.TOKENS: "demo.token_gallery"}
STALL_SECONDS = 10  # waiting longer than this with no model worker alive: say the workers are down
HEALTH_TTL = 15
WORKERS_DOWN = ("The model workers are not running right now, so nothing can be generated. Your request is "
                "kept and runs as soon as they are back; " + workers.START_HINT + ".")


def request_key(kind: str, params: dict) -> str:
    return hashlib.sha256(json.dumps([kind, params], sort_keys=True).encode()).hexdigest()


def cached(kind: str, params: dict) -> DemoRequest | None:
    """A finished or still running identical request, if any (failed ones are tried again)."""
    return (DemoRequest.objects.filter(kind=kind, key=request_key(kind, params))
            .exclude(status=DemoRequest.Status.FAILED).order_by("created_at").first())


def submit(kind: str, params: dict, visitor: str, *, notices=(), source=None, task_kwargs=None) -> DemoRequest:
    """Create the request and send its task. Raises QueueUnavailable (nothing stored) when Redis is down."""
    req = DemoRequest(kind=kind, key=request_key(kind, params), params=params, visitor=visitor,
                      notices=list(notices), source=source)
    result = workers.send(TASKS[kind], kwargs=task_kwargs if task_kwargs is not None else params)
    req.task_id = result.id
    req.save()
    return req


def workers_up() -> bool:
    """Whether a model worker answered recently (cached: the check itself waits up to a second)."""
    up = cache.get("demo:workers-up")
    if up is None:
        up = bool(workers.models_workers(timeout=1.0))
        cache.set("demo:workers-up", up, HEALTH_TTL)
    return up


def _store(req: DemoRequest, value) -> None:
    if req.kind == DemoRequest.Kind.GENERATE:
        for ti, entry in enumerate(value["texts"]):
            for si, m in enumerate(entry.pop("motions", [])):
                clip = store_clip(decode_joints(m["joints"], name=f"motion {si} of text {ti}"),
                                  source=f"demo {req.uid} text {ti}")
                clip_bytes(clip)  # encode the .mclip now: the player's request that follows is a file read
                DemoMotion.objects.create(request=req, text_index=ti, sample_index=si, text=entry["text"], clip=clip)
        req.result = {"checkpoint": value["checkpoint"], "texts": value["texts"]}
    elif req.kind == DemoRequest.Kind.TOKENS:
        from backend.demo.tokens import store_gallery
        req.result = store_gallery(req, value)
    else:
        req.result = value


def refresh(req: DemoRequest) -> dict:
    """Bring a pending request up to date with its task; returns the live progress {state, done, total, stage}."""
    if not req.pending:
        return {}
    res = AsyncResult(req.task_id, app=app)
    state, info = res.state, res.info
    progress = {"state": state, "done": 0, "total": 0, "stage": ""}
    if state == "PROGRESS" and isinstance(info, dict):
        progress.update(done=int(info.get("done", 0)), total=int(info.get("total", 0)),
                        stage=str(info.get("stage", "")))
    if state in ("SUCCESS", "FAILURE"):
        with transaction.atomic():
            locked = DemoRequest.objects.select_for_update().get(pk=req.pk)
            if locked.pending:
                if state == "SUCCESS":
                    try:
                        _store(locked, info)
                        locked.status = DemoRequest.Status.DONE
                    except (ValueError, KeyError, TypeError) as exc:
                        locked.status, locked.error = DemoRequest.Status.FAILED, f"the result could not be stored: {exc}"
                else:
                    locked.status = DemoRequest.Status.FAILED
                    locked.error = f"{type(info).__name__}: {info}" if isinstance(info, Exception) else str(info)
                locked.finished_at = timezone.now()
                locked.save()
        req.refresh_from_db()
    elif state in ("STARTED", "PROGRESS") and req.status == DemoRequest.Status.QUEUED:
        DemoRequest.objects.filter(pk=req.pk).update(status=DemoRequest.Status.RUNNING)
        req.status = DemoRequest.Status.RUNNING
    return progress


def wait(req: DemoRequest, seconds: float, since: dict | None = None) -> dict:
    """Refresh until the request finishes, its progress differs from ``since``, or ``seconds`` pass (a short
    long-poll: the visitor sees the result as soon as it exists, without a fast polling loop)."""
    deadline = time.monotonic() + seconds
    while True:
        progress = refresh(req)
        if not req.pending or (since is not None and progress != since) or time.monotonic() >= deadline:
            return progress
        time.sleep(0.02)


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
    if req.status == DemoRequest.Status.QUEUED and progress.get("state") == "PENDING" and \
            (timezone.now() - req.created_at).total_seconds() > STALL_SECONDS and not workers_up():
        return WORKERS_DOWN
    return ""
