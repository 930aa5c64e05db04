"""Real services for the generation tests: a private Redis, model worker processes holding tiny checkpoints,
and a web-queue worker process on the test database (docs/generation.md)."""
import os
import signal
from pathlib import Path

from tests.services import MODEL_QUEUES, live_workers, start_worker, stop

# Short enough that a message of a SIGKILLed worker comes back within a test, long enough for a tiny batch.
LIMITS = {"MOTIONEVAL_TASK_SOFT_LIMIT": "40", "MOTIONEVAL_TASK_HARD_LIMIT": "45",
          "MOTIONEVAL_VISIBILITY_TIMEOUT": "50", "MOTIONEVAL_RESTORE_INTERVAL": "1"}


def models_env(ckpt_root: Path | None, media: Path, **extra) -> dict:
    # Chunks of 8: a 32-item batch reports progress three times before it ends, so a test can catch it mid-batch
    # (with one chunk per batch, PROGRESS lasted only between the last chunk and the result).
    env = {**LIMITS, "MEDIA_ROOT": str(media), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "PYOPENGL_PLATFORM": "egl", "MOTIONEVAL_GENERATION_CHUNK": "8", "MOTIONEVAL_HEARTBEAT_SECONDS": "1", **extra}
    if ckpt_root is not None:  # else the worker's own default (the shipped demo models)
        env["MOTIONEVAL_CHECKPOINTS"] = str(ckpt_root)
    return env


def start_models_worker(redis_url: str, ckpt_root: Path | None, media: Path, logfile: Path, name: str = "a",
                        queues: str = MODEL_QUEUES, **extra):
    """A model worker on ``queues`` (every model queue by default; one work class, as make run starts them)."""
    from worker.celery_app import app

    node = f"test-{'models' if queues == MODEL_QUEUES else queues.replace(',', '+')}{name}-"
    ready = (lambda a: _holds_checkpoints(a, node)) if queues != "render" else \
        (lambda a: any(w.startswith(node) for w in live_workers(a.conf.broker_url)))
    return start_worker(app, "worker.celery_app", queues, redis_url, logfile,
                        env=models_env(ckpt_root, media, **extra), ready=ready, name=name)


def _holds_checkpoints(app, node: str) -> bool:
    """The worker lists its checkpoints in the worker inventory (its heartbeat; not a task, which would wait
    behind whatever the queue already holds)."""
    return any(worker.startswith(node) and e.get("checkpoints") for worker, e in live_workers(app.conf.broker_url).items())


def start_web_worker(redis_url: str, db_url: str, media: Path, logfile: Path, previews: bool = False):
    from backend.celery import app

    return start_worker(app, "backend.celery", "web", redis_url, logfile,
                        env={**LIMITS, "MOTIONEVAL_HEARTBEAT_SECONDS": "1", "DATABASE_URL": db_url, "MEDIA_ROOT": str(media),
                             "MOTIONEVAL_PREVIEWS": "1" if previews else "0"},
                        ready=lambda a: any("test-web" in n for n in live_workers(a.conf.broker_url)))


def kill_tree(proc):
    """SIGKILL a worker and its pool processes at once: nothing gets to finish, ack or clean up."""
    children = []
    for task in Path(f"/proc/{proc.pid}/task").iterdir():
        children += [int(p) for p in (task / "children").read_text().split()]
    for pid in [proc.pid, *children]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    proc.wait(timeout=10)


def database_url(connection) -> str:
    """The test database as a DATABASE_URL for a worker process."""
    db = connection.settings_dict
    if connection.vendor == "sqlite":
        return f"sqlite:///{db['NAME']}"
    password = f":{db['PASSWORD']}" if db["PASSWORD"] else ""
    return f"postgres://{db['USER']}{password}@{db['HOST'] or '127.0.0.1'}:{db['PORT'] or 5432}/{db['NAME']}"


__all__ = ["database_url", "kill_tree", "start_models_worker", "start_web_worker", "stop"]
