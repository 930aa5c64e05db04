"""The Celery settings of every process, the backend's web workers and gunicorn included, all from the
environment. Standard library only (an import contract keeps it so): it is the one part of the worker besides
worker.motion that the backend imports. docs/generation.md has the table of variables.

Two installations may share one Redis: ``MOTIONEVAL_INSTALLATION`` prefixes every Redis key (queues, unacked
messages, results) and names the control and event exchanges, so neither sees the other's tasks, workers or
broadcasts (a Redis database number per installation in ``REDIS_URL`` works too).
"""
import os

INSTALLATION = os.environ.get("MOTIONEVAL_INSTALLATION", "motioneval")
REDIS_URL = os.environ.get("REDIS_URL", "redis://127.0.0.1:6379/0")

# Work classes, each on its own queue and worker processes, so a visitor's request never waits behind a
# study's batch or a render (docs/generation.md): interactive (the demo), batch (studies), render (previews).
INTERACTIVE, BATCH, RENDER, WEB = "interactive", "batch", "render", "web"
MODEL_QUEUES = (INTERACTIVE, BATCH, RENDER)
# Where each task goes unless the sender names a queue, keyed on the real task names (a test checks that every
# registered task has a route). The backend names the queue of every model message (a demo request is
# interactive, a study's batch is batch), so one task serves either class.
ROUTES = {"worker.render_preview": {"queue": RENDER}, "worker.ping": {"queue": BATCH},
          "worker.generate": {"queue": BATCH}, "worker.describe": {"queue": BATCH},
          "demo.generate": {"queue": INTERACTIVE}, "demo.describe": {"queue": INTERACTIVE},
          "demo.token_gallery": {"queue": INTERACTIVE},
          "generation.store_batch": {"queue": WEB}, "generation.batch_failed": {"queue": WEB},
          "backend.results.aggregate_study": {"queue": WEB}, "backend.results.refresh_allocation": {"queue": WEB}}


def _seconds(name: str, default: float) -> float:
    raw = os.environ.get(name, "")
    try:
        value = float(raw) if raw else default
    except ValueError:
        raise ValueError(f"{name} must be a number of seconds, got {raw!r}") from None
    if value <= 0:
        raise ValueError(f"{name} must be positive, got {raw!r}")
    return value


def settings(default_queue: str) -> dict:
    soft = _seconds("MOTIONEVAL_TASK_SOFT_LIMIT", 900)
    hard = _seconds("MOTIONEVAL_TASK_HARD_LIMIT", soft + 60)
    visibility = _seconds("MOTIONEVAL_VISIBILITY_TIMEOUT", hard + 300)
    if not soft < hard < visibility:
        # A message redelivered while its first run still goes would run twice; a soft limit past the hard one
        # never fires.
        raise ValueError(f"need MOTIONEVAL_TASK_SOFT_LIMIT ({soft}) < MOTIONEVAL_TASK_HARD_LIMIT ({hard}) < "
                         f"MOTIONEVAL_VISIBILITY_TIMEOUT ({visibility})")
    restore = _seconds("MOTIONEVAL_RESTORE_INTERVAL", min(10.0, visibility / 2))
    prefix = f"{INSTALLATION}:"
    socket = {"socket_timeout": 10, "socket_connect_timeout": 3}
    return {
        "broker_url": REDIS_URL,
        "result_backend": os.environ.get("CELERY_RESULT_BACKEND", REDIS_URL),
        "task_serializer": "json",
        "result_serializer": "json",
        "accept_content": ["json"],
        "result_accept_content": ["json"],
        "task_default_queue": default_queue,
        # Defaults only: the backend names the queue of every model message (a demo request is interactive,
        # a study's batch is batch), so one task serves either class.
        "task_routes": ROUTES,
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "task_track_started": True,
        "task_soft_time_limit": soft,
        "task_time_limit": hard,
        "worker_prefetch_multiplier": 1,  # a model batch is long: one waiting message per process, not four
        "broker_connection_retry_on_startup": True,
        "broker_transport_options": {"global_keyprefix": prefix, "visibility_timeout": visibility,
                                  "unacked_restore_interval": restore, "unacked_restore_throttle": 1, **socket},
        "result_backend_transport_options": {"global_keyprefix": prefix},
        "redis_socket_timeout": socket["socket_timeout"],
        "redis_socket_connect_timeout": socket["socket_connect_timeout"],
        "control_exchange": f"{INSTALLATION}.celery",
        "event_exchange": f"{INSTALLATION}.celeryev",
        "result_expires": int(_seconds("MOTIONEVAL_RESULT_EXPIRES", 7 * 24 * 3600)),
    }
