"""Celery tasks of the `models` queue. Heavy imports (torch, pyrender) happen inside the tasks,
so a worker starts fast and the module stays importable anywhere."""
from worker.celery_app import app


@app.task(name="worker.ping")
def ping() -> str:
    """Health check used by the backend's status page and the integration tests."""
    return "pong"
