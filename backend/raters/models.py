"""Raters and their work (docs/design.md, "Domain model"): Rater, Qualification, Assignment, Task."""
from django.db import models

from backend.studies.models import Candidate, Item, Study


class Rater(models.Model):
    """Anonymous (in-house) or external (Prolific PID, MTurk workerId) identity."""

    provider = models.CharField(max_length=20, choices=Study.Provider.choices)
    external_id = models.CharField(max_length=200)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        constraints = [models.UniqueConstraint(fields=["provider", "external_id"], name="unique_rater")]

    def __str__(self):
        return f"{self.provider}:{self.external_id}"


class Qualification(models.Model):
    class Via(models.TextChoices):
        QUIZ = "quiz", "Passed the quiz"
        APPROVAL_RECORD = "approval_record", "Approval record"
        GRANTED = "granted", "Granted by a researcher"

    rater = models.ForeignKey(Rater, on_delete=models.CASCADE, related_name="qualifications")
    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="qualifications")
    passed = models.BooleanField()
    via = models.CharField(max_length=20, choices=Via.choices)
    score = models.FloatField(null=True, blank=True)
    created_at = models.DateTimeField(auto_now_add=True)

    class Meta:
        constraints = [models.UniqueConstraint(fields=["rater", "study"], name="one_qualification_per_study")]


class Assignment(models.Model):
    """One rater's bundle of items in a study."""

    class Status(models.TextChoices):
        ACTIVE = "active", "In progress"
        COMPLETED = "completed", "Completed"
        FAILED_ATTENTION = "failed_attention", "Failed attention checks"
        NO_CONSENT = "no_consent", "Declined consent"
        NOT_QUALIFIED = "not_qualified", "Failed qualification"
        EXPIRED = "expired", "Expired"

    class Review(models.TextChoices):
        PENDING = "pending", "Awaiting review"
        APPROVED = "approved", "Approved"
        REJECTED = "rejected", "Rejected"
        RETURNED = "returned", "Returned"

    study = models.ForeignKey(Study, on_delete=models.CASCADE, related_name="assignments")
    rater = models.ForeignKey(Rater, on_delete=models.CASCADE, related_name="assignments")
    status = models.CharField(max_length=20, choices=Status.choices, default=Status.ACTIVE)
    review = models.CharField(max_length=20, choices=Review.choices, default=Review.PENDING)
    review_reason = models.TextField(blank=True)
    # Provider parameters as they arrived (PROLIFIC STUDY_ID/SESSION_ID, MTurk assignmentId/hitId...).
    external = models.JSONField(default=dict, blank=True)
    consented_at = models.DateTimeField(null=True, blank=True)
    started_at = models.DateTimeField(auto_now_add=True)
    completed_at = models.DateTimeField(null=True, blank=True)
    completion_code = models.CharField(max_length=40, blank=True)

    class Meta:
        ordering = ["-started_at"]
        constraints = [models.UniqueConstraint(fields=["study", "rater"], name="one_assignment_per_rater")]

    def __str__(self):
        return f"{self.study.slug} · {self.rater}"


class Task(models.Model):
    """One item inside an assignment, with the order shown and what the rater answered."""

    class Status(models.TextChoices):
        PENDING = "pending", "Pending"
        ACCEPTED = "accepted", "Accepted"
        REJECTED_TOO_FAST = "rejected_too_fast", "Rejected: too fast"
        FAILED_ATTENTION = "failed_attention_check", "Failed attention check"
        REJECTED_BY_RESEARCHER = "rejected_by_researcher", "Rejected by researcher"
        ABANDONED = "abandoned", "Abandoned"

    class Purpose(models.TextChoices):
        RATING = "rating", "Rating"
        QUIZ = "quiz", "Qualification quiz"
        ATTENTION = "attention", "Attention check"

    assignment = models.ForeignKey(Assignment, on_delete=models.CASCADE, related_name="tasks")
    item = models.ForeignKey(Item, on_delete=models.PROTECT, related_name="tasks")
    purpose = models.CharField(max_length=20, choices=Purpose.choices, default=Purpose.RATING)
    position = models.PositiveSmallIntegerField(help_text="Order of the task within its assignment.")
    # Candidate ids in display order: display index k shows shown_order[k].
    shown_order = models.JSONField()
    # Which cyclic shift of the item's base order this task got (counterbalancing across raters).
    shift = models.PositiveSmallIntegerField(default=0)
    first_served_at = models.DateTimeField(null=True, blank=True)
    submitted_at = models.DateTimeField(null=True, blank=True)
    expires_at = models.DateTimeField(null=True, blank=True)
    # The rater's answer as display indices, most to least preferred, and the same as candidate ids.
    ranking = models.JSONField(null=True, blank=True)
    ranked_candidates = models.JSONField(null=True, blank=True)
    # {criterion_key: answer} for every criterion of the study's protocol (backend/raters/answers.py): a ranking
    # (as `ranking` above), or {"verdict": "pick"|"same"|"all_good"|"all_bad", "pick": display index or null}.
    answer = models.JSONField(null=True, blank=True)
    status = models.CharField(max_length=30, choices=Status.choices, default=Status.PENDING, db_index=True)
    status_reason = models.TextField(blank=True)
    # Client-side record from the ranking widget: touched flag, play/pause/scrub events, share played.
    events = models.JSONField(default=dict, blank=True)
    # The researcher's decision on this task (set per task, or for every task of a reviewed assignment).
    # Approval records for qualification count these: approved vs rejected ("returned" counts neither way).
    review = models.CharField(max_length=20, choices=Assignment.Review.choices, blank=True, default="")
    reviewed_at = models.DateTimeField(null=True, blank=True)

    class Meta:
        ordering = ["assignment", "position"]
        constraints = [
            models.UniqueConstraint(fields=["assignment", "item"], name="rater_sees_item_once"),
        ]
        indexes = [
            # Expiry looks only at pending tasks past expires_at: a partial index keeps that cheap however
            # many finished tasks (and their dead row versions) the table holds.
            models.Index(fields=["expires_at"], condition=models.Q(status="pending"), name="task_pending_expiry"),
        ]

    def __str__(self):
        return f"task {self.pk} ({self.status})"

    @property
    def seconds_taken(self):
        if self.first_served_at and self.submitted_at:
            return (self.submitted_at - self.first_served_at).total_seconds()
        return None

    def candidates_in_order(self):
        by_id = {c.id: c for c in Candidate.objects.filter(id__in=self.shown_order).select_related("motion")}
        return [by_id[cid] for cid in self.shown_order]
