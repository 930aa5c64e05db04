"""Results-side data: automatic metric scores attached to candidates, and stored aggregation runs."""
from django.db import models

from backend.studies.models import Item, Study, System


class MetricScore(models.Model):
    """An automatic score (BLEU, CIDEr, R-precision, FID, ...) for one system's output on one item.
    `item` empty means a system-level score (e.g. FID, which has no per-item value)."""

    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="metric_scores")
    item = models.ForeignKey(Item, null=True, blank=True, on_delete=models.CASCADE, related_name="metric_scores")
    system = models.ForeignKey(System, on_delete=models.CASCADE, related_name="metric_scores")
    metric = models.CharField(max_length=100)
    value = models.FloatField()
    higher_is_better = models.BooleanField(default=True)
    uploaded_at = models.DateTimeField(auto_now=True)

    class Meta:
        ordering = ("metric", "system", "item")
        constraints = (
            models.UniqueConstraint(fields=["study", "item", "system", "metric"], name="one_score_per_cell"),
        )

    def __str__(self):
        where = self.item.external_id if self.item_id else "system level"
        return f"{self.metric}({self.system}, {where}) = {self.value:g}"


class AggregateResult(models.Model):
    """One aggregation of a study's accepted rankings, keyed by a fingerprint of its inputs, so the page
    recomputes only when the data change. Large studies fill it from a `web`-queue Celery task."""

    class Status(models.TextChoices):
        QUEUED = "queued", "Queued"
        RUNNING = "running", "Running"
        DONE = "done", "Done"
        FAILED = "failed", "Failed"

    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="aggregate_results")
    fingerprint = models.CharField(max_length=64)
    status = models.CharField(max_length=10, choices=Status.choices, default=Status.QUEUED)
    task_id = models.CharField(max_length=64, blank=True)
    done = models.PositiveIntegerField(default=0)
    total = models.PositiveIntegerField(default=0)
    n_rankings = models.PositiveIntegerField(default=0)
    payload = models.JSONField(null=True, blank=True)
    figures = models.JSONField(default=dict, blank=True)
    error = models.TextField(blank=True)
    seconds = models.FloatField(null=True, blank=True)
    created_at = models.DateTimeField(auto_now_add=True)
    finished_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ("-created_at",)
        constraints = (models.UniqueConstraint(fields=["study", "fingerprint"], name="one_result_per_fingerprint"),)

    def __str__(self):
        return f"{self.study.slug} {self.fingerprint[:8]} ({self.status})"
