"""The model workers' Celery app: queues interactive, batch and render (one process per class, or one process
serving several), JSON only, broker and results on REDIS_URL.

It never imports Django; results go back as Celery results, and the backend's `web` queue stores them.
Settings (time limits, retries, key prefix per installation) are in celery_config.py, shared with the backend.
"""
from celery import Celery

from worker import celery_config

REDIS_URL = celery_config.REDIS_URL

app = Celery("motioneval_models")
app.conf.update(celery_config.settings(celery_config.BATCH))
app.autodiscover_tasks(["worker"], related_name="tasks", force=True)
app.conf.imports = ("worker.demo_tasks",)  # the visitor demo's tasks (worker/demo_tasks.py)
