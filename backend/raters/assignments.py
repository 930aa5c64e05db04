"""One rater's assignment in a study: consent, the task to show now (quiz first when the study asks for
qualification), the page's "Task 3 of 8", and its end with the provider's completion code."""
from django.db import DatabaseError, connection, transaction
from django.db.models import Q

from backend.raters import clock, lookups, providers
from backend.raters.models import Assignment, Rater, Task
from backend.raters.pool import (
    PENDING,
    SlotTaken,
    assignment_tasks,
    create_next,
    expire_due,
    lock_assignment,
    plan,
    task_of,
)
from backend.raters.qualification import qualification_step
from backend.studies.models import Study


def start_assignment(study: Study, identity: providers.Identity, consent: bool) -> Assignment:
    """Record the consent decision; one assignment per rater and study (a second call returns the first).
    Two plain INSERTs, each doing nothing on a conflict with the row a concurrent request (or an earlier
    study, for the rater) stored; only then is that row read."""
    rater = Rater(provider=identity.provider, external_id=identity.external_id)
    if not lookups.insert(rater, conflict="provider, external_id"):
        rater = Rater.objects.get(provider=identity.provider, external_id=identity.external_id)
    now = clock.now()
    assignment = Assignment(study=study, rater=rater, external=identity.params, consented_at=now if consent else None)
    if not lookups.insert(assignment, conflict="study_id, rater_id"):
        return Assignment.objects.select_related("rater").get(study=study, rater=rater)
    if not consent:
        finish(assignment, Assignment.Status.NO_CONSENT, now)
    return assignment


def finish(assignment: Assignment, status: str, now=None) -> None:
    assignment.status = status
    assignment.completed_at = now or clock.now()
    assignment.completion_code = providers.completion_code(assignment.study, status)
    # assignment.save(update_fields=…) as one plain UPDATE (the last submission of every rater makes it)
    if not lookups.update(assignment, ["status", "completed_at", "completion_code"]):
        raise DatabaseError("Save with update_fields did not affect any rows.")


# A decision that found its locked item full is taken again; each try sees that item full, so this bound is
# never reached in practice (it would take this many raters taking a last slot under this rater's feet).
DECISION_TRIES = 50


def current_task(assignment: Assignment, study: Study | None = None) -> Task | None:
    """The task this rater should see now (creating it if needed), or None when the assignment is over,
    in which case its status says why (completed, failed attention, not qualified). `study`: the
    assignment's study as the request already has it (else it is fetched)."""
    expire_due(assignment.study_id)
    if study is None or study.pk != assignment.study_id:
        study = Study.objects.get(pk=assignment.study_id)
    assignment.study = study
    for _ in range(DECISION_TRIES):
        try:
            with transaction.atomic():
                return _decide(assignment, study)
        except SlotTaken:
            continue  # rolled back, which released the full item's lock: rank the open items again
    raise RuntimeError(f"no free slot claimed in {DECISION_TRIES} tries")


def _decide(assignment: Assignment, study: Study) -> Task | None:
    # One decision at a time per rater (a double-clicked /next/ waits for the first); the item slot is locked
    # by pool.claim_slot, so raters of the same study never wait for each other here.
    state = lock_assignment(assignment.pk)
    if state is None:
        return None
    assignment.status, consented = state
    if assignment.status != Assignment.Status.ACTIVE or not consented:
        return None
    now = clock.now()
    rows = assignment_tasks(assignment.pk)  # after the lock: sees what the previous decision committed
    pending = next((r for r in rows if r.status == PENDING), None)
    if pending:
        return task_of(pending, assignment)
    if study.requires_qualification:
        state = qualification_step(assignment, study, now)
        if isinstance(state, Task):
            return state
        if state is False:
            finish(assignment, Assignment.Status.NOT_QUALIFIED, now)
            return None
    task = None
    if study.status == Study.Status.LIVE:
        task = create_next(assignment, study, now, rows)
    if task is None:
        finish(assignment, Assignment.Status.COMPLETED, now)
    return task


def progress(task: Task) -> dict:
    """What the page says: "Qualification question 1 of 3" or "Task 3 of 8"."""
    a = task.assignment
    if task.purpose == Task.Purpose.QUIZ:
        quiz = a.tasks.filter(purpose=Task.Purpose.QUIZ)
        return {"label": "Qualification question", "current": quiz.filter(position__lte=task.position).count(),
                "total": quiz.count()}
    total, _ = plan(a)
    current = getattr(task, "work_upto", None)  # counted with the task (lookups.task_with_study)
    if current is None:
        current = a.tasks.exclude(purpose=Task.Purpose.QUIZ).filter(position__lte=task.position).count()
    return {"label": "Task", "current": current, "total": total}


def serve(task: Task) -> Task:
    """Record the first time the server shows the task; a reload keeps the first time. (Plain SQL: this runs on
    every task page, and the ORM's UPDATE costs it ten times the CPU.)"""
    if task.first_served_at is None:
        now = clock.now()
        with connection.cursor() as cursor:
            cursor.execute("UPDATE raters_task SET first_served_at = %s WHERE id = %s AND first_served_at IS NULL",
                           [connection.ops.adapt_datetimefield_value(now), task.pk])
            updated = cursor.rowcount
        if updated:
            task.first_served_at = now
        else:  # served at the same moment by another request: its time counts
            task.refresh_from_db(fields=["first_served_at"])
    return task


def holds_clip(request, clip, studies) -> bool:
    """Whether the rater of this browser session (their identity per study: providers.stored_identity) holds a
    task in one of `studies` that shows `clip`, as the item's motion or a candidate's. One query, none without an
    identity. backend/studies/access.py asks this (registered in apps.py) for clips only unpublished studies show."""
    mine = Q()
    for study in studies:
        ident = providers.stored_identity(request, study)
        if ident is not None:
            mine |= Q(assignment__study_id=study.pk, assignment__rater__provider=ident.provider,
                      assignment__rater__external_id=ident.external_id)
    if not mine:
        return False
    return Task.objects.filter(mine).filter(Q(item__motion=clip) | Q(item__candidates__motion=clip)).exists()
