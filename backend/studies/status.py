"""The study's status: the one module that changes it (docs/design.md, "Domain model").

    draft ⇄ ready          refresh_readiness: ready exactly when nothing stops publishing (after an import, a
                           merge, a settings or gold change, the end of generation)
    draft, ready → generating → draft or ready     start_generating / finish_generating (readiness decides which)
    ready → live           go_live (backend.raters.launch.publish, once the raters' launch checks pass)
    live → closed          close; closed is final

Items, candidates and settings change only while the study is editable (draft or ready: ``Study.is_editable``);
candidates are generated only while it is editable or already generating. Every other move is refused
(``StatusRefused``), so no caller writes ``study.status`` itself.
"""
from __future__ import annotations

from django.db import transaction
from django.utils import timezone

from backend.studies.models import Study
from backend.studies.publishing import readiness_problems

Status = Study.Status

MOVES: dict[str, frozenset[str]] = {
    Status.DRAFT: frozenset({Status.READY, Status.GENERATING}),
    Status.READY: frozenset({Status.DRAFT, Status.GENERATING, Status.LIVE}),
    Status.GENERATING: frozenset({Status.DRAFT, Status.READY}),
    Status.LIVE: frozenset({Status.CLOSED}),
    Status.CLOSED: frozenset(),
}
EDITABLE = Study.EDITABLE_STATUSES
GENERATION_OPEN = (*EDITABLE, Status.GENERATING)


class StatusRefused(ValueError):
    """A move the table does not allow; the message says which and from where."""


def can_move(current: str, to: str) -> bool:
    return to in MOVES.get(current, ())


def move(study: Study, to: str) -> Study:
    """Move the study to ``to`` and save it (with published_at / closed_at for live / closed); raise
    StatusRefused, changing nothing, when the table does not allow it."""
    if not can_move(study.status, to):
        raise StatusRefused(f"a {Status(study.status).label.lower()} study cannot become {Status(to).label.lower()}")
    study.status = to
    fields = ["status"]
    if to == Status.LIVE:
        study.published_at = timezone.now()
        fields.append("published_at")
    elif to == Status.CLOSED:
        study.closed_at = timezone.now()
        fields.append("closed_at")
    study.save(update_fields=fields)
    return study


def _ready_or_draft(study: Study) -> str:
    return Status.DRAFT if readiness_problems(study) else Status.READY


def refresh_readiness(study: Study) -> str:
    """Draft ⇄ ready as what stops publishing has changed; any other status is left alone. Returns the status."""
    with transaction.atomic():
        locked = Study.objects.select_for_update().get(pk=study.pk)
        if locked.is_editable:
            wanted = _ready_or_draft(locked)
            if wanted != locked.status:
                move(locked, wanted)
    study.status = locked.status
    return study.status


def start_generating(study_id: int) -> bool:
    """Draft or ready → generating (a generation job was queued); True when it moved. A study already generating
    stays so; a live or closed one is not touched (the caller refuses generation before this)."""
    return bool(Study.objects.filter(pk=study_id, status__in=EDITABLE).update(status=Status.GENERATING))


def finish_generating(study: Study) -> str:
    """Generating → ready when nothing stops publishing, else draft (call it, with the study locked, once none of
    its generation jobs runs any more). Other statuses are left alone. Returns the status."""
    if study.status == Status.GENERATING:
        move(study, _ready_or_draft(study))
    return study.status


def go_live(study: Study) -> Study:
    """Ready → live, for publish (which ran every check, in the same transaction); a draft whose readiness is
    stale becomes ready first. Raises StatusRefused when it still is not ready."""
    if study.status == Status.DRAFT and not readiness_problems(study):
        move(study, Status.READY)
    return move(study, Status.LIVE)


def close(study: Study) -> list[str]:
    """Live → closed: raters get no new tasks. Returns problems (empty: closed)."""
    with transaction.atomic():
        locked = Study.objects.select_for_update().get(pk=study.pk)
        if locked.status != Status.LIVE:
            return [f"only a live study can be closed; this one is {locked.get_status_display().lower()}"]
        move(locked, Status.CLOSED)
    study.status, study.closed_at = locked.status, locked.closed_at
    return []
