"""Server-side previews (MP4 + poster PNG + GIF rendered by the model workers with pyrender).

Every clip a rater may see gets one, so the no-JavaScript and no-WebGL paths show the motion too.

The one entry point, for anything that puts clips into a study (imports, seeding, launch, generation)::

    from backend.studies import previews
    previews.queue_preview(clip)          # -> "ready" | "queued" | "failed"

It is cheap and idempotent: a clip whose MP4 exists is marked ready, one already being made is left alone,
otherwise `worker.render_preview` is sent by name on the `render` queue (the backend never imports
pyrender). A preview belongs to the motion, not to the clip row: clips with the same content hash
(`MotionClip.sha256` of the .npy, and the same skeleton) are *twins*, and a motion is rendered once. A clip
whose twin has its files gets them linked under its own names (ready at once, nothing sent); one whose twin
is being rendered shares that render (queued with the twin's task id, nothing sent) and links the files when
it finishes. Calls for twins are serialised by a row lock on the twins (PostgreSQL; SQLite runs them one at
a time anyway). The outcome is recorded on the clip (`MotionClip.preview_state`, `preview_error`); an
unreachable broker is recorded as a failure with the reason instead of raising, so an import never fails
because Redis is down. Call it after the clip's row is committed (inside a transaction use
`transaction.on_commit`, as `queue_study_previews` does). `queue_study_previews(study)` does this for
every clip of a study. Pages call `refresh(clip)` to learn that a render finished or failed.

Storage names carry only the clip's public uid (a twin's files are hard links, or copies where the storage
cannot link). The worker resolves them against its own MEDIA_ROOT (the same shared volume), and writes each
file under a temporary name and renames it into place, the MP4 last: an MP4 in storage means a finished render.
"""
import os
import re
import shutil
from datetime import timedelta

from celery.result import AsyncResult
from django.conf import settings
from django.core.files.storage import default_storage
from django.db import transaction
from django.db.models import Case, IntegerField, Q, Value, When
from django.utils import timezone

from backend import broker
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


_SHA256 = re.compile(r"[0-9a-f]{64}")


def content_key(clip) -> tuple[str, str] | None:
    """(sha256, skeleton): clips with the same key show the same motion. None for a clip without a real hash."""
    return (clip.sha256, clip.skeleton) if _SHA256.fullmatch(clip.sha256 or "") else None


def twins(clip):
    """The other clips with the same content key (none when the clip has no real hash)."""
    key = content_key(clip)
    if key is None:
        return MotionClip.objects.none()
    return MotionClip.objects.filter(sha256=key[0], skeleton=key[1]).exclude(pk=clip.pk)


def _share_file(src: str, dst: str):
    """Put storage file `src` under the name `dst` too: a hard link renamed into place (a copy across file
    systems), or, for storages without local paths, a copy through the storage API."""
    try:
        src_path, dst_path = default_storage.path(src), default_storage.path(dst)
    except NotImplementedError:
        with default_storage.open(src, "rb") as f:
            default_storage.delete(dst)
            default_storage.save(dst, f)
        return
    os.makedirs(os.path.dirname(dst_path), exist_ok=True)
    tmp = f"{dst_path}.{os.getpid()}-{os.urandom(4).hex()}.tmp"
    try:
        try:
            os.link(src_path, tmp)
        except OSError:
            shutil.copyfile(src_path, tmp)
        os.replace(tmp, dst_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _adopt(clip, candidates) -> bool:
    """Link the files of the first candidate twin with a finished preview under `clip`'s names, MP4 last (as the
    worker writes them); True when `clip` then has its MP4."""
    for twin in candidates:
        if twin.pk != clip.pk and has_preview(twin, "mp4"):
            for ext in ("png", "gif", "mp4"):
                if has_preview(twin, ext):
                    try:
                        _share_file(preview_name(twin, ext), preview_name(clip, ext))
                    except FileNotFoundError:  # deleted meanwhile: try the next twin
                        break
            if has_preview(clip, "mp4"):
                return True
    return False


def _ready_first(clips):
    """Twins whose state says ready first: the ones most likely to have their files (any twin's files will do)."""
    return clips.annotate(_not_ready=Case(When(preview_state=State.READY, then=Value(0)), default=Value(1),
                                          output_field=IntegerField())).order_by("_not_ready", "pk")


def request_preview(clip, formats=FORMATS, size: int = 480) -> AsyncResult:
    """Send the render now (raises broker.QueueUnavailable) and record it on the clip as queued."""
    unknown = set(formats) - set(FORMATS)
    if unknown:
        raise ValueError(f"unknown preview formats: {sorted(unknown)}")
    result = broker.send(TASK_NAME, args=[clip.joints.name, clip.skeleton, preview_prefix(clip)],
                          kwargs={"formats": list(formats), "size": int(size)}, queue=broker.RENDER)
    _record(clip, State.QUEUED, task_id=result.id, requested_at=timezone.now())
    return result


def queue_preview(clip, *, force: bool = False) -> str:
    """Make sure `clip` has (or is getting) its preview; returns its preview state. See the module doc.
    `force` sends a new render of this clip whatever it or its twins have."""
    if force:
        return _send(clip)
    state = refresh(clip)
    if state in (State.READY, State.QUEUED):
        return state
    if content_key(clip) is None:
        return _send(clip)
    with transaction.atomic():
        # Lock every clip of this motion (this one included, in one order), so twins queued at the same time
        # see each other's render instead of each sending one.
        group = list(MotionClip.objects.select_for_update().filter(sha256=clip.sha256, skeleton=clip.skeleton)
                     .order_by("pk"))
        others = []
        for row in group:
            if row.pk == clip.pk:  # what another call recorded while this one waited for the lock
                for f in ("preview_state", "preview_task_id", "preview_requested_at", "preview_error"):
                    setattr(clip, f, getattr(row, f))
            else:
                others.append(row)
        if refresh(clip) in (State.READY, State.QUEUED):
            return clip.preview_state
        for twin in others:
            refresh(twin)  # a finished render shows as ready, a dead one as failed
        if _adopt(clip, [t for t in others if t.preview_state == State.READY]):
            _record(clip, State.READY)
            return clip.preview_state
        rendering = next((t for t in others if t.preview_state == State.QUEUED), None)
        if rendering is not None:
            _record(clip, State.QUEUED, task_id=rendering.preview_task_id,
                    requested_at=rendering.preview_requested_at or timezone.now())
            return clip.preview_state
        return _send(clip)


def _send(clip) -> str:
    try:
        request_preview(clip)
    except broker.QueueUnavailable as exc:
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
    elif clip.preview_state == State.QUEUED and content_key(clip) and _adopt(clip, _ready_first(twins(clip))):
        _record(clip, State.READY)  # a twin's render (maybe the one this clip shares) is done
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
                and not broker.on_queue(broker.RENDER):
            status["error"] = ("No render worker is running, so the render is still waiting: "
                               f"{broker.start_hint(broker.RENDER)}.")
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
