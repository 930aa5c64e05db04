"""Researcher pages: study list, create/edit, detail with publish/close, imports with a preview, progress."""
from functools import wraps

from django.conf import settings
from django.contrib import messages
from django.contrib.auth.views import redirect_to_login
from django.core.exceptions import PermissionDenied
from django.core.paginator import Paginator
from django.db.models import Count, Prefetch, Q
from django.http import JsonResponse
from django.shortcuts import get_object_or_404, redirect, render
from django.urls import reverse
from django.views.decorators.http import require_POST

from backend.studies import generation, imports, publishing
from backend.studies.forms import ImportForm, StudyForm
from backend.studies.models import Candidate, Item, Study, System
from backend.studies.progress import study_progress

ITEMS_PER_PAGE = 50


def researcher_required(view=None, *, json=False):
    """Logged-in staff only: anonymous visitors go to the login page (JSON: 401), others get 403."""
    def decorator(fn):
        @wraps(fn)
        def wrapper(request, *args, **kwargs):
            user = request.user
            if not user.is_authenticated:
                if json:
                    return JsonResponse({"error": "login required"}, status=401)
                return redirect_to_login(request.get_full_path())
            if not (user.is_active and user.is_staff):
                if json:
                    return JsonResponse({"error": "researchers only"}, status=403)
                raise PermissionDenied("Researcher pages are for staff accounts.")
            return fn(request, *args, **kwargs)
        return wrapper
    return decorator(view) if view else decorator


def home(request):
    """Researchers land on their studies; everyone else on the login page."""
    return redirect("studies:list")


@researcher_required
def study_list(request):
    studies = Study.objects.select_related("owner").annotate(
        n_items=Count("items", filter=Q(items__check_kind=""), distinct=True),
        n_assignments=Count("assignments", distinct=True),
    )
    return render(request, "studies/list.html", {"studies": studies})


@researcher_required
def study_create(request):
    form = StudyForm(request.POST or None)
    if request.method == "POST" and form.is_valid():
        study = form.save(commit=False)
        study.owner = request.user
        study.save()
        messages.success(request, f"Created “{study.title}”. Next: import its items and candidates.")
        return redirect("studies:detail", slug=study.slug)
    return render(request, "studies/form.html", {"form": form, "creating": True})


@researcher_required
def study_edit(request, slug):
    study = get_object_or_404(Study, slug=slug)
    form = StudyForm(request.POST or None, instance=study)
    if request.method == "POST" and form.is_valid():
        study = form.save()
        messages.success(request, "Saved.")
        return redirect("studies:detail", slug=study.slug)
    return render(request, "studies/form.html", {"form": form, "study": study, "creating": False})


def rater_links(request, study: Study) -> list[dict]:
    """The link(s) to hand to the study's recruitment provider."""
    base = request.build_absolute_uri(f"/r/{study.slug}/")
    if study.provider == Study.Provider.PROLIFIC:
        return [{"label": "Prolific study URL (paste into Prolific; it fills in the ids)",
                 "url": base + "?PROLIFIC_PID={{%PROLIFIC_PID%}}&STUDY_ID={{%STUDY_ID%}}&SESSION_ID={{%SESSION_ID%}}"}]
    if study.provider == Study.Provider.MTURK_LEGACY:
        return [{"label": "External URL (the platform appends workerId, assignmentId and hitId)", "url": base},
                {"label": "Example of a link as a worker opens it",
                 "url": base + "?workerId=WORKER_ID&assignmentId=ASSIGNMENT_ID&hitId=HIT_ID"}]
    url = base + (f"?invite={study.invite_token}" if study.invite_token else "")
    return [{"label": "Invite link (send it to your raters)", "url": url}]


@researcher_required
def study_detail(request, slug):
    study = get_object_or_404(Study.objects.select_related("owner"), slug=slug)
    items = (Item.objects.filter(study=study, check_kind="").select_related("motion")
             .prefetch_related(Prefetch("candidates", Candidate.objects.select_related("system", "motion")))
             .order_by("id"))
    page = Paginator(items, ITEMS_PER_PAGE).get_page(request.GET.get("page"))
    systems = (System.objects.filter(candidates__item__study=study, candidates__item__check_kind="")
               .annotate(n=Count("candidates")).order_by("name"))
    counts = {
        "items": items.count(),
        "gold": items.filter(is_gold=True).count(),
        "checks": Item.objects.filter(study=study).exclude(check_kind="").count(),
    }
    can_publish = study.status in (Study.Status.DRAFT, Study.Status.READY)
    return render(request, "studies/detail.html", {
        "study": study, "page": page, "systems": systems, "counts": counts,
        "builtin_systems": System.objects.filter(kind=System.Kind.BUILTIN),
        "generation_message": generation.UNAVAILABLE_MESSAGE,
        "links": rater_links(request, study),
        "problems": publishing.structure_problems(study) if can_publish else [],
        "can_publish": can_publish,
        "can_import": can_publish,
        "preview_url": f"/r/{study.slug}/?preview=1",
        "review_url": f"/studies/{study.slug}/work/",
        "results_url": f"/results/{study.slug}/",
    })


def _status_change(request, slug, change, refused: str, done: str):
    """Publish or close: `change(study)` returns the problems that refused it (empty: done)."""
    problems = change(get_object_or_404(Study, slug=slug))
    if problems:
        messages.error(request, f"{refused}: " + "; ".join(problems) + ".")
    else:
        messages.success(request, done)
    return redirect("studies:detail", slug=slug)


@require_POST
@researcher_required
def study_publish(request, slug):
    return _status_change(request, slug, publishing.publish, "Not published", "The study is live: raters can start now.")


@require_POST
@researcher_required
def study_gold(request, slug):
    """Mark the gold items (the qualification quiz) among the items listed on one page of the study page."""
    study = get_object_or_404(Study, slug=slug)
    if study.status not in (Study.Status.DRAFT, Study.Status.READY):
        messages.error(request, "Gold items can only change before the study is published.")
        return redirect("studies:detail", slug=slug)
    try:
        listed = {int(x) for x in request.POST.getlist("listed")}
        gold = {int(x) for x in request.POST.getlist("gold")}
    except ValueError:
        messages.error(request, "That form was not filled in by this page.")
        return redirect("studies:detail", slug=slug)
    items = Item.objects.filter(study=study, check_kind="", pk__in=listed)
    items.filter(pk__in=gold & listed).update(is_gold=True)
    items.exclude(pk__in=gold).update(is_gold=False)
    n = Item.objects.filter(study=study, is_gold=True).count()
    messages.success(request, f"Saved: {n} gold item(s) for the qualification quiz.")
    page = request.POST.get("page", "")
    return redirect(reverse("studies:detail", args=[slug]) + (f"?page={page}" if page.isdigit() else ""))


@require_POST
@researcher_required
def study_close(request, slug):
    return _status_change(request, slug, publishing.close, "Not closed",
                          "Closed: no new tasks are handed out. Results stay available.")


@researcher_required
def study_progress_page(request, slug):
    study = get_object_or_404(Study, slug=slug)
    return render(request, "studies/progress.html", {
        "study": study, "progress": study_progress(study),
        "json_url": reverse("studies:progress_json", args=[study.slug]),
    })


@researcher_required(json=True)
def study_progress_json(request, slug):
    study = get_object_or_404(Study, slug=slug)
    return JsonResponse(study_progress(study))


def _import_page(request, study, form, plan=None, token=None, status=200):
    return render(request, "studies/import.html", {
        "study": study, "form": form, "plan": plan, "token": token,
        "digest": plan.digest() if plan is not None and plan.ok else "",
        "columns": ",".join(imports.TABLE_COLUMNS[study.kind]),
        "caption": study.kind == Study.Kind.CAPTION_RANKING,
        "max_mib": f"{settings.MAX_UPLOAD_BYTES / 2**20:.0f}",
    }, status=status)


def _importable(request, study) -> bool:
    if study.status in (Study.Status.DRAFT, Study.Status.READY):
        return True
    messages.error(request, f"The study is {study.get_status_display().lower()}: items and candidates can only "
                            "be imported while it is a draft or ready.")
    return False


@researcher_required
def study_import(request, slug):
    """Upload → parse → preview. Nothing is stored here except the parked upload for the confirm step."""
    study = get_object_or_404(Study, slug=slug)
    if not _importable(request, study):
        return redirect("studies:detail", slug=slug)
    if request.method != "POST":
        return _import_page(request, study, ImportForm())
    form = ImportForm(request.POST, request.FILES)
    if not form.is_valid():
        return _import_page(request, study, form, status=400)
    upload = form.cleaned_data["file"]
    data = upload.read()
    plan = imports.build_plan(study, upload.name, data)
    token = imports.stage_upload(request.session, study, upload.name, data) if plan.ok else None
    return _import_page(request, study, ImportForm(), plan=plan, token=token, status=200 if plan.ok else 400)


@require_POST
@researcher_required
def study_import_confirm(request, slug):
    study = get_object_or_404(Study, slug=slug)
    token = request.POST.get("token", "")
    if request.POST.get("cancel"):
        imports.discard_staged(request.session, token)
        messages.info(request, "Import cancelled: nothing was stored.")
        return redirect("studies:import", slug=slug)
    if not _importable(request, study):
        return redirect("studies:detail", slug=slug)
    staged = imports.load_staged(request.session, study, token)
    if staged is None:
        messages.error(request, "This preview has expired or was already imported. Upload the file again.")
        return redirect("studies:import", slug=slug)
    name, data = staged
    plan = imports.build_plan(study, name, data)
    if not plan.ok or plan.digest() != request.POST.get("digest"):
        imports.discard_staged(request.session, token)
        new_token = imports.stage_upload(request.session, study, name, data) if plan.ok else None
        messages.error(request, "The study changed since the preview, so nothing was imported. "
                                "Check the updated preview below.")
        return _import_page(request, study, ImportForm(), plan=plan, token=new_token, status=409)
    try:
        counts = imports.apply_plan(plan)
    except imports.StaleImport as exc:
        imports.discard_staged(request.session, token)
        messages.error(request, f"Nothing was imported: {exc}.")
        return redirect("studies:import", slug=slug)
    imports.discard_staged(request.session, token)
    messages.success(request, f"Imported {name}: {counts['items']} item(s), {counts['candidates']} candidate(s), "
                              f"{counts['clips']} motion clip(s), {counts['systems']} new system(s).")
    return redirect("studies:detail", slug=slug)
