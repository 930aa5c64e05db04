"""Researcher review: approve, reject (with a reason the rater sees) or return a rater's work. Rejected or
returned tasks leave the results and their items go back to the pool; approvals build the rater's record."""
from django.db import transaction

from backend.raters import clock
from backend.raters.models import Assignment, Task
from backend.raters.pool import ACCEPTED

MIN_REASON_WORDS = 4

REVIEW_ACTIONS = {"approve": Assignment.Review.APPROVED, "reject": Assignment.Review.REJECTED,
                  "return": Assignment.Review.RETURNED}


class ReviewError(ValueError):
    pass


def _check_review(action: str, reason: str) -> str:
    if action not in REVIEW_ACTIONS:
        raise ReviewError(f"Unknown action {action!r}: approve, reject or return.")
    reason = (reason or "").strip()
    if action == "reject" and len(reason.split()) < MIN_REASON_WORDS:
        raise ReviewError(f"Rejecting needs a reason of at least {MIN_REASON_WORDS} words; the rater sees it. "
                          "Consider returning the work instead, which does not count against their record.")
    return reason


def _apply_review(tasks, action: str, reason: str, now) -> int:
    review = REVIEW_ACTIONS[action]
    if action == "approve":
        # Approving also overrides an earlier rejection or return (the work counts again).
        approved = tasks.filter(status=ACCEPTED).update(review=review, reviewed_at=now)
        return approved + tasks.filter(status=Task.Status.REJECTED_BY_RESEARCHER).update(
            status=ACCEPTED, status_reason="", review=review, reviewed_at=now)
    return tasks.filter(status__in=[ACCEPTED, Task.Status.REJECTED_BY_RESEARCHER]).update(
        status=Task.Status.REJECTED_BY_RESEARCHER, review=review, reviewed_at=now,
        status_reason=reason or ("Returned by the researcher." if action == "return" else ""))


def review_assignment(assignment: Assignment, action: str, reason: str = "") -> int:
    """Approve, reject (with a reason) or return a whole assignment; returns the number of tasks changed.
    Rejected or returned tasks leave the results and their items go back to the pool."""
    reason = _check_review(action, reason)
    now = clock.now()
    with transaction.atomic():
        changed = _apply_review(assignment.tasks.filter(purpose=Task.Purpose.RATING), action, reason, now)
        assignment.review, assignment.review_reason = REVIEW_ACTIONS[action], reason
        assignment.save(update_fields=["review", "review_reason"])
    return changed


def review_task(task: Task, action: str, reason: str = "") -> int:
    reason = _check_review(action, reason)
    if task.purpose != Task.Purpose.RATING:
        raise ReviewError("Only rating tasks are reviewed; quiz answers and attention checks are scored automatically.")
    return _apply_review(Task.objects.filter(pk=task.pk), action, reason, clock.now())
