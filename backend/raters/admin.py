"""Admin for raters and their work. Reviewing (approve / reject with a reason / return) lives on the
researcher pages at /studies/<slug>/work/, which apply the re-queue rules; the admin links there."""
from django.contrib import admin, messages
from django.urls import reverse
from django.utils.html import format_html

from backend.raters import engine
from backend.raters.models import Assignment, Qualification, Rater, Task


class QualificationInline(admin.TabularInline):
    model = Qualification
    extra = 0
    fields = ("study", "passed", "via", "score", "created_at")
    readonly_fields = ("created_at",)


@admin.register(Rater)
class RaterAdmin(admin.ModelAdmin):
    list_display = ("external_id", "provider", "created_at", "approval_record")
    list_filter = ("provider",)
    search_fields = ("external_id",)
    readonly_fields = ("created_at", "approval_record")
    inlines = (QualificationInline,)

    @admin.display(description="approval record")
    def approval_record(self, rater):
        r = engine.approval_record(rater)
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
class AssignmentAdmin(admin.ModelAdmin):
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
        n = sum(engine.review_assignment(a, "approve") for a in queryset)
        self.message_user(request, f"Approved {queryset.count()} assignments ({n} tasks).", messages.SUCCESS)


@admin.register(Task)
class TaskAdmin(admin.ModelAdmin):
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
class QualificationAdmin(admin.ModelAdmin):
    list_display = ("rater", "study", "passed", "via", "score", "created_at")
    list_filter = ("passed", "via", "study")
    search_fields = ("rater__external_id",)
