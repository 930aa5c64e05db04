"""Researcher review at /studies/<slug>/work/ (staff only): assignments with their tasks; approve,
reject (with a reason) or return, per assignment or per task. Rejected and returned work leaves the
results and its items go back to the pool by themselves (the pool counts only accepted + in-flight tasks).
"""
from functools import wraps

from django.contrib import messages
from django.contrib.auth.views import redirect_to_login
from django.db.models import Count, Q
from django.shortcuts import get_object_or_404, redirect, render
from django.views.decorators.http import require_POST

from backend.raters import engine
from backend.raters.models import Assignment, Task
from backend.studies.models import Study


def staff_required(view):
    @wraps(view)
    def wrapper(request, *args, **kwargs):
        if not request.user.is_authenticated:
            return redirect_to_login(request.get_full_path())
        if not request.user.is_staff:
            return render(request, "raters/problem.html", {"title": "Researchers only",
                          "message": "This page is for researchers; your account is not a researcher account."}, status=403)
        return view(request, *args, **kwargs)
    return wrapper


def _counts():
    return {f"n_{s}": Count("tasks", filter=Q(tasks__status=s) & ~Q(tasks__purpose=Task.Purpose.QUIZ)) for s in Task.Status.values}


@staff_required
def assignment_list(request, slug):
    study = get_object_or_404(Study, slug=slug)
    assignments = study.assignments.select_related("rater").annotate(**_counts())
    status = request.GET.get("status")
    if status in Assignment.Status.values:
        assignments = assignments.filter(status=status)
    review = request.GET.get("review")
    if review in Assignment.Review.values:
        assignments = assignments.filter(review=review)
    return render(request, "raters/review_list.html", {
        "study": study, "assignments": assignments, "statuses": Assignment.Status.choices,
        "reviews": Assignment.Review.choices, "status": status, "review": review,
    })


@staff_required
def assignment_detail(request, slug, pk):
    study = get_object_or_404(Study, slug=slug)
    assignment = get_object_or_404(Assignment.objects.select_related("rater"), pk=pk, study=study)
    rows = []
    for t in assignment.tasks.select_related("item"):
        cands = {c.pk: c for c in t.item.candidates.select_related("system")}
        rows.append({"task": t, "shown": [cands[c].system.name for c in t.shown_order if c in cands],
                     "ranked": [cands[c].system.name for c in (t.ranked_candidates or []) if c in cands]})
    return render(request, "raters/review_assignment.html", {
        "study": study, "assignment": assignment, "rows": rows, "record": engine.approval_record(assignment.rater),
        "min_words": engine.MIN_REASON_WORDS,
    })


@staff_required
@require_POST
def review_assignment(request, slug, pk):
    study = get_object_or_404(Study, slug=slug)
    assignment = get_object_or_404(Assignment, pk=pk, study=study)
    action = request.POST.get("action", "")
    try:
        n = engine.review_assignment(assignment, action, request.POST.get("reason", ""))
    except engine.ReviewError as exc:
        messages.error(request, str(exc))
        return redirect("review:assignment", slug=slug, pk=pk)
    messages.success(request, f"Assignment {assignment.get_review_display().lower()}: {n} task{'s' if n != 1 else ''} changed."
                     + (" Their items are back in the pool." if action != "approve" and n else ""))
    return redirect("review:assignment", slug=slug, pk=pk)


@staff_required
@require_POST
def review_task(request, slug, pk):
    study = get_object_or_404(Study, slug=slug)
    task = get_object_or_404(Task, pk=pk, assignment__study=study)
    try:
        engine.review_task(task, request.POST.get("action", ""), request.POST.get("reason", ""))
    except engine.ReviewError as exc:
        messages.error(request, str(exc))
    else:
        task.refresh_from_db()
        messages.success(request, f"Task {task.pk}: {task.get_status_display().lower()}.")
    return redirect("review:assignment", slug=slug, pk=task.assignment_id)
