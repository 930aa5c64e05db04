"""Web-queue tasks linked to every model batch (jobs.send_batches): store the result, or record the failure."""
from celery.result import AsyncResult
from celery.worker import control
from django.db import OperationalError

from backend.celery import app
from backend.generation import jobs, storing
from backend.generation.models import GenerationBatch


@app.task(name="generation.store_batch", bind=True, autoretry_for=(OperationalError,), max_retries=5,
          retry_backoff=1, retry_backoff_max=30, retry_jitter=True)
def store_batch(self, result: dict, batch_id: int) -> dict:
    """Linked to a model task: ``result`` is its return value (JSON). A database briefly locked is retried."""
    try:
        outcome = storing.store(batch_id, result)
    except GenerationBatch.DoesNotExist:
        return {"stored": 0, "missing_batch": batch_id}
    storing.queue_previews(outcome.pop("clips"))
    jobs.finish_if_done(GenerationBatch.objects.get(pk=batch_id).job_id)
    return outcome


@app.task(name="generation.batch_failed")
def batch_failed(task_id: str, batch_id: int) -> str:
    """Linked as the errback: Celery sends the failed task's id; its result holds the exception."""
    message = storing.readable_failure(AsyncResult(task_id, app=app))
    if storing.record_failure(batch_id, message):
        jobs.finish_if_done(GenerationBatch.objects.get(pk=batch_id).job_id)
    return message


@control.inspect_command(name="motioneval_checkpoints")
def checkpoints_command(state) -> dict:
    """Web workers hear the checkpoints broadcast too (it goes to every worker of the installation); they hold
    none, and answering keeps their log free of unknown-command errors. systems.worker_checkpoints skips them."""
    return {"worker": state.consumer.hostname, "queue": "web"}
