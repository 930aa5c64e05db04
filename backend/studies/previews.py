"""Server-side previews (MP4/GIF/PNG rendered by the model workers with pyrender).

The backend asks for them by task name only (`worker.render_preview` on the `models` queue), so it never
imports pyrender. Paths in the message are media-storage names; the worker resolves them against its own
MEDIA_ROOT (the same shared volume).
"""
import json
import time

from celery.result import AsyncResult
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage

from backend import workers
from backend.celery import app

TASK_NAME = "worker.render_preview"
FORMATS = ("mp4", "gif", "png")
# A render still waiting in the queue after this long makes the status ask whether any worker is alive.
STALL_SECONDS = 15


def preview_prefix(clip) -> str:
    """Storage name without extension; only the public uid appears in it."""
    return f"previews/{clip.uid}"


def preview_name(clip, ext: str) -> str:
    return f"{preview_prefix(clip)}.{ext}"


def has_preview(clip, ext: str = "mp4") -> bool:
    return default_storage.exists(preview_name(clip, ext))


def _task_record_name(clip) -> str:
    return f"{preview_prefix(clip)}.task.json"


def request_preview(clip, formats=FORMATS, size: int = 480) -> AsyncResult:
    """Queue a render of `clip` and remember the task id, so the progress endpoint can report on it."""
    unknown = set(formats) - set(FORMATS)
    if unknown:
        raise ValueError(f"unknown preview formats: {sorted(unknown)}")
    result = workers.send(TASK_NAME, args=[clip.joints.name, clip.skeleton, preview_prefix(clip)],
                          kwargs={"formats": list(formats), "size": int(size)})
    name = _task_record_name(clip)
    if default_storage.exists(name):
        default_storage.delete(name)
    default_storage.save(name, ContentFile(json.dumps({"task_id": result.id, "queued_at": time.time()}).encode()))
    return result


def preview_status(clip) -> dict:
    """{"state", "done", "total", "formats": {ext: bool}, "error"} for the progress endpoint."""
    formats = {ext: has_preview(clip, ext) for ext in FORMATS}
    status = {"state": "NONE", "done": 0, "total": 0, "formats": formats, "error": ""}
    name = _task_record_name(clip)
    if default_storage.exists(name):
        try:
            with default_storage.open(name) as f:
                record = json.load(f)
            task_id, queued_at = record["task_id"], float(record.get("queued_at", 0))
        except (ValueError, KeyError, OSError, TypeError):
            task_id, queued_at = None, 0.0
        if task_id:
            result = AsyncResult(task_id, app=app)
            status["state"] = result.state
            info = result.info
            if result.state == "PROGRESS" and isinstance(info, dict):
                status["done"], status["total"] = int(info.get("done", 0)), int(info.get("total", 0))
            elif result.state == "FAILURE":
                status["error"] = str(info)
            elif result.state == "PENDING" and time.time() - queued_at > STALL_SECONDS and not workers.models_workers():
                status["error"] = f"No model worker is running, so the render is still waiting: {workers.START_HINT}."
    if status["state"] in ("NONE", "PENDING") and formats["mp4"]:
        status["state"] = "SUCCESS"  # rendered earlier; the result itself may have expired
    return status
