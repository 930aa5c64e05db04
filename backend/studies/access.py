"""Who may see or change a study — the one place that decides it (docs/security.md, "Access model").

A study belongs to its owner. The owner shares it with named researchers as viewer or editor
(StudyShare rows). Superusers see and change everything. Researchers are active staff accounts.

    view  — the study page, progress, review lists, results, figures, exports, JSON endpoints
    edit  — also edit, import, gold items, publish, close, review decisions, metrics, generation
    own   — also share the study with others (the owner and superusers only)

Every researcher view is wrapped in `study_view(level)` (or `researcher_required` for pages that are not
about one study, `object_view` for those that reach a study through a job or a clip and call `check`); querysets go through `studies_for(user, level)`; management commands take `--as USER`
through `command_study`. A study the user may not see answers 404 — its existence is not revealed — and a
visible study the user may not change answers 403.

Clip URLs are wrapped in `clip_view`, which asks `clip_audience`: a clip shown only by unpublished studies is
served to those who may view one of them and to raters holding a task that shows it, to nobody else (404).
"""
from __future__ import annotations

from functools import wraps

from django.contrib.auth.views import redirect_to_login
from django.core.exceptions import PermissionDenied
from django.core.management.base import CommandError
from django.db.models import Q, QuerySet
from django.http import Http404, JsonResponse

from backend.studies.models import Candidate, Item, MotionClip, Study, StudyShare

VIEW, EDIT, OWN = "view", "edit", "own"
_RANK = {VIEW: 1, EDIT: 2, OWN: 3}
_SHARE_LEVEL = {StudyShare.Role.VIEWER: VIEW, StudyShare.Role.EDITOR: EDIT}


def is_researcher(user) -> bool:
    return bool(user and user.is_authenticated and user.is_active and user.is_staff)


def studies_for(user, level: str = VIEW) -> QuerySet[Study]:
    """The studies `user` may act on at `level` (none for non-researchers)."""
    if level not in _RANK:
        raise ValueError(f"unknown access level {level!r}")
    qs = Study.objects.all()
    if not is_researcher(user):
        return qs.none()
    if user.is_superuser:
        return qs
    if level == OWN:
        return qs.filter(owner=user)
    roles = [r for r, lv in _SHARE_LEVEL.items() if _RANK[lv] >= _RANK[level]]
    shared = StudyShare.objects.filter(user=user, role__in=roles).values("study_id")
    return qs.filter(Q(owner=user) | Q(pk__in=shared))


def level_of(user, study: Study) -> str | None:
    """The highest level `user` holds on `study`, or None."""
    if not is_researcher(user):
        return None
    if user.is_superuser or study.owner_id == user.pk:
        return OWN
    role = StudyShare.objects.filter(study=study, user=user).values_list("role", flat=True).first()
    return _SHARE_LEVEL.get(role)


def can(user, study: Study, level: str = VIEW) -> bool:
    held = level_of(user, study)
    return held is not None and _RANK[held] >= _RANK[level]


def check(user, study: Study | None, level: str = VIEW) -> None:
    """Raise Http404 when `user` may not see `study` (or there is none), PermissionDenied when they may see
    but not act at `level`. For views that reach a study through another object (a job, a clip)."""
    held = level_of(user, study) if study is not None else None
    if held is None:
        raise Http404("No such study.")
    if _RANK[held] < _RANK[level]:
        raise PermissionDenied(_REFUSED[level])


_REFUSED = {
    EDIT: "You can see this study but not change it: its owner shared it with you as a viewer.",
    OWN: "Only the study's owner can change who it is shared with.",
}


def _refuse(request, json: bool, status: int, message: str):
    if json:
        return JsonResponse({"error": message}, status=status)
    if status == 401:
        return redirect_to_login(request.get_full_path())
    if status == 404:
        raise Http404(message)
    raise PermissionDenied(message)


def _gate(request, json: bool):
    """None when the request comes from a researcher, else the refusal to answer with."""
    user = request.user
    if not user.is_authenticated:
        return _refuse(request, json, 401, "login required")
    if not is_researcher(user):
        return _refuse(request, json, 403, "researchers only")
    return None


def researcher_required(view=None, *, json=False):
    """Logged-in active staff only: anonymous visitors go to the login page (JSON: 401), others get 403.
    For researcher pages that are not about one study (the list, New study)."""
    def decorator(fn):
        @wraps(fn)
        def wrapper(request, *args, **kwargs):
            return _gate(request, json) or fn(request, *args, **kwargs)
        wrapper.access_level = "researcher"
        return wrapper
    return decorator(view) if view else decorator


def study_view(level: str = VIEW, *, json: bool = False):
    """A researcher view of the study named by the URL's `slug`: the view is called as
    view(request, study, **other_kwargs) once the user holds `level` on it."""
    if level not in _RANK:
        raise ValueError(f"unknown access level {level!r}")

    def decorator(fn):
        @wraps(fn)
        def wrapper(request, *args, slug, **kwargs):
            study = Study.objects.select_related("owner").filter(slug=slug).first()
            return refusal(request, study, level, json=json) or fn(request, study, *args, **kwargs)
        wrapper.access_level = level
        return wrapper
    return decorator


def refusal(request, study: Study | None, level: str = VIEW, *, json: bool = False):
    """None when the request's user holds `level` on `study` (then `request.study_access` is what they hold),
    else what `study_view` answers: the log-in page (JSON: 401), 403 for non-researchers, 404 for a study they
    may not see, 403 for one they may see but not act on. For views whose URL is not only a researcher's (the
    rater start page with ?preview=1)."""
    refused = _gate(request, json)
    if refused:
        return refused
    held = level_of(request.user, study) if study is not None else None
    if held is None:
        return _refuse(request, json, 404, "No such study.")
    if _RANK[held] < _RANK[level]:
        return _refuse(request, json, 403, _REFUSED[level])
    request.study_access = held
    return None


def _showing(clip) -> Q:
    """The studies whose items or candidates show `clip` (two subqueries, no join fan-out)."""
    return (Q(pk__in=Item.objects.filter(motion=clip).values("study_id"))
            | Q(pk__in=Candidate.objects.filter(motion=clip).values("item__study_id")))


def clip_allowed(user, clip, level: str = VIEW) -> bool:
    """Whether `user` holds `level` on one of the studies that show `clip` (a motion clip belongs to them)."""
    if is_researcher(user) and user.is_superuser:
        return True
    return studies_for(user, level).filter(_showing(clip)).exists()


# --- clips --------------------------------------------------------------------------------------------

PUBLISHED = (Study.Status.LIVE, Study.Status.CLOSED)
PUBLIC, PRIVATE = "public", "private"

# The raters app answers "does this session's rater hold a task that shows the clip?": this app may not import
# it (the import contracts in pyproject.toml), so it registers the answer here (backend/raters/apps.py).
_rater_holds_clip = None


def register_rater_check(fn):
    """fn(request, clip, studies) -> bool, where `studies` are the unpublished studies that show the clip."""
    global _rater_holds_clip
    _rater_holds_clip = fn
    return fn


def _demo_clip(clip) -> bool:
    """The visitor demo's own clips (generated, gallery, uploaded), named by the demo's reverse relations."""
    return MotionClip.objects.filter(pk=clip.pk).filter(
        Q(demo_motion__isnull=False) | Q(demo_gallery__isnull=False) | Q(demo_upload__isnull=False)).exists()


def clip_audience(request, clip) -> str | None:
    """Who may fetch `clip`: PUBLIC (anyone, cacheable by anyone), PRIVATE (this caller only), or None (answer
    404). Public: a clip a live or closed study shows (its raters' players fetch it without an account), the
    visitor demo's own clips, and clips no study shows. A clip shown only by unpublished studies (draft,
    generating, ready) is research data: PRIVATE to those who may view one of those studies and to the rater of
    this session when they hold a task that shows it. One to four small queries; the public cases never read
    the session, so their answers do not vary by cookie."""
    studies = list(Study.objects.filter(_showing(clip)).only("pk", "slug", "status", "provider"))
    if not studies or any(s.status in PUBLISHED for s in studies) or _demo_clip(clip):
        return PUBLIC
    user = request.user
    if is_researcher(user) and (user.is_superuser
                                or studies_for(user, VIEW).filter(pk__in=[s.pk for s in studies]).exists()):
        return PRIVATE
    if _rater_holds_clip is not None and _rater_holds_clip(request, clip, studies):
        return PRIVATE
    return None


def can_see_clip(request, clip) -> bool:
    return clip_audience(request, clip) is not None


def clip_view(fn):
    """A view of the clip named by the URL's `uid`, called as view(request, clip, **other_kwargs) when
    `clip_audience` lets the caller see it (404 otherwise, as for an unknown uid). `request.clip_audience` tells
    the view whether its answer may be cached publicly."""
    @wraps(fn)
    def wrapper(request, *args, uid, **kwargs):
        clip = MotionClip.objects.filter(uid=uid).first()
        audience = clip_audience(request, clip) if clip is not None else None
        if audience is None:
            raise Http404("No such clip.")
        request.clip_audience = audience
        return fn(request, clip, *args, **kwargs)
    wrapper.access_level = "clip"
    return wrapper


def object_view(view=None, *, researcher=False, json=False):
    """A view that reaches its study through another object (a generation job, a clip) and decides with
    `can`/`check` on that study itself. With researcher=True only researchers get that far. The mark lets the
    security tests find these views and try them with another researcher's objects."""
    def decorator(fn):
        inner = researcher_required(fn, json=json) if researcher else fn
        inner.access_level = "object"
        return inner
    return decorator(view) if view else decorator


# --- management commands -------------------------------------------------------------------------------

def add_as_argument(parser) -> None:
    parser.add_argument("--as", dest="as_user", metavar="USERNAME",
                        help="act as this researcher: studies they may not access are refused "
                             "(without it the command runs with the operator's full rights)")


def command_user(username: str | None):
    """The researcher named by --as (None: the operator), or a CommandError."""
    if not username:
        return None
    from django.contrib.auth import get_user_model

    user = get_user_model().objects.filter(username=username).first()
    if user is None or not is_researcher(user):
        raise CommandError(f"--as {username}: no active researcher (staff) account with that name")
    return user


def command_study(slug: str, username: str | None, level: str = VIEW) -> Study:
    """The study a command works on, refused (as if absent) when --as names someone who may not act on it."""
    user = command_user(username)
    study = Study.objects.filter(slug=slug).first()
    if study is None or (user is not None and not can(user, study, VIEW)):
        raise CommandError(f"no study with slug {slug!r}" + (f" that {username} may access" if user else ""))
    if user is not None and not can(user, study, level):
        raise CommandError(f"{username} may view {slug!r} but not change it (shared as viewer)")
    return study


# --- the admin ----------------------------------------------------------------------------------------

class StudyScopedAdmin:
    """ModelAdmin mixin: lists show only rows of studies the user may view; a row can be changed or deleted
    only when every study it belongs to is editable by the user (owner-only for deleting a study); actions
    run on the editable rows only; study choices in forms are the editable studies.
    `study_paths` are the lookups from the model to its study ("pk" for Study itself)."""

    study_paths: tuple[str, ...] = ("study",)
    delete_level = EDIT

    def _scope(self, request, qs, level):
        if request.user.is_superuser:
            return qs
        allowed = studies_for(request.user, level).values("pk")
        q = Q()
        for path in self.study_paths:
            q |= Q(**{f"{path}__in": allowed})
        return qs.filter(pk__in=self.model._default_manager.filter(q).values("pk"))

    def _may(self, request, obj, level) -> bool:
        if obj is None or request.user.is_superuser:
            return True
        if level == VIEW:
            return self.get_queryset(request).filter(pk=obj.pk).exists()
        mine = self.model._default_manager.filter(pk=obj.pk)
        q = Q()
        for path in self.study_paths:
            q |= Q(pk__in=mine.values(path))
        studies = Study.objects.filter(q)
        return studies.exists() and not studies.exclude(pk__in=studies_for(request.user, level).values("pk")).exists()

    def get_queryset(self, request):
        return self._scope(request, super().get_queryset(request), VIEW)

    def has_view_permission(self, request, obj=None):
        return super().has_view_permission(request, obj) and self._may(request, obj, VIEW)

    def has_change_permission(self, request, obj=None):
        return super().has_change_permission(request, obj) and self._may(request, obj, EDIT)

    def has_delete_permission(self, request, obj=None):
        return super().has_delete_permission(request, obj) and self._may(request, obj, self.delete_level)

    def response_action(self, request, queryset):
        return super().response_action(request, self._scope(request, queryset, EDIT))

    def formfield_for_foreignkey(self, db_field, request, **kwargs):
        if db_field.related_model is Study and not request.user.is_superuser:
            kwargs["queryset"] = studies_for(request.user, EDIT)
        return super().formfield_for_foreignkey(db_field, request, **kwargs)

    def get_list_filter(self, request):
        from django.contrib.admin import RelatedOnlyFieldListFilter

        # A plain related filter would list every study's title; only those in this user's rows are shown.
        return [(f, RelatedOnlyFieldListFilter) if isinstance(f, str) and f.split("__")[-1] == "study" else f
                for f in super().get_list_filter(request)]
