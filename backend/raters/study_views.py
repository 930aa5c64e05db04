"""The researcher's study pages that need the raters: Publish (the raters' launch checks run before the
study goes live) and live progress (assignments, tasks and per-item coverage)."""
from django.http import JsonResponse
from django.shortcuts import render
from django.urls import reverse
from django.views.decorators.http import require_POST

from backend.raters.launch import publish
from backend.raters.progress import study_progress
from backend.studies.access import EDIT, VIEW, study_view
from backend.studies.views import status_change


@require_POST
@study_view(EDIT)
def study_publish(request, study):
    return status_change(request, study, publish, "Not published", "The study is live: raters can start now.")


@study_view(VIEW)
def study_progress_page(request, study):
    return render(request, "raters/progress.html", {
        "study": study, "progress": study_progress(study),
        "json_url": reverse("rating:progress_json", args=[study.slug]),
    })


@study_view(VIEW, json=True)
def study_progress_json(request, study):
    return JsonResponse(study_progress(study))
