"""Writing a parsed MTurk batch into a study (see backend/results/mturk.py for the expected columns).

The study's own rules apply to legacy work as to new work: a row whose WorkTimeInSeconds is below the study's
`min_seconds` is stored as rejected-too-fast (counted and listed) unless `keep_mturk_status` keeps MTurk's
verdict; a row whose item text or candidate caption differs from what is stored for that item is refused
(the rater ranked other text than the study holds); systems named like ground truth become ground truth."""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import timedelta

from django.db import transaction
from django.utils import timezone

from backend.raters.models import Assignment, Rater, Task
from backend.studies.models import Candidate, Item, Study, System

from .mturk import ParseResult


class ImportRefused(Exception):
    def __init__(self, errors):
        super().__init__("\n".join(errors))
        self.errors = errors


GROUND_TRUTH_NAMES = {"ground_truth", "groundtruth", "gt", "ground truth", "ground-truth", "human", "reference"}


def system_kind(name: str) -> str:
    return System.Kind.GROUND_TRUTH if name.strip().lower() in GROUND_TRUTH_NAMES else System.Kind.IMPORTED


@dataclass
class ImportReport:
    tasks_created: int = 0
    already_imported: int = 0
    accepted: int = 0
    rejected: int = 0
    too_fast: list = field(default_factory=list)  # "row N (AssignmentId …): 12 s on MTurk, the study needs 20 s"
    partial: int = 0
    items_created: int = 0
    systems_created: int = 0
    candidates_created: int = 0
    raters_created: int = 0
    skipped_rows: list = field(default_factory=list)


def _differs(stored: str, given: str) -> bool:
    return bool(given) and bool(stored) and " ".join(stored.split()) != " ".join(given.split())


def _short(text: str, limit: int = 60) -> str:
    return repr(text if len(text) <= limit else text[:limit] + "…")


def import_batch(study: Study, parsed: ParseResult, source: str = "", create_missing: bool = True,
                 skip_bad_rows: bool = False, keep_mturk_status: bool = False) -> ImportReport:
    """All or nothing unless skip_bad_rows: any row error refuses the whole file and writes nothing.
    Re-importing the same file is a no-op (rows already imported are recognised by AssignmentId)."""
    if parsed.file_errors:
        raise ImportRefused(parsed.file_errors)
    if parsed.errors and not skip_bad_rows:
        raise ImportRefused(parsed.errors)
    report = ImportReport(skipped_rows=list(parsed.errors))
    with transaction.atomic():
        writer = _BatchWriter(study, parsed, source, create_missing, keep_mturk_status, report)
        for row in parsed.rows:
            writer.write(row)
        if writer.problems and not skip_bad_rows:
            transaction.set_rollback(True)
            raise ImportRefused(writer.problems)
        report.skipped_rows += writer.problems
    return report


class _BatchWriter:
    """Writes one row at a time into the study, with the study's items, systems and candidates looked up once.
    A row it cannot write adds its reason to ``problems`` and writes nothing more for that row."""

    def __init__(self, study, parsed, source, create_missing, keep_mturk_status, report):
        self.study, self.parsed, self.source, self.report = study, parsed, source, report
        self.create_missing, self.keep_mturk_status = create_missing, keep_mturk_status
        self.problems: list[str] = []
        self.items = {it.external_id: it for it in Item.objects.filter(study=study)}
        self.systems = {s.name: s for s in System.objects.all()}
        self.cands = {(c.item_id, c.system_id): c for c in Candidate.objects.filter(item__study=study)}

    def write(self, row):
        where = f"row {row.line} (AssignmentId {row.assignment_id})"
        item = self._item(row, where)
        if item is None:
            return
        shown = self._shown(row, item, where)
        if shown is not None:
            self._task(row, item, shown, where)

    def _item(self, row, where) -> Item | None:
        """The row's item: found (its text filled in when it had none), created, or None with a problem."""
        item = self.items.get(row.item_id)
        if item is None:
            if not self.create_missing:
                self.problems.append(f"{where}: item {row.item_id!r} is not in study {self.study.slug}")
                return None
            item = Item.objects.create(study=self.study, external_id=row.item_id, text=row.item_text)
            self.items[row.item_id] = item
            self.report.items_created += 1
        elif _differs(item.text, row.item_text):
            self.problems.append(f"{where}: Input.text {_short(row.item_text)} differs from item {row.item_id!r}'s "
                                 f"stored text {_short(item.text)}; the rater saw other text than the study holds")
            return None
        elif row.item_text and not item.text:
            item.text = row.item_text
            item.save(update_fields=["text"])
        return item

    def _shown(self, row, item, where) -> list | None:
        """The ids of the candidates at each display position (found or created), or None with a problem."""
        shown = []
        for k, name in enumerate(row.systems):
            system = self.systems.get(name)
            if system is None:
                if not self.create_missing:
                    self.problems.append(f"{where}: system {name!r} does not exist")
                    return None
                system = System.objects.create(name=name, kind=system_kind(name),
                                               description=f"Imported from an MTurk batch ({self.source})")
                self.systems[name] = system
                self.report.systems_created += 1
            cand = self.cands.get((item.id, system.id))
            if cand is None:
                if not self.create_missing:
                    self.problems.append(f"{where}: item {row.item_id!r} has no candidate from {name!r}")
                    return None
                cand = Candidate.objects.create(item=item, system=system, text=row.candidates[k])
                self.cands[(item.id, system.id)] = cand
                self.report.candidates_created += 1
            elif _differs(cand.text, row.candidates[k]):
                self.problems.append(f"{where}: Input.candidate_{k + 1} {_short(row.candidates[k])} differs from the "
                                     f"stored caption of {name!r} for item {row.item_id!r} ({_short(cand.text)}); "
                                     "the ranking would be of captions the rater never saw")
                return None
            shown.append(cand.id)
        return shown

    def _task(self, row, item, shown, where):
        """The rater's task for the item (unless this row was imported before) and its assignment's record."""
        report = self.report
        rater, made = Rater.objects.get_or_create(provider=Study.Provider.MTURK_LEGACY, external_id=row.worker_id)
        report.raters_created += int(made)
        assignment, _ = Assignment.objects.get_or_create(
            study=self.study, rater=rater,
            defaults={"status": Assignment.Status.COMPLETED, "external": {"mturk": {"assignments": []}}})
        existing = Task.objects.filter(assignment=assignment, item=item).first()
        if existing is not None:
            if (existing.events or {}).get("mturk", {}).get("assignment_id") == row.assignment_id:
                report.already_imported += 1
            else:
                self.problems.append(f"{where}: worker {row.worker_id} already has a task for item {row.item_id!r}")
            return
        submitted = row.submit_time or timezone.now()
        served = row.accept_time
        if served is None and row.work_seconds is not None:
            served = submitted - timedelta(seconds=row.work_seconds)
        status, reason = self._status(row, where)
        Task.objects.create(
            assignment=assignment, item=item, purpose=Task.Purpose.RATING,
            position=Task.objects.filter(assignment=assignment).count(),
            shown_order=shown, shift=0, first_served_at=served, submitted_at=submitted,
            ranking=row.ranking, ranked_candidates=[shown[i] for i in row.ranking], status=status,
            status_reason=reason,
            events={"mturk": {"hit_id": row.hit_id, "assignment_id": row.assignment_id,
                              "status": row.mturk_status, "work_seconds": row.work_seconds,
                              "time_limit": row.time_limit, "positions": self.parsed.positions,
                              "file": self.source, "row": row.line, "columns": row.columns}})
        _record_on_assignment(assignment, row, submitted)
        report.tasks_created += 1
        report.accepted += int(status == Task.Status.ACCEPTED)
        report.rejected += int(row.status != Task.Status.ACCEPTED)
        report.partial += int(len(row.ranking) < len(shown))

    def _status(self, row, where) -> tuple[str, str]:
        """MTurk's verdict, except that work faster than the study's minimum is rejected as too fast."""
        if row.status != Task.Status.ACCEPTED:
            return row.status, row.feedback or "rejected on MTurk"
        if not self.keep_mturk_status and row.work_seconds is not None and row.work_seconds < self.study.min_seconds:
            reason = (f"worked {row.work_seconds:g} s on MTurk ({row.mturk_status}); the study needs "
                      f"{self.study.min_seconds} s")
            self.report.too_fast.append(f"{where}: {reason}")
            return Task.Status.REJECTED_TOO_FAST, reason
        return row.status, ""


def _record_on_assignment(assignment: Assignment, row, submitted):
    """Add the MTurk assignment to our assignment's record; its review follows MTurk's verdicts."""
    ext = dict(assignment.external or {})
    mt = dict(ext.get("mturk") or {})
    mt["assignments"] = list(mt.get("assignments") or []) + [
        {"assignment_id": row.assignment_id, "hit_id": row.hit_id, "status": row.mturk_status}]
    ext["mturk"] = mt
    statuses = {a["status"].lower() for a in mt["assignments"]}
    assignment.external = ext
    assignment.status = Assignment.Status.COMPLETED
    assignment.completed_at = max(filter(None, [assignment.completed_at, submitted]))
    assignment.review = (Assignment.Review.APPROVED if statuses == {"approved"} else
                         Assignment.Review.REJECTED if statuses == {"rejected"} else Assignment.Review.PENDING)
    assignment.save()
