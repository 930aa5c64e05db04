"""Researcher pages: study list, create/edit, detail with close, gold items, imports with a preview.
(Publishing and live progress need the raters: backend/raters/study_views.py.)"""
from django.conf import settings
from django.contrib import messages
from django.core.paginator import Paginator
from django.db.models import Count, Prefetch
from django.http import HttpResponse
from django.shortcuts import redirect, render
from django.urls import reverse
from django.views.decorators.http import require_POST

from backend.studies import access, duplicates, previews, publishing, twins
from backend.studies import status as study_status
from backend.studies.access import EDIT, OWN, VIEW, researcher_required, study_view
from backend.studies.forms import ImportForm, StudyForm
from backend.studies.imports import applying, problems, staging
from backend.studies.imports.plan import TABLE_COLUMNS
from backend.studies.imports.validation import build_plan
from backend.studies.models import Candidate, Item, Study, StudyShare, System, regular_items_q
from backend.studies.sharing import ShareRefused, share, unshare

ITEMS_PER_PAGE = 50
PREVIEW_ROWS = 200  # rows of each table in an import preview; the counts cover the rest


@researcher_required
def study_list(request):
    studies = access.studies_for(request.user).select_related("owner").annotate(
        n_items=Count("items", filter=regular_items_q("items__"), distinct=True),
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


@study_view(EDIT)
def study_edit(request, study):
    form = StudyForm(request.POST or None, instance=study)
    if request.method == "POST" and form.is_valid():
        study = form.save()
        changed = duplicates.apply_setting(study) if "keep_duplicate_candidates" in form.changed_data else 0
        study_status.refresh_readiness(study)  # the settings are part of what stops publishing
        messages.success(request, "Saved." + (f" {changed} identical candidate{'s are' if changed != 1 else ' is'} now "
                                               + ("shown separately." if study.keep_duplicate_candidates else
                                                  "merged into one shown candidate.") if changed else ""))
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


@study_view(VIEW)
def study_detail(request, study):
    items = (Item.objects.filter(study=study).regular().select_related("motion")
             .prefetch_related(Prefetch("candidates", Candidate.objects.select_related("system", "motion")))
             .order_by("id"))
    page = Paginator(items, ITEMS_PER_PAGE).get_page(request.GET.get("page"))
    systems = (System.objects.filter(regular_items_q("candidates__item__"), candidates__item__study=study)
               .annotate(n=Count("candidates")).order_by("name"))
    counts = {
        "items": items.count(),
        "gold": items.filter(is_gold=True).count(),
        "checks": Item.objects.filter(study=study).checks().count(),
    }
    can_edit = access.can(request.user, study, EDIT)
    can_publish = can_edit and study.is_editable
    is_owner = access.can(request.user, study, OWN)
    return render(request, "studies/detail.html", {
        "study": study, "page": page, "systems": systems, "counts": counts,
        "builtin_systems": System.objects.filter(kind=System.Kind.BUILTIN),
        "links": rater_links(request, study),
        "problems": publishing.structure_problems(study) if can_publish else [],
        "duplicates": duplicates.report(study),
        "can_publish": can_publish,
        "can_import": can_publish,
        "can_edit": can_edit,
        "is_owner": is_owner,
        "my_role": dict(StudyShare.Role.choices).get(study.shares.filter(user=request.user)
                                                     .values_list("role", flat=True).first()),
        "shares": study.shares.select_related("user") if is_owner else [],
        "roles": StudyShare.Role.choices,
        "protocol_choices": list(Study.PROTOCOL_NAMES.items()),
        "preview_url": f"/r/{study.slug}/?preview=1",
        "review_url": f"/studies/{study.slug}/work/",
        "results_url": f"/results/{study.slug}/",
    })


@require_POST
@study_view(OWN)
def study_sharing(request, study):
    """The owner adds a researcher, changes their role, or stops sharing."""
    username = request.POST.get("username", "")
    if request.POST.get("remove"):
        if unshare(study, username):
            messages.success(request, f"{username} no longer has access to this study.")
        else:
            messages.error(request, f"The study was not shared with {username!r}.")
    else:
        try:
            _, created = share(study, username, request.POST.get("role", ""))
        except ShareRefused as exc:
            messages.error(request, f"Not shared: {exc}.")
        else:
            role = request.POST["role"]
            messages.success(request, f"Shared with {username.strip()} as {role}." if created
                             else f"{username.strip()} is now {role}.")
    return redirect(reverse("studies:detail", args=[study.slug]) + "#sharing")


def status_change(request, study, change, refused: str, done: str):
    """Publish or close: `change(study)` returns the problems that refused it (empty: done)."""
    problems = change(study)
    if problems:
        messages.error(request, f"{refused}: " + "; ".join(problems) + ".")
    else:
        messages.success(request, done)
    return redirect("studies:detail", slug=study.slug)


@require_POST
@study_view(EDIT)
def study_gold(request, study):
    """Mark the gold items (the qualification quiz) among the items listed on one page of the study page."""
    slug = study.slug
    if not study.is_editable:
        messages.error(request, "Gold items can only change before the study is published.")
        return redirect("studies:detail", slug=slug)
    try:
        listed = {int(x) for x in request.POST.getlist("listed")}
        gold = {int(x) for x in request.POST.getlist("gold")}
    except ValueError:
        messages.error(request, "That form was not filled in by this page.")
        return redirect("studies:detail", slug=slug)
    items = Item.objects.filter(study=study, pk__in=listed).regular()
    items.filter(pk__in=gold & listed).update(is_gold=True)
    items.exclude(pk__in=gold).update(is_gold=False)
    study_status.refresh_readiness(study)  # gold items are not rated: the items left to rate may be too few
    n = Item.objects.filter(study=study, is_gold=True).count()
    messages.success(request, f"Saved: {n} gold item(s) for the qualification quiz.")
    page = request.POST.get("page", "")
    return redirect(reverse("studies:detail", args=[slug]) + (f"?page={page}" if page.isdigit() else ""))


@require_POST
@study_view(EDIT)
def study_merge_duplicates(request, study):
    """Merge the identical candidates of every item (the study page's button when some are shown twice)."""
    if not study.is_editable:
        messages.error(request, f"The study is {study.get_status_display().lower()}: what its items show can only "
                                "change before it is published.")
    elif study.keep_duplicate_candidates:
        messages.error(request, "This study keeps identical candidates apart (setting “keep duplicate candidates”); "
                                "turn the setting off to merge them.")
    else:
        n = duplicates.merge_duplicates(Item.objects.filter(study=study).regular())
        study_status.refresh_readiness(study)
        messages.success(request, f"Merged {n} identical candidate{'s' if n != 1 else ''}: each is shown once and its "
                                  "rank is credited to every system that produced it." if n else
                         "No identical candidates to merge.")
    return redirect(reverse("studies:detail", args=[study.slug]) + "#ready-h")


@require_POST
@study_view(EDIT)
def study_twin(request, study):
    """"Create a <protocol> twin of this study": the same items and candidates asked with another protocol."""
    try:
        twin = twins.make_twin(study, request.POST.get("protocol", ""), request.user)
    except twins.TwinRefused as exc:
        messages.error(request, f"No twin was made: {exc}")
        return redirect("studies:detail", slug=study.slug)
    study_status.refresh_readiness(twin)
    messages.success(request, f"Created “{twin.title}”, a {twin.protocol_name} twin "
                              f"of “{study.title}” with the same {twin.items.count()} items and their candidates. "
                              "Check its settings, then publish it beside the original.")
    return redirect("studies:detail", slug=twin.slug)


@require_POST
@study_view(EDIT)
def study_close(request, study):
    return status_change(request, study, study_status.close, "Not closed",
                         "Closed: no new tasks are handed out. Results stay available.")


def _import_page(request, study, form, plan=None, token=None, status=200):
    refused = plan is not None and not plan.ok
    problems_token = problems.stage_problems(request.session, study, plan.filename, plan.problems) if refused else ""
    return render(request, "studies/import.html", {
        "problems_shown": plan.problems[:problems.SHOWN] if refused else [],
        "problem_kinds": problems.kinds(plan.problems) if refused else [],
        "problems_url": reverse("studies:import_problems", args=[study.slug, problems_token]) if refused else "",
        "preview_rows": PREVIEW_ROWS, "preview_slice": f":{PREVIEW_ROWS}",
        "items_shown": list(plan.items.values())[:PREVIEW_ROWS] if plan is not None else [],
        "item_motions_shown": list(plan.item_motions.items())[:PREVIEW_ROWS] if plan is not None else [],
        "study": study, "form": form, "plan": plan, "token": token,
        "digest": plan.digest() if plan is not None and plan.ok else "",
        "columns": ",".join(TABLE_COLUMNS[study.kind]),
        "caption": study.kind == Study.Kind.CAPTION_RANKING,
        "max_mib": f"{settings.MAX_UPLOAD_BYTES / 2**20:.0f}",
    }, status=status)


def _importable(request, study) -> bool:
    if study.is_editable:
        return True
    messages.error(request, f"The study is {study.get_status_display().lower()}: items and candidates can only "
                            "be imported while it is a draft or ready.")
    return False


@study_view(EDIT)
def study_import(request, study):
    """Upload → parse → preview. Nothing is stored here except the parked upload for the confirm step."""
    slug = study.slug
    if not _importable(request, study):
        return redirect("studies:detail", slug=slug)
    if request.method != "POST":
        return _import_page(request, study, ImportForm())
    form = ImportForm(request.POST, request.FILES)
    if not form.is_valid():
        return _import_page(request, study, form, status=400)
    upload = form.cleaned_data["file"]
    data = upload.read()
    plan = build_plan(study, upload.name, data)
    token = staging.stage_upload(request.session, study, upload.name, data) if plan.ok else None
    return _import_page(request, study, ImportForm(), plan=plan, token=token, status=200 if plan.ok else 400)


@study_view(EDIT)
def study_import_problems(request, study, token):
    """Every problem of a refused import preview, as CSV (the page lists the first ones)."""
    found = problems.load_problems(request.session, study, token)
    if found is None:
        return HttpResponse("This list of problems has expired or belongs to another session: upload the file "
                            "again to see its problems.\n", status=410, content_type="text/plain; charset=utf-8")
    name, body = found
    resp = HttpResponse(body, content_type="text/csv; charset=utf-8")
    resp["Content-Disposition"] = f'attachment; filename="{name}"'
    return resp


@require_POST
@study_view(EDIT)
def study_import_confirm(request, study):
    slug = study.slug
    token = request.POST.get("token", "")
    if request.POST.get("cancel"):
        staging.discard_staged(request.session, token)
        messages.info(request, "Import cancelled: nothing was stored.")
        return redirect("studies:import", slug=slug)
    if not _importable(request, study):
        return redirect("studies:detail", slug=slug)
    staged = staging.load_staged(request.session, study, token)
    if staged is None:
        messages.error(request, "This preview has expired or was already imported. Upload the file again.")
        return redirect("studies:import", slug=slug)
    name, data = staged
    plan = build_plan(study, name, data)
    if not plan.ok or plan.digest() != request.POST.get("digest"):
        staging.discard_staged(request.session, token)
        new_token = staging.stage_upload(request.session, study, name, data) if plan.ok else None
        messages.error(request, "The study changed since the preview, so nothing was imported. "
                                "Check the updated preview below.")
        return _import_page(request, study, ImportForm(), plan=plan, token=new_token, status=409)
    try:
        counts = applying.apply_plan(plan)
    except applying.StaleImport as exc:
        staging.discard_staged(request.session, token)
        messages.error(request, f"Nothing was imported: {exc}.")
        return redirect("studies:import", slug=slug)
    staging.discard_staged(request.session, token)
    previews.queue_study_previews(study)
    merged = (f" {counts['merged']} identical candidate(s) merged: each is shown once and credited to every system "
              "that produced it (listed on the study page)." if counts.get("merged") else "")
    messages.success(request, f"Imported {name}: {counts['items']} item(s), {counts['candidates']} candidate(s), "
                              f"{counts['clips']} motion clip(s), {counts['systems']} new system(s).{merged}")
    return redirect("studies:detail", slug=slug)
