"""The backend's Celery app: runs the `web` queue (storing worker results, aggregation, exports)
and sends work to the `models` queue by task name only, so Django never imports torch."""
import os

from celery import Celery

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "backend.settings")

app = Celery("motioneval_web")
app.config_from_object("django.conf:settings", namespace="CELERY")
app.conf.update(
    task_serializer="json",
    result_serializer="json",
    accept_content=["json"],
    task_default_queue="web",
    task_routes={"worker.*": {"queue": "models"}},
    task_acks_late=True,
    task_reject_on_worker_lost=True,
    broker_connection_retry_on_startup=True,
    worker_prefetch_multiplier=1,
)
app.autodiscover_tasks(["backend.studies", "backend.results"])
