"""What the backend knows about the model workers: only what Celery's broker tells it (no torch here).

Used wherever a page waits on the `models` queue, so a dead worker or an unreachable Redis becomes a clear
message instead of a progress bar that never moves."""
from backend.celery import app

START_HINT = "start one with: celery -A worker.celery_app worker -Q models"


class QueueUnavailable(RuntimeError):
    """The broker (Redis) cannot be reached: nothing was queued."""


def send(name: str, *, args=(), kwargs=None, queue: str = "models", **options):
    """send_task by name (``options``: link, link_error …), turning broker failures into QueueUnavailable."""
    try:
        return app.send_task(name, args=list(args), kwargs=kwargs or {}, queue=queue, retry=False, **options)
    except Exception as exc:  # kombu and redis raise many kinds; the message says which
        raise QueueUnavailable(f"the task queue at {app.conf.broker_url} is not reachable ({exc})") from exc


def models_workers(timeout: float = 1.0) -> list[str]:
    """Names of the workers consuming the `models` queue (empty when none answers within `timeout`)."""
    try:
        replies = app.control.inspect(timeout=timeout).active_queues() or {}
    except Exception:  # noqa: BLE001 - an unreachable broker means no worker either
        return []
    return sorted(name for name, queues in replies.items() if any(q.get("name") == "models" for q in queues))
