"""Web-queue tasks linked to every model batch (jobs.send_batches): store the result, or record the failure."""
from celery import signals
from celery.result import AsyncResult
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
    job = GenerationBatch.objects.select_related("job").get(pk=batch_id).job
    clips = outcome.pop("clips")
    if job.study_id:
        storing.queue_previews(clips)  # a study's clips get previews; a visitor's render only when asked
    else:
        storing.encode_for_players(clips)  # the player's request that follows is a file read
    jobs.finish_if_done(job.pk)
    return outcome


@app.task(name="generation.batch_failed")
def batch_failed(task_id: str, batch_id: int) -> str:
    """Linked as the errback: Celery sends the failed task's id; its result holds the exception."""
    message = storing.readable_failure(AsyncResult(task_id, app=app))
    if storing.record_failure(batch_id, message):
        jobs.finish_if_done(GenerationBatch.objects.get(pk=batch_id).job_id)
    return message


_heartbeat: list = []


@signals.worker_ready.connect
def _start_heartbeat(sender=None, **_):
    """Web workers appear in the worker inventory too (backend/broker.py), so /health/ can show them."""
    from backend.broker import Heartbeat

    _heartbeat.append(Heartbeat(sender.hostname, [q.name for q in sender.task_consumer.queues]).start())


@signals.worker_shutdown.connect
def _stop_heartbeat(**_):
    for beat in _heartbeat:
        beat.stop()
