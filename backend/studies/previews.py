"""Server-side previews (MP4 + poster PNG + GIF rendered by the model workers with pyrender).

Every clip a rater may see gets one, so the no-JavaScript and no-WebGL paths show the motion too.

The one entry point, for anything that puts clips into a study (imports, seeding, launch, generation)::

    from backend.studies import previews
    previews.queue_preview(clip)          # -> "ready" | "queued" | "failed"

It is cheap and idempotent: a clip whose MP4 exists is marked ready, one already being made is left alone,
otherwise `worker.render_preview` is sent by name on the `models` queue (the backend never imports
pyrender). The outcome is recorded on the clip (`MotionClip.preview_state`, `preview_error`); an
unreachable broker is recorded as a failure with the reason instead of raising, so an import never fails
because Redis is down. Call it after the clip's row is committed (inside a transaction use
`transaction.on_commit`, as `queue_study_previews` does). `queue_study_previews(study)` does this for
every clip of a study. Pages call `refresh(clip)` to learn that a render finished or failed.

Storage names carry only the clip's public uid. The worker resolves them against its own MEDIA_ROOT (the
same shared volume).
"""
from datetime import timedelta

from celery.result import AsyncResult
from django.conf import settings
from django.core.files.storage import default_storage
from django.db import transaction
from django.db.models import Q
from django.utils import timezone

from backend import workers
from backend.celery import app
from backend.studies.models import MotionClip

TASK_NAME = "worker.render_preview"
FORMATS = ("mp4", "gif", "png")
# A render still waiting in the queue after this long makes the status ask whether any worker is alive.
STALL_SECONDS = 15
State = MotionClip.Preview


def preview_prefix(clip) -> str:
    """Storage name without extension; only the public uid appears in it."""
    return f"previews/{clip.uid}"


def preview_name(clip, ext: str) -> str:
    return f"{preview_prefix(clip)}.{ext}"


def has_preview(clip, ext: str = "mp4") -> bool:
    return default_storage.exists(preview_name(clip, ext))


def request_preview(clip, formats=FORMATS, size: int = 480) -> AsyncResult:
    """Send the render now (raises workers.QueueUnavailable) and record it on the clip as queued."""
    unknown = set(formats) - set(FORMATS)
    if unknown:
        raise ValueError(f"unknown preview formats: {sorted(unknown)}")
    result = workers.send(TASK_NAME, args=[clip.joints.name, clip.skeleton, preview_prefix(clip)],
                          kwargs={"formats": list(formats), "size": int(size)})
    _record(clip, State.QUEUED, task_id=result.id, requested_at=timezone.now())
    return result


def queue_preview(clip, *, force: bool = False) -> str:
    """Make sure `clip` has (or is getting) its preview; returns its preview state. See the module doc."""
    if not force:
        state = refresh(clip)
        if state in (State.READY, State.QUEUED):
            return state
    try:
        request_preview(clip)
    except workers.QueueUnavailable as exc:
        _record(clip, State.FAILED, error=f"The preview was not queued: {exc}.")
    return clip.preview_state


def study_clips(study):
    """Every clip a rater of `study` may be shown: item motions and candidate motions (checks included)."""
    return MotionClip.objects.filter(Q(items__study=study) | Q(candidates__item__study=study)).distinct()


def queue_study_previews(study) -> None:
    """Queue previews for the study's clips once the current transaction commits (now, outside one).
    Does nothing when settings.PREVIEWS_ON_IMPORT is off (the test suite turns it off)."""
    if not settings.PREVIEWS_ON_IMPORT:
        return

    def run():
        for clip in study_clips(study).exclude(preview_state=State.READY):
            queue_preview(clip)

    transaction.on_commit(run)


def refresh(clip) -> str:
    """Bring `clip.preview_state` up to date from media storage and the task's result; returns it."""
    if clip.preview_state != State.READY and has_preview(clip, "mp4"):
        _record(clip, State.READY)
    elif clip.preview_state == State.READY and not has_preview(clip, "mp4"):
        _record(clip, State.NONE)  # the files were deleted; a new request will make them again
    elif clip.preview_state == State.QUEUED:
        state, info = _task_state(clip.preview_task_id)
        if state == "FAILURE":
            _record(clip, State.FAILED, error=f"The render failed: {info}")
        elif state == "SUCCESS":  # reported done, yet the files are not where the backend looks
            _record(clip, State.FAILED, error="The render finished but its files are not in media storage.")
        elif clip.preview_requested_at and timezone.now() - clip.preview_requested_at > timedelta(
                seconds=settings.PREVIEW_GIVE_UP_SECONDS):
            _record(clip, State.FAILED, error="The render did not finish in time; ask for it again.")
    return clip.preview_state


def preview_status(clip) -> dict:
    """{"state", "preview", "done", "total", "formats": {ext: bool}, "error"} for the progress endpoint.
    `state` is the Celery state of the render (SUCCESS once the files exist); `preview` the clip's state."""
    preview = refresh(clip)
    formats = {ext: has_preview(clip, ext) for ext in FORMATS}
    status = {"state": "NONE", "preview": preview, "done": 0, "total": 0, "formats": formats,
              "error": clip.preview_error}
    if preview == State.READY:
        status["state"] = "SUCCESS"
    elif preview == State.FAILED:
        status["state"] = "FAILURE"
    elif preview == State.QUEUED:
        state, info = _task_state(clip.preview_task_id)
        status["state"] = state
        if state == "PROGRESS" and isinstance(info, dict):
            status["done"], status["total"] = int(info.get("done", 0)), int(info.get("total", 0))
        elif state == "PENDING" and clip.preview_requested_at and (
                timezone.now() - clip.preview_requested_at).total_seconds() > STALL_SECONDS \
                and not workers.on_queue(workers.RENDER):
            status["error"] = ("No render worker is running, so the render is still waiting: "
                               f"{workers.start_hint(workers.RENDER)}.")
    return status


def _task_state(task_id: str):
    if not task_id:
        return "PENDING", None
    try:
        result = AsyncResult(task_id, app=app)
        return result.state, result.info
    except Exception:  # noqa: BLE001 - an unreachable result backend: nothing new to learn
        return "PENDING", None


def _record(clip, state, *, error: str = "", task_id: str | None = None, requested_at=None):
    clip.preview_state, clip.preview_error = state, error
    fields = ["preview_state", "preview_error"]
    if task_id is not None:
        clip.preview_task_id = task_id
        fields.append("preview_task_id")
    if requested_at is not None:
        clip.preview_requested_at = requested_at
        fields.append("preview_requested_at")
    MotionClip.objects.filter(pk=clip.pk).update(**{f: getattr(clip, f) for f in fields})
