"""The backend's Celery app: runs the `web` queue (storing worker results, aggregation, exports)
and sends work to the `models` queue by task name only, so Django never imports torch.

Its settings (backend/celery_settings.py) equal the model workers' (a test checks), so both ends agree on
serialisation, routes, limits and the installation's key prefix."""
import os

from celery import Celery

from backend import celery_settings

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "backend.settings")

app = Celery("motioneval_web")
app.config_from_object("django.conf:settings", namespace="CELERY")
app.conf.update(celery_settings.settings("web"))  # after: these win
app.autodiscover_tasks(["backend.studies", "backend.results", "backend.generation"])
