"""Researcher review at /studies/<slug>/work/ (staff only): assignments with their tasks; approve,
reject (with a reason) or return, per assignment or per task. Rejected and returned work leaves the
results and its items go back to the pool by themselves (the pool counts only accepted + in-flight tasks).
"""
from django.contrib import messages
from django.db.models import Count, Q
from django.shortcuts import get_object_or_404, redirect, render
from django.views.decorators.http import require_POST

from backend.raters import answers, qualification, review
from backend.raters.models import Assignment, Task
from backend.studies.access import EDIT, VIEW, study_view


def _counts():
    return {f"n_{s}": Count("tasks", filter=Q(tasks__status=s) & ~Q(tasks__purpose=Task.Purpose.QUIZ)) for s in Task.Status.values}


@study_view(VIEW)
def assignment_list(request, study):
    assignments = study.assignments.select_related("rater").annotate(**_counts())
    status = request.GET.get("status")
    if status in Assignment.Status.values:
        assignments = assignments.filter(status=status)
    reviewed = request.GET.get("review")
    if reviewed in Assignment.Review.values:
        assignments = assignments.filter(review=reviewed)
    return render(request, "raters/review_list.html", {
        "study": study, "assignments": assignments, "statuses": Assignment.Status.choices,
        "reviews": Assignment.Review.choices, "status": status, "review": reviewed,
    })


def _answers_in_words(study, task, cands) -> list[str]:
    """A choice task's answer per question, in words with the system picked ("picked B (TM2T)", "both bad")."""
    if not answers.is_choice(study) or task.answer is None:
        return []
    out = []
    for (question, words), c in zip(answers.in_words(study, task), answers.criteria(study), strict=True):
        k = answers.picked(answers.answer_for(task, c.key))
        if k is not None and k < len(task.shown_order) and task.shown_order[k] in cands:
            words += f" ({cands[task.shown_order[k]].system.name})"
        out.append(f"{question} {words}" if question else words)
    return out


@study_view(VIEW)
def assignment_detail(request, study, pk):
    assignment = get_object_or_404(Assignment.objects.select_related("rater"), pk=pk, study=study)
    rows = []
    for t in assignment.tasks.select_related("item"):
        cands = {c.pk: c for c in t.item.candidates.select_related("system")}
        rows.append({"task": t, "shown": [cands[c].system.name for c in t.shown_order if c in cands],
                     "ranked": [cands[c].system.name for c in (t.ranked_candidates or []) if c in cands],
                     "answers": _answers_in_words(study, t, cands)})
    return render(request, "raters/review_assignment.html", {
        "study": study, "assignment": assignment, "rows": rows, "record": qualification.approval_record(assignment.rater),
        "min_words": review.MIN_REASON_WORDS,
    })


@require_POST
@study_view(EDIT)
def review_assignment(request, study, pk):
    slug = study.slug
    assignment = get_object_or_404(Assignment, pk=pk, study=study)
    action = request.POST.get("action", "")
    try:
        n = review.review_assignment(assignment, action, request.POST.get("reason", ""))
    except review.ReviewError as exc:
        messages.error(request, str(exc))
        return redirect("review:assignment", slug=slug, pk=pk)
    messages.success(request, f"Assignment {assignment.get_review_display().lower()}: {n} task{'s' if n != 1 else ''} changed."
                     + (" Their items are back in the pool." if action != "approve" and n else ""))
    return redirect("review:assignment", slug=slug, pk=pk)


@require_POST
@study_view(EDIT)
def review_task(request, study, pk):
    slug = study.slug
    task = get_object_or_404(Task, pk=pk, assignment__study=study)
    try:
        review.review_task(task, request.POST.get("action", ""), request.POST.get("reason", ""))
    except review.ReviewError as exc:
        messages.error(request, str(exc))
    else:
        task.refresh_from_db()
        messages.success(request, f"Task {task.pk}: {task.get_status_display().lower()}.")
    return redirect("review:assignment", slug=slug, pk=task.assignment_id)
