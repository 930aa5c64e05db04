"""Researcher pages and JSON for generation: start over a study, job state (pages and the demo poll it), retry."""
from django.contrib import messages
from django.http import Http404, JsonResponse
from django.shortcuts import redirect
from django.views.decorators.http import require_GET, require_POST

from backend import broker
from backend.generation import jobs, systems
from backend.generation.models import GenerationJob
from backend.studies import access
from backend.studies.access import EDIT, VIEW, object_view, study_view
from backend.studies.models import Study

RECENT_JOBS = 10


def panel_context(study: Study) -> dict:
    """What the study page's "Generate candidates" card shows. Never raises: a dead broker is a message."""
    recent = list(study.generation_jobs.select_related("system").order_by("-created_at")[:RECENT_JOBS])
    ctx = {"generation_jobs": recent, "generation_offers": [], "generation_message": "", "generation_workers": 0}
    try:
        inventories = systems.worker_checkpoints()
    except Exception as exc:  # noqa: BLE001 - the broker is away: the page still renders, saying so
        ctx["generation_message"] = f"{jobs.UNAVAILABLE}: the task queue cannot be reached ({exc})."
        inventories = {}
    ctx["generation_workers"] = len(inventories)
    offers = systems.offers_for(study, inventories)
    lacking = {}
    for o in offers:
        system = study_system(o)
        lacking[o.key] = len(jobs.missing_items(study, system))
    ctx["generation_offers"] = [{"offer": o, "lacking": lacking[o.key]} for o in offers]
    if not inventories and not ctx["generation_message"]:
        ctx["generation_message"] = ("No batch worker is running right now; jobs you start wait in the queue until one "
                                     f"does ({broker.start_hint(broker.BATCH)}).")
    return ctx


def study_system(offer):
    from backend.studies.models import System

    return System.objects.filter(name=offer.name, kind=System.Kind.BUILTIN).first()


@require_POST
@study_view(EDIT)
def study_generate(request, study):
    slug = study.slug
    wanted = request.POST.getlist("offer")
    if not wanted:
        messages.error(request, "Choose at least one built-in system to generate candidates with.")
        return redirect("studies:detail", slug=slug)
    try:
        inventories = systems.worker_checkpoints()
    except Exception as exc:  # noqa: BLE001 - kombu and redis raise many kinds; the message says which
        messages.error(request, f"{jobs.UNAVAILABLE}: the task queue cannot be reached ({exc}). Nothing was queued.")
        return redirect("studies:detail", slug=slug)
    offers = {o.key: o for o in systems.offers_for(study, inventories)}
    started = []
    for key in wanted:
        offer = offers.get(key)
        if offer is None:
            messages.error(request, f"“{key.split('|')[-1]}” is not offered for this study (no worker holds its "
                                    f"checkpoint, or it does not fit the study).")
            continue
        try:
            job = jobs.start_for_study(study, systems.system_for(offer), request.user)
        except (jobs.GenerationRefused, jobs.ServiceUnavailable, ValueError) as exc:
            messages.error(request, f"{offer.name}: {exc}")
            continue
        if job is None:
            messages.info(request, f"{offer.name}: nothing was queued: no item lacks this system's candidate (or the "
                                   "study has no items to fill yet: import them first).")
        else:
            started.append(f"{offer.name} ({job.total} item{'s' if job.total != 1 else ''})")
    if started:
        messages.success(request, "Generating: " + ", ".join(started) + ". Progress is shown below.")
    return redirect(f"/studies/{slug}/#generation")


def _job_for(request, uid) -> GenerationJob:
    job = GenerationJob.objects.select_related("study", "system").filter(uid=uid).first()
    if job is None:
        raise Http404("no such generation job")
    return job


def _may_see(request, job) -> bool:
    # A study's jobs are for those who may view the study; a demo job is seen by whoever holds its unguessable id.
    return job.study_id is None or access.can(request.user, job.study, VIEW)


@require_GET
@object_view
def job_json(request, uid):
    job = _job_for(request, uid)
    if not _may_see(request, job):
        return JsonResponse({"error": "no such generation job"}, status=404)
    body = jobs.status(job)
    if not body["service"]["available"]:
        body["error_message"] = body["service"]["message"]
        return JsonResponse(body, status=503)
    return JsonResponse(body)


@require_POST
@object_view(researcher=True)
def job_retry(request, uid):
    job = _job_for(request, uid)
    if job.study_id is not None:
        access.check(request.user, job.study, EDIT)
    try:
        n = jobs.retry(job)
    except jobs.ServiceUnavailable as exc:
        if request.headers.get("accept", "").startswith("application/json"):
            return JsonResponse({"error": str(exc)}, status=503)
        messages.error(request, str(exc))
    else:
        if request.headers.get("accept", "").startswith("application/json"):
            return JsonResponse({"resent": n, "job": str(job.uid)})
        messages.success(request, f"Resent {n} failed batch{'es' if n != 1 else ''}." if n else "Nothing to retry.")
    return redirect(f"/studies/{job.study.slug}/#generation" if job.study_id else "/")
