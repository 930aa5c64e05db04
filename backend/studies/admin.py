"""Django admin for the study domain: what a researcher needs when the pages don't go far enough."""
from django.contrib import admin, messages
from django.db import models
from django.db.models import Count
from django.urls import reverse
from django.utils.html import format_html

from backend.studies import status as study_status
from backend.studies.access import OWN, StudyScopedAdmin, can
from backend.studies.access import VIEW as VIEW_LEVEL
from backend.studies.models import Candidate, Item, MotionClip, Study, StudyShare, System, regular_items_q


@admin.register(System)
class SystemAdmin(StudyScopedAdmin, admin.ModelAdmin):
    # Systems are shared by name across studies: a researcher sees those of the studies they may view
    # and the built-in ones; changing one needs edit rights on every study that uses it.
    study_paths = ("candidates__item__study",)

    list_display = ["name", "kind", "generator", "checkpoint", "n_candidates", "created_at"]
    list_filter = ["kind", "generator"]
    search_fields = ["name", "checkpoint", "description"]
    readonly_fields = ["created_at"]

    def _scope(self, request, qs, level):
        scoped = super()._scope(request, qs, level)
        if level == VIEW_LEVEL and not request.user.is_superuser:
            return scoped | qs.filter(kind__in=[System.Kind.BUILTIN, System.Kind.GROUND_TRUTH, System.Kind.ATTENTION])
        return scoped

    def get_queryset(self, request):
        return super().get_queryset(request).annotate(_n=Count("candidates"))

    @admin.display(description="candidates", ordering="_n")
    def n_candidates(self, obj):
        return obj._n


@admin.register(MotionClip)
class MotionClipAdmin(StudyScopedAdmin, admin.ModelAdmin):
    study_paths = ("items__study", "candidates__item__study")

    list_display = ["uid", "source", "skeleton", "n_frames", "n_joints", "fps", "duration", "created_at"]
    list_filter = ["skeleton", "n_joints"]
    search_fields = ["uid", "source", "sha256"]
    readonly_fields = ["uid", "joints", "features", "skeleton", "fps", "n_frames", "n_joints", "sha256", "duration",
                       "created_at"]
    fields = ["uid", "source", *readonly_fields[1:]]

    @admin.display(description="duration (s)")
    def duration(self, obj):
        return f"{obj.duration_s:.2f}"

    def has_add_permission(self, request):
        return False  # clips come from validated imports only


class CandidateInline(admin.TabularInline):
    model = Candidate
    extra = 0
    fields = ["system", "text", "motion"]
    raw_id_fields = ["motion"]
    autocomplete_fields = ["system"]


@admin.register(Item)
class ItemAdmin(StudyScopedAdmin, admin.ModelAdmin):
    list_display = ["external_id", "study", "summary", "n_candidates", "is_gold", "check_kind"]
    list_filter = ["study", "is_gold", "check_kind"]
    list_editable = ["is_gold"]
    search_fields = ["external_id", "text", "study__slug", "study__title"]
    raw_id_fields = ["motion", "check_source"]
    readonly_fields = ["created_at"]
    inlines = [CandidateInline]
    actions = ["mark_gold", "unmark_gold"]
    list_select_related = ["study", "motion"]

    def get_queryset(self, request):
        return super().get_queryset(request).annotate(_n=Count("candidates"))

    @admin.display(description="candidates", ordering="_n")
    def n_candidates(self, obj):
        return f"{obj._n} / {obj.study.candidates_per_item}"

    @admin.display(description="motion / description")
    def summary(self, obj):
        if obj.motion:
            return f"{obj.motion.n_frames} frames ({obj.motion.source})"
        return obj.text[:80]

    @admin.action(description="Mark as gold (used for the qualification quiz)")
    def mark_gold(self, request, queryset):
        n = queryset.update(is_gold=True)
        self.message_user(request, f"{n} item(s) marked gold.")

    @admin.action(description="Unmark gold")
    def unmark_gold(self, request, queryset):
        n = queryset.update(is_gold=False)
        self.message_user(request, f"{n} item(s) no longer gold.")


@admin.register(Candidate)
class CandidateAdmin(StudyScopedAdmin, admin.ModelAdmin):
    study_paths = ("item__study",)

    list_display = ["item", "system", "short_text", "motion"]
    list_filter = ["system", "item__study"]
    search_fields = ["text", "item__external_id", "system__name"]
    raw_id_fields = ["item", "motion"]
    readonly_fields = ["merged_into"]  # set by backend/studies/duplicates.py, and by the study's setting
    list_select_related = ["item__study", "system", "motion"]

    @admin.display(description="caption")
    def short_text(self, obj):
        return obj.text[:80]


class StudyShareInline(admin.TabularInline):
    """Who else may open the study; only its owner (or a superuser) changes this."""
    model = StudyShare
    extra = 0
    fields = ["user", "role", "created_at"]
    readonly_fields = ["created_at"]
    raw_id_fields = ["user"]

    def _owner(self, request, obj):
        return obj is None or can(request.user, obj, OWN)

    def has_add_permission(self, request, obj=None):
        return self._owner(request, obj)

    def has_change_permission(self, request, obj=None):
        return self._owner(request, obj)

    def has_delete_permission(self, request, obj=None):
        return self._owner(request, obj)

    def has_view_permission(self, request, obj=None):
        return True  # the parent Study is already scoped to studies the user may view


@admin.register(Study)
class StudyAdmin(StudyScopedAdmin, admin.ModelAdmin):
    study_paths = ("pk",)
    delete_level = OWN
    inlines = [StudyShareInline]
    formfield_overrides = {models.URLField: {"assume_scheme": "https"}}
    list_display = ["title", "slug", "kind", "status", "n_items", "provider", "owner", "created_at", "page"]
    list_filter = ["status", "kind", "provider", "requires_qualification"]
    search_fields = ["title", "slug", "instructions"]
    readonly_fields = ["status", "n_items", "n_gold", "n_checks", "created_at", "published_at", "closed_at", "page"]
    prepopulated_fields = {"slug": ["title"]}
    date_hierarchy = "created_at"
    actions = ["close_studies"]  # backend/raters/admin.py adds Publish, which needs the launch checks
    fieldsets = [
        (None, {"fields": ["title", "slug", "kind", "owner", "status", "page", "instructions", "consent_text"]}),
        ("Design", {"fields": ["candidates_per_item", "ratings_per_item", "items_per_assignment", "min_seconds",
                               "show_submit_countdown", "require_full_playback", "assignment_timeout_minutes", "seed"]}),
        ("Qualification", {"fields": ["requires_qualification", "quiz_size", "quiz_pass_fraction",
                                      "qualify_min_approval_rate", "qualify_min_approved_tasks"]}),
        ("Attention checks", {"fields": ["attention_check_rate", "max_failed_checks"]}),
        ("Recruitment", {"fields": ["provider", "invite_token", "completion_code", "code_failed_attention",
                                    "code_no_consent", "completion_redirect"]}),
        ("Counts and dates", {"fields": ["n_items", "n_gold", "n_checks", "created_at", "published_at", "closed_at"]}),
    ]

    def get_queryset(self, request):
        return super().get_queryset(request).select_related("owner").annotate(
            _items=Count("items", filter=regular_items_q("items__")))

    def get_changeform_initial_data(self, request):
        return {"owner": request.user.pk}

    def get_readonly_fields(self, request, obj=None):
        # Ownership moves only by a superuser; a researcher's new study is theirs.
        fields = list(super().get_readonly_fields(request, obj))
        return fields if request.user.is_superuser else fields + ["owner"]

    def save_model(self, request, obj, form, change):
        if not change and not request.user.is_superuser:
            obj.owner = request.user
        super().save_model(request, obj, form, change)

    @admin.display(description="items", ordering="_items")
    def n_items(self, obj):
        return obj._items if hasattr(obj, "_items") else obj.items.regular().count()

    @admin.display(description="gold items")
    def n_gold(self, obj):
        return obj.items.filter(is_gold=True).count()

    @admin.display(description="attention checks built")
    def n_checks(self, obj):
        return obj.items.checks().count()

    @admin.display(description="researcher page")
    def page(self, obj):
        if not obj.pk:
            return "—"
        return format_html('<a href="{}">open</a>', reverse("studies:detail", args=[obj.slug]))

    def _change_status(self, request, queryset, change, refused: str, done: str):
        """Publish or close each selected study; `change(study)` returns the problems that refused it."""
        for study in queryset:
            problems = change(study)
            if problems:
                self.message_user(request, f"{study}: {refused}: {'; '.join(problems)}", messages.ERROR)
            else:
                self.message_user(request, f"{study}: {done}.", messages.SUCCESS)

    @admin.action(description="Close (no new tasks)")
    def close_studies(self, request, queryset):
        self._change_status(request, queryset, study_status.close, "not closed", "closed")
