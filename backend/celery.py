"""The backend's Celery app: runs the `web` queue (storing worker results, aggregation, exports)
and sends work to the model queues (interactive, batch, render) by task name only, so Django never imports torch.

Its settings come from worker/celery_config.py, the one stdlib-only module both ends import (an import contract
keeps it so), so they agree on serialisation, routes, limits and the installation's key prefix."""
import os

from celery import Celery

from worker import celery_config

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "backend.settings")

app = Celery("motioneval_web")
app.config_from_object("django.conf:settings", namespace="CELERY")
app.conf.update(celery_config.settings(celery_config.WEB))  # after: these win
app.autodiscover_tasks(["backend.studies", "backend.results", "backend.generation"])
