"""The model workers' Celery app: queue `models`, JSON only, broker and results on REDIS_URL.

It never imports Django; results go back as Celery results, and the backend's `web` queue stores them.
"""
import os

from celery import Celery

REDIS_URL = os.environ.get("REDIS_URL", "redis://127.0.0.1:6379/0")

app = Celery("motioneval_models", broker=REDIS_URL, backend=os.environ.get("CELERY_RESULT_BACKEND", REDIS_URL))
app.conf.update(
    task_serializer="json",
    result_serializer="json",
    accept_content=["json"],
    task_default_queue="models",
    task_acks_late=True,
    task_reject_on_worker_lost=True,
    task_track_started=True,
    broker_connection_retry_on_startup=True,
    worker_prefetch_multiplier=1,
    result_expires=7 * 24 * 3600,
)
app.autodiscover_tasks(["worker"], related_name="tasks", force=True)
