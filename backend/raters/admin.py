"""Admin for raters and their work. Reviewing (approve / reject with a reason / return) lives on the
researcher pages at /studies/<slug>/work/, which apply the re-queue rules; the admin links there."""
from django.contrib import admin, messages
from django.urls import reverse
from django.utils.html import format_html

from backend.raters.launch import publish
from backend.raters.models import Assignment, Qualification, Rater, Task
from backend.raters.qualification import approval_record
from backend.raters.review import review_assignment
from backend.studies.access import VIEW, StudyScopedAdmin, studies_for
from backend.studies.admin import StudyAdmin
from backend.studies.models import Study


class QualificationInline(admin.TabularInline):
    model = Qualification
    extra = 0
    fields = ("study", "passed", "via", "score", "created_at")
    readonly_fields = ("created_at",)

    def get_queryset(self, request):
        qs = super().get_queryset(request)
        return qs if request.user.is_superuser else qs.filter(study__in=studies_for(request.user, VIEW))


@admin.register(Rater)
class RaterAdmin(StudyScopedAdmin, admin.ModelAdmin):
    # A rater may work for several labs: researchers see those who worked on their studies, and only a
    # superuser changes the shared record.
    study_paths = ("assignments__study", "qualifications__study")

    list_display = ("external_id", "provider", "created_at", "approval_record")
    list_filter = ("provider",)
    search_fields = ("external_id",)
    readonly_fields = ("created_at", "approval_record")
    inlines = (QualificationInline,)

    def has_change_permission(self, request, obj=None):
        return request.user.is_superuser and super().has_change_permission(request, obj)

    def has_delete_permission(self, request, obj=None):
        return request.user.is_superuser and super().has_delete_permission(request, obj)

    @admin.display(description="approval record")
    def approval_record(self, rater):
        r = approval_record(rater)
        return f"{r.approved} approved, {r.rejected} rejected ({r.rate:.0%})" if r.approved + r.rejected else "no reviewed work"


class TaskInline(admin.TabularInline):
    model = Task
    extra = 0
    can_delete = False
    fields = ("position", "purpose", "item", "shift", "ranking", "status", "status_reason", "review", "first_served_at", "submitted_at")
    readonly_fields = fields
    show_change_link = True

    def has_add_permission(self, request, obj=None):
        return False


@admin.register(Assignment)
class AssignmentAdmin(StudyScopedAdmin, admin.ModelAdmin):
    list_display = ("id", "study", "rater", "status", "review", "started_at", "completed_at", "completion_code", "review_link")
    list_filter = ("status", "review", "study")
    search_fields = ("rater__external_id", "completion_code", "study__slug")
    readonly_fields = ("started_at", "consented_at", "completed_at", "external", "review_link")
    list_select_related = ("study", "rater")
    inlines = (TaskInline,)
    actions = ("approve",)

    @admin.display(description="review")
    def review_link(self, a):
        return format_html('<a href="{}">review page</a>', reverse("review:assignment", args=[a.study.slug, a.pk]))

    @admin.action(description="Approve selected assignments (reject or return on the review page, with a reason)")
    def approve(self, request, queryset):
        n = sum(review_assignment(a, "approve") for a in queryset)
        self.message_user(request, f"Approved {queryset.count()} assignments ({n} tasks).", messages.SUCCESS)


@admin.register(Task)
class TaskAdmin(StudyScopedAdmin, admin.ModelAdmin):
    study_paths = ("assignment__study",)

    list_display = ("id", "assignment", "purpose", "item", "shift", "status", "review", "seconds", "submitted_at")
    list_filter = ("status", "purpose", "review", "assignment__study")
    search_fields = ("item__external_id", "assignment__rater__external_id")
    readonly_fields = ("first_served_at", "submitted_at", "shown_order", "ranked_candidates", "events")
    list_select_related = ("assignment__rater", "assignment__study", "item")
    raw_id_fields = ("assignment", "item")

    @admin.display(description="seconds")
    def seconds(self, t):
        s = t.seconds_taken
        return f"{s:.0f}" if s is not None else ""


@admin.register(Qualification)
class QualificationAdmin(StudyScopedAdmin, admin.ModelAdmin):
    list_display = ("rater", "study", "passed", "via", "score", "created_at")
    list_filter = ("passed", "via", "study")
    search_fields = ("rater__external_id",)


# Publishing runs the raters' launch checks, so the Publish action is added here, on top of the study
# app's own admin (which must not depend on the raters).
admin.site.unregister(Study)


@admin.register(Study)
class PublishableStudyAdmin(StudyAdmin):
    actions = ["publish_studies", *StudyAdmin.actions]

    @admin.action(description="Publish (checks items and candidates, builds attention checks)")
    def publish_studies(self, request, queryset):
        self._change_status(request, queryset, publish, "not published", "live")
