"""The researcher's study pages that need the raters: Publish (a summary to confirm; the raters' launch checks
run before the study goes live) and live progress (assignments, tasks and per-item coverage)."""
from django.contrib import messages
from django.http import JsonResponse
from django.shortcuts import redirect, render
from django.urls import reverse

from backend.raters.launch import launch_summary, publish
from backend.raters.progress import study_progress
from backend.studies.access import EDIT, VIEW, study_view


@study_view(EDIT)
def study_publish(request, study):
    """GET: the summary to confirm (design, what it takes, identical candidates merged) or why Publish refuses;
    POST with the summary's fingerprint: publish. A POST without it, or after the study changed, shows the
    summary again."""
    if request.method == "POST" and request.POST.get("confirm"):
        if request.POST.get("summary") != launch_summary(study).fingerprint:
            messages.error(request, "The study changed since that summary, so it was not published. Check the "
                                    "summary below and confirm again.")
            return redirect("rating:publish", slug=study.slug)
        problems = publish(study)
        if problems:
            messages.error(request, "Not published: " + "; ".join(problems) + ".")
        else:
            messages.success(request, "The study is live: raters can start now.")
        return redirect("studies:detail", slug=study.slug)
    if request.method == "POST":
        return redirect("rating:publish", slug=study.slug)
    summary = launch_summary(study)
    return render(request, "raters/publish.html", {"study": study, "summary": summary,
                                                   "can_publish": study.is_editable})


@study_view(VIEW)
def study_progress_page(request, study):
    return render(request, "raters/progress.html", {
        "study": study, "progress": study_progress(study),
        "json_url": reverse("rating:progress_json", args=[study.slug]),
    })


@study_view(VIEW, json=True)
def study_progress_json(request, study):
    return JsonResponse(study_progress(study))
