"""Generation requests and their batches (docs/generation.md).

A job is one system's request over many inputs (a study's items that lack its candidate), or a visitor's one
demo request (a job without a study, one batch); it is sent as batches of at most BATCH_SIZE inputs, one Celery message each, so several workers
share a job and a lost worker costs one batch. Each batch is stored once: its row is locked while its result
is stored and a stored batch ignores later deliveries.
"""
import uuid

from django.conf import settings
from django.db import models

from backend.studies.models import Study, System


class GenerationJob(models.Model):
    class State(models.TextChoices):
        QUEUED = "queued", "Queued"
        RUNNING = "running", "Running"
        DONE = "done", "Done"
        FAILED = "failed", "Failed"

    ACTIVE = (State.QUEUED, State.RUNNING)

    uid = models.UUIDField(default=uuid.uuid4, unique=True, editable=False)
    requested_by = models.ForeignKey(settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL,
                                     related_name="generation_jobs")
    study = models.ForeignKey(Study, null=True, blank=True, on_delete=models.CASCADE, related_name="generation_jobs")
    system = models.ForeignKey(System, null=True, blank=True, on_delete=models.PROTECT, related_name="generation_jobs")
    task_name = models.CharField(max_length=40)  # worker.generate / worker.describe, or a demo.* task
    # The work class's queue (backend/broker.py): a study's job is batch work, a visitor's is interactive.
    queue = models.CharField(max_length=20, default="batch")
    checkpoint = models.CharField(max_length=200)
    params = models.JSONField(default=dict, blank=True)  # decoding arguments sent with every batch
    state = models.CharField(max_length=10, choices=State.choices, default=State.QUEUED)
    total = models.PositiveIntegerField(default=0)
    stored = models.PositiveIntegerField(default=0)  # inputs whose result is stored (or refused, see item_errors)
    item_errors = models.JSONField(default=list, blank=True)  # [{"request_id", "label", "error"}]
    outputs = models.JSONField(default=list, blank=True)  # study-less jobs: the result, motions stored as clip uids
    error = models.TextField(blank=True)
    model_seconds = models.FloatField(default=0.0)
    created_at = models.DateTimeField(auto_now_add=True)
    started_at = models.DateTimeField(null=True, blank=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["-created_at"]

    def __str__(self):
        return f"{self.task_name} {self.checkpoint} ({self.state})"

    @property
    def is_active(self) -> bool:
        return self.state in self.ACTIVE


class GenerationBatch(models.Model):
    class State(models.TextChoices):
        QUEUED = "queued", "Queued"
        STORED = "stored", "Stored"
        FAILED = "failed", "Failed"

    job = models.ForeignKey(GenerationJob, on_delete=models.CASCADE, related_name="batches")
    index = models.PositiveIntegerField()
    request_ids = models.JSONField()  # item pks for study jobs
    payload = models.JSONField(default=dict, blank=True)  # study-less jobs carry their task's kwargs here
    task_id = models.CharField(max_length=64, blank=True, db_index=True)
    state = models.CharField(max_length=10, choices=State.choices, default=State.QUEUED)
    attempts = models.PositiveSmallIntegerField(default=0)
    error = models.TextField(blank=True)
    worker = models.CharField(max_length=200, blank=True)
    sent_at = models.DateTimeField(null=True, blank=True)
    stored_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["job", "index"]
        constraints = [models.UniqueConstraint(fields=["job", "index"], name="one_batch_per_index")]

    def __str__(self):
        return f"{self.job_id}#{self.index} ({self.state})"
