"""The rater-flow engine: launch checks, assignment of work, counterbalancing, the server-side rules,
expiry, submissions, qualification and researcher review. No HTTP here; views call these functions.

Rules (DESIGN.md §4, issue 2 point 5), all enforced here:
- a ranking is a permutation of exactly the displayed indices, or it is refused and nothing is stored;
- a submission sooner than study.min_seconds after the task was first served (server clock, reloads do
  not reset it) is stored as rejected_too_fast, leaves the results, and its item goes back to the pool;
- each item gets ratings_per_item distinct raters; nobody sees an item (or its attention check) twice;
- pending tasks past expires_at are abandoned and their item goes back to the pool;
- a task is counted once however often it is posted;
- candidate positions are counterbalanced: a seeded base order per item, rater slot k sees cyclic shift k;
- attention checks mark a rater's work; after max_failed_checks failures the assignment ends;
- with require_full_playback, a submission whose events show a clip not played through is refused.

The pool: an item is open while fewer than ratings_per_item of its tasks are accepted or in flight
(pending and not expired). Everything else (too fast, failed checks, rejected or returned by the
researcher, abandoned) frees the slot automatically.
"""
import hashlib
import json
import math
import random
from collections import Counter
from dataclasses import dataclass, field
from datetime import timedelta

from django.db import IntegrityError, transaction
from django.db.models import Count, Q

from backend.raters import attention, clock, providers
from backend.raters.models import Assignment, Qualification, Rater, Task
from backend.raters.ranking import RankingError, parse_ranking
from backend.studies.models import Item, Study, System

MAX_EVENTS_BYTES = 64 * 1024
MAX_EVENT_LOG = 500
MIN_REASON_WORDS = 4
MAX_CHECK_RATE = 0.5

ACCEPTED, PENDING = Task.Status.ACCEPTED, Task.Status.PENDING


# ---------------------------------------------------------------- helpers

def _rng(*parts) -> random.Random:
    return random.Random(":".join(str(p) for p in parts))


def _hash(*parts) -> int:
    return int.from_bytes(hashlib.sha256(":".join(str(p) for p in parts).encode()).digest()[:8], "big")


def regular_items(study: Study):
    """The items raters rate for the results (not gold quiz items, not attention checks)."""
    return study.items.filter(is_gold=False, check_kind="")


def gold_items(study: Study):
    return study.items.filter(is_gold=True, check_kind="")


def check_items(study: Study):
    return study.items.exclude(check_kind="")


def accepted_tasks(study: Study):
    """What the results use: accepted rating tasks (too fast, failed checks, rejected work all excluded)."""
    return Task.objects.filter(assignment__study=study, purpose=Task.Purpose.RATING, status=ACCEPTED)


def _in_flight(now, prefix: str = "") -> Q:
    p = prefix
    return Q(**{f"{p}status": ACCEPTED}) | (
        Q(**{f"{p}status": PENDING}) & (Q(**{f"{p}expires_at__isnull": True}) | Q(**{f"{p}expires_at__gt": now}))
    )


def clip_keys(study: Study, n: int) -> list[str]:
    """Keys of the playback events: "main" for the one motion, "0".."N-1" for the motion grid."""
    return ["main"] if study.kind == Study.Kind.CAPTION_RANKING else [str(k) for k in range(n)]


# ---------------------------------------------------------------- launch

def _some(items, limit: int = 5) -> str:
    names = [i.external_id for i in items[:limit]]
    return ", ".join(names) + (f" and {len(items) - limit} more" if len(items) > limit else "")


def prepare_launch(study: Study) -> list[str]:
    """The rater engine's launch checks (empty: launchable as far as raters are concerned).

    The study's structure (candidates per item, motions, captions) is checked first by
    backend.studies.publishing.structure_problems, which Publish runs before this. When nothing is wrong
    and the study asks for attention checks, builds them from the media (once).
    """
    problems: list[str] = []
    has_items = regular_items(study).exists()
    if not has_items:
        problems.append("The study has no items to rate (gold items are only quiz questions): import items first.")

    if study.requires_qualification and study.quiz_size > 0:
        golds = list(gold_items(study).prefetch_related("candidates__system"))
        if not golds:
            problems.append("The qualification quiz needs gold items (mark items as gold), or set the quiz size to 0 "
                            "to qualify raters by approval record only.")
        no_gt = [i for i in golds if attention.ground_truth(i) is None]
        if no_gt:
            problems.append(f"{len(no_gt)} gold items do not have exactly one ground-truth candidate: {_some(no_gt)}.")

    if study.attention_check_rate > MAX_CHECK_RATE:
        problems.append(f"An attention-check rate above {MAX_CHECK_RATE:.0%} leaves too little real work; use at most {MAX_CHECK_RATE}.")
    elif study.attention_check_rate > 0 and has_items and not attention.eligible_sources(study):
        problems.append("Attention checks are built from items with exactly one ground-truth candidate; there are none.")

    if study.provider == Study.Provider.PROLIFIC:
        missing = [name for name, value in (("completed", study.completion_code),
                                            ("failed attention check", study.code_failed_attention),
                                            ("no consent", study.code_no_consent)) if not value]
        if missing:
            problems.append("Prolific needs a completion code for each outcome; missing: " + ", ".join(missing) + ".")

    if not problems and study.attention_check_rate > 0 and not check_items(study).exists():
        try:
            made = attention.build_attention_checks(study)
        except (OSError, ValueError) as exc:
            return [f"Could not build attention checks from the clips: {exc}"]
        if made == 0:
            problems.append("No attention checks could be built from these items (caption ranking needs two items with "
                            "different ground-truth captions).")
    return problems


# ---------------------------------------------------------------- counterbalancing

def base_order(item: Item, seed: int) -> list[int]:
    """The item's seeded random candidate order (candidate ids)."""
    ids = sorted(item.candidates.values_list("id", flat=True))
    _rng(seed, "order", item.pk).shuffle(ids)
    return ids


def shifted(order: list[int], shift: int) -> list[int]:
    s = shift % len(order) if order else 0
    return order[s:] + order[:s]


def _next_shift(item: Item, n: int, now) -> int:
    """Rater slot k of an item gets cyclic shift k: the least-used shift among the item's live tasks,
    so a slot freed by a too-fast or rejected rating is refilled with the same shift."""
    used = Counter(Task.objects.filter(_in_flight(now), item=item).values_list("shift", flat=True))
    return min(range(n), key=lambda s: (used[s], s))


# ---------------------------------------------------------------- assignments

def plan(assignment: Assignment) -> tuple[int, set[int]]:
    """(number of tasks, 0-based positions among them that are attention checks), fixed per assignment.

    attention_check_rate is the share of tasks that are checks: items_per_assignment real items plus
    round(items · rate / (1 − rate)) checks (at least one when the rate is above zero and checks exist),
    placed at seeded positions, never first.
    """
    study = assignment.study
    n_items = study.items_per_assignment
    rate = study.attention_check_rate
    n_checks = 0
    if rate > 0 and check_items(study).exists():
        n_checks = max(1, round(n_items * min(rate, MAX_CHECK_RATE) / (1 - min(rate, MAX_CHECK_RATE))))
    total = n_items + n_checks
    positions = set(_rng(study.seed, "checks", assignment.pk).sample(range(1, total), n_checks)) if n_checks else set()
    return total, positions


def has_open_items(study: Study) -> bool:
    """Is there anything a new rater could rate?"""
    now = clock.now()
    return (regular_items(study).annotate(live=Count("tasks", filter=_in_flight(now, "tasks__")))
            .filter(live__lt=study.ratings_per_item).exists())


def start_assignment(study: Study, identity: providers.Identity, consent: bool) -> Assignment:
    """Record the consent decision; one assignment per rater and study (a second call returns the first)."""
    rater, _ = Rater.objects.get_or_create(provider=identity.provider, external_id=identity.external_id)
    now = clock.now()
    try:
        with transaction.atomic():
            assignment = Assignment.objects.create(study=study, rater=rater, external=identity.params,
                                                   consented_at=now if consent else None)
    except IntegrityError:
        return Assignment.objects.get(study=study, rater=rater)
    if not consent:
        _finish(assignment, Assignment.Status.NO_CONSENT, now)
    return assignment


def _finish(assignment: Assignment, status: str, now=None) -> None:
    assignment.status = status
    assignment.completed_at = now or clock.now()
    assignment.completion_code = providers.completion_code(assignment.study, status)
    assignment.save(update_fields=["status", "completed_at", "completion_code"])


def current_task(assignment: Assignment) -> Task | None:
    """The task this rater should see now (creating it if needed), or None when the assignment is over,
    in which case its status says why (completed, failed attention, not qualified)."""
    with transaction.atomic():
        # The first statement writes: on SQLite that takes the database's write lock at once (waiting for
        # other writers), where a read first would fail with "database is locked" under concurrent raters.
        expire_tasks(assignment.study_id)
        # One assignment decision at a time per study, so two raters never take the last slot of an item.
        study = Study.objects.select_for_update().get(pk=assignment.study_id)
        assignment = Assignment.objects.select_related("rater").get(pk=assignment.pk)
        assignment.study = study
        if assignment.status != Assignment.Status.ACTIVE or assignment.consented_at is None:
            return None
        now = clock.now()
        pending = assignment.tasks.filter(status=PENDING).order_by("position").first()
        if pending:
            return pending
        if study.requires_qualification:
            state = _qualification_step(assignment, study, now)
            if isinstance(state, Task):
                return state
            if state is False:
                _finish(assignment, Assignment.Status.NOT_QUALIFIED, now)
                return None
        task = None
        if study.status == Study.Status.LIVE:
            task = _create_next(assignment, study, now)
        if task is None:
            _finish(assignment, Assignment.Status.COMPLETED, now)
        return task


def _blocked_items(assignment: Assignment) -> set[int]:
    """Items this rater must not get: seen ones, their attention checks, and the sources of seen checks."""
    seen = set(assignment.tasks.values_list("item_id", flat=True))
    sources = set(Item.objects.filter(id__in=seen).exclude(check_source=None).values_list("check_source_id", flat=True))
    checks = set(Item.objects.filter(check_source_id__in=seen | sources).values_list("id", flat=True))
    return seen | sources | checks


def _create_next(assignment: Assignment, study: Study, now) -> Task | None:
    done = assignment.tasks.exclude(purpose=Task.Purpose.QUIZ).count()
    total, check_positions = plan(assignment)
    if done >= total:
        return None
    blocked = _blocked_items(assignment)
    if done in check_positions:
        checks = (check_items(study).exclude(id__in=blocked)
                  .annotate(uses=Count("tasks")).values_list("id", "uses"))
        if checks:
            pk = min(checks, key=lambda c: (c[1], _hash(study.seed, assignment.pk, c[0])))[0]
            return _make_task(assignment, Item.objects.get(pk=pk), Task.Purpose.ATTENTION, now)
    open_items = (regular_items(study).exclude(id__in=blocked)
                  .annotate(live=Count("tasks", filter=_in_flight(now, "tasks__")))
                  .filter(live__lt=study.ratings_per_item).values_list("id", "live"))
    if not open_items:
        return None
    # Fewest accepted + in-flight ratings first; ties broken by a seeded per-rater hash, not by id.
    pk = min(open_items, key=lambda c: (c[1], _hash(study.seed, assignment.pk, c[0])))[0]
    return _make_task(assignment, Item.objects.get(pk=pk), Task.Purpose.RATING, now)


def _make_task(assignment: Assignment, item: Item, purpose: str, now) -> Task:
    study = assignment.study
    order = base_order(item, study.seed)
    if purpose == Task.Purpose.QUIZ:
        shift = 0
        _rng(study.seed, "quiz", assignment.pk, item.pk).shuffle(order)
        expires = None  # the quiz holds no pool slot
    else:
        shift = _next_shift(item, len(order), now)
        order = shifted(order, shift)
        expires = now + timedelta(minutes=study.assignment_timeout_minutes)
    return Task.objects.create(assignment=assignment, item=item, purpose=purpose, position=assignment.tasks.count(),
                               shown_order=order, shift=shift, expires_at=expires)


def progress(task: Task) -> dict:
    """What the page says: "Qualification question 1 of 3" or "Task 3 of 8"."""
    a = task.assignment
    if task.purpose == Task.Purpose.QUIZ:
        quiz = a.tasks.filter(purpose=Task.Purpose.QUIZ)
        return {"label": "Qualification question", "current": quiz.filter(position__lte=task.position).count(),
                "total": quiz.count()}
    work = a.tasks.exclude(purpose=Task.Purpose.QUIZ)
    total, _ = plan(a)
    return {"label": "Task", "current": work.filter(position__lte=task.position).count(), "total": total}


def serve(task: Task) -> Task:
    """Record the first time the server shows the task; a reload keeps the first time."""
    Task.objects.filter(pk=task.pk, first_served_at__isnull=True).update(first_served_at=clock.now())
    task.refresh_from_db(fields=["first_served_at"])
    return task


def expire_tasks(study: Study | int | None = None) -> int:
    """Pending tasks past their expiry become abandoned; their items are back in the pool.
    `study` (a Study or its id) limits it to one study."""
    qs = Task.objects.filter(status=PENDING, expires_at__lt=clock.now())
    if study is not None:
        qs = qs.filter(assignment__study_id=getattr(study, "pk", study))
    return qs.update(status=Task.Status.ABANDONED, status_reason="Not submitted before the task expired.")


# ---------------------------------------------------------------- submissions

@dataclass
class Outcome:
    """What happened to a submission. kind: invalid | playback | duplicate | expired (nothing stored),
    too_fast | accepted | failed_check | quiz (stored)."""

    kind: str
    problems: list[str] = field(default_factory=list)
    message: str = ""
    seconds: float | None = None

    @property
    def stored(self) -> bool:
        return self.kind in {"too_fast", "accepted", "failed_check", "quiz"}


def _reject_constant(name):
    raise ValueError(f"{name} is not allowed")


def clean_events(raw: str | None) -> dict:
    """The client's playback record, size-capped; anything unusable is recorded as such, never fatal."""
    if not raw:
        return {"received": False}
    if len(raw) > 4 * MAX_EVENTS_BYTES:
        return {"invalid": "too large", "bytes": len(raw)}
    if "\\u0000" in raw or "\x00" in raw:  # PostgreSQL's jsonb cannot store NUL
        return {"invalid": "contains NUL", "bytes": len(raw)}
    try:
        data = json.loads(raw, parse_constant=_reject_constant)
    except (ValueError, RecursionError):
        return {"invalid": "not JSON", "bytes": len(raw)}
    if not isinstance(data, dict):
        return {"invalid": "not a JSON object", "bytes": len(raw)}
    out = {k: data[k] for k in ("touched", "input", "played", "log", "log_dropped") if k in data}
    if isinstance(out.get("log"), list) and len(out["log"]) > MAX_EVENT_LOG:
        out["log"], out["log_truncated"] = out["log"][:MAX_EVENT_LOG], True
    if len(json.dumps(out)) > MAX_EVENTS_BYTES:
        out.pop("log", None)
        out["log_truncated"] = True
        if len(json.dumps(out)) > MAX_EVENTS_BYTES:
            return {"invalid": "too large", "bytes": len(raw)}
    return out


def full_playback_problems(events: dict, keys: list[str]) -> list[str]:
    """The playback app's rule (backend/studies/playback_rules.py), imported when a study needs it."""
    from backend.studies.playback_rules import check_full_playback

    return list(check_full_playback(events, keys))


def _distractor_loses(task: Task, ranked: list[int]) -> bool:
    cands = {c.pk: c for c in task.item.candidates.select_related("system")}
    gt = [pk for pk in ranked if cands[pk].system.kind == System.Kind.GROUND_TRUTH]
    bad = [pk for pk in ranked if cands[pk].system.kind == System.Kind.ATTENTION]
    return not (gt and bad) or ranked.index(gt[0]) < ranked.index(bad[0])


def submit(task: Task, ranking_text: str | None, events_raw: str | None) -> Outcome:
    """Handle one POST of a task. Only the outcomes with `stored` change anything."""
    study = task.assignment.study
    now = clock.now()
    if task.status == Task.Status.ABANDONED:
        return Outcome("expired", message="That task had expired and went to another rater; here is a new one.")
    if task.status != PENDING:
        return Outcome("duplicate")
    if task.expires_at and now >= task.expires_at:
        expire_tasks(study)
        return Outcome("expired", message="That task had expired and went to another rater; here is a new one.")

    n = len(task.shown_order)
    try:
        ranking = parse_ranking(ranking_text, n)
    except RankingError as exc:
        return Outcome("invalid", problems=exc.problems)
    events = clean_events(events_raw)
    events["submitted_text"] = (ranking_text or "")[:200]
    if study.require_full_playback:
        problems = full_playback_problems(events, clip_keys(study, n))
        if problems:
            return Outcome("playback", problems=problems)

    seconds = (now - task.first_served_at).total_seconds() if task.first_served_at else 0.0
    ranked = [task.shown_order[i] for i in ranking]
    reason, kind, message = "", "accepted", ""
    status = ACCEPTED
    if task.purpose == Task.Purpose.QUIZ:
        kind = "quiz"  # the quiz is untimed; it is scored when its last question is answered
    elif seconds < study.min_seconds:
        status, kind = Task.Status.REJECTED_TOO_FAST, "too_fast"
        reason = f"Submitted {seconds:.0f} s after the task was first shown; the minimum is {study.min_seconds} s."
        message = (f"Your last ranking came {seconds:.0f} seconds after the task was first shown, sooner than the "
                   f"{study.min_seconds} seconds every task needs, so it was not counted and that item went to another "
                   f"rater. Please take your time with this one.")
    elif task.purpose == Task.Purpose.ATTENTION and not _distractor_loses(task, ranked):
        status, kind = Task.Status.FAILED_ATTENTION, "failed_check"
        reason = "A deliberately wrong candidate was ranked above the ground truth."

    updated = Task.objects.filter(pk=task.pk, status=PENDING).update(
        status=status, status_reason=reason, ranking=ranking, ranked_candidates=ranked, submitted_at=now, events=events)
    if not updated:  # posted twice at once: the other request counted it
        return Outcome("duplicate")
    if kind == "failed_check":
        message = _after_failed_check(task.assignment, now)
    return Outcome(kind, message=message, seconds=seconds)


def _after_failed_check(assignment: Assignment, now) -> str:
    study = assignment.study
    failed = assignment.tasks.filter(purpose=Task.Purpose.ATTENTION, status=Task.Status.FAILED_ATTENTION).count()
    if study.max_failed_checks and failed >= study.max_failed_checks:
        # The rater's ratings leave the results and their items go back to the pool.
        assignment.tasks.filter(purpose=Task.Purpose.RATING, status=ACCEPTED).update(
            status=Task.Status.FAILED_ATTENTION, status_reason=f"The assignment failed {failed} attention checks.")
        assignment.tasks.filter(status=PENDING).update(status=Task.Status.ABANDONED, status_reason="Assignment ended.")
        _finish(assignment, Assignment.Status.FAILED_ATTENTION, now)
        return ""
    if study.max_failed_checks:
        left = study.max_failed_checks - failed
        return (f"Your last answer failed an attention check: a deliberately wrong candidate was ranked above the right one. "
                f"{left} more failed check{'s' if left != 1 else ''} will end the study.")
    return "Your last answer failed an attention check: a deliberately wrong candidate was ranked above the right one."


# ---------------------------------------------------------------- qualification ("master")

@dataclass
class ApprovalRecord:
    approved: int
    rejected: int

    @property
    def rate(self) -> float:
        reviewed = self.approved + self.rejected
        return self.approved / reviewed if reviewed else 0.0

    def qualifies(self, study: Study) -> bool:
        return self.approved >= max(1, study.qualify_min_approved_tasks) and self.rate >= study.qualify_min_approval_rate


def approval_record(rater: Rater) -> ApprovalRecord:
    """Reviewed rating tasks across all studies: approved vs rejected by researchers (returns count neither way)."""
    tasks = Task.objects.filter(assignment__rater=rater, purpose=Task.Purpose.RATING)
    return ApprovalRecord(approved=tasks.filter(status=ACCEPTED, review=Assignment.Review.APPROVED).count(),
                          rejected=tasks.filter(review=Assignment.Review.REJECTED).count())


def quiz_required_correct(n_questions: int, pass_fraction: float) -> int:
    """The fair pass rule: a question is correct when the ground truth is ranked first; a rater passes with
    at least ceil(pass_fraction × questions) correct (1.0: all of them; 2/3 of 3 questions: 2)."""
    return max(1, math.ceil(n_questions * pass_fraction - 1e-9)) if n_questions else 0


def _gt_id(item: Item) -> int | None:
    gt = attention.ground_truth(item)
    return gt.pk if gt else None


def quiz_score(assignment: Assignment) -> tuple[int, int]:
    """(correct, questions) for the answered quiz."""
    quiz = list(assignment.tasks.filter(purpose=Task.Purpose.QUIZ).select_related("item"))
    correct = sum(1 for t in quiz if t.ranked_candidates and t.ranked_candidates[0] == _gt_id(t.item))
    return correct, len(quiz)


def _qualification_step(assignment: Assignment, study: Study, now):
    """True when qualified, False when not, or the quiz task to answer next."""
    rater = assignment.rater
    q = Qualification.objects.filter(rater=rater, study=study).first()
    if q is not None:
        return q.passed
    record = approval_record(rater)
    if record.qualifies(study):
        Qualification.objects.create(rater=rater, study=study, passed=True, via=Qualification.Via.APPROVAL_RECORD,
                                     score=record.rate)
        return True
    quiz = assignment.tasks.filter(purpose=Task.Purpose.QUIZ)
    if not quiz.exists():
        golds = [g for g in gold_items(study).prefetch_related("candidates__system") if attention.ground_truth(g)]
        if not golds or study.quiz_size == 0:
            return False
        chosen = _rng(study.seed, "quiz", assignment.pk).sample(golds, min(study.quiz_size, len(golds)))
        tasks = [_make_task(assignment, g, Task.Purpose.QUIZ, now) for g in chosen]
        return tasks[0]
    correct, total = quiz_score(assignment)
    passed = correct >= quiz_required_correct(total, study.quiz_pass_fraction)
    Qualification.objects.create(rater=rater, study=study, passed=passed, via=Qualification.Via.QUIZ,
                                 score=correct / total if total else 0.0)
    return passed


# ---------------------------------------------------------------- researcher review

REVIEW_ACTIONS = {"approve": Assignment.Review.APPROVED, "reject": Assignment.Review.REJECTED,
                  "return": Assignment.Review.RETURNED}


class ReviewError(ValueError):
    pass


def _check_review(action: str, reason: str) -> str:
    if action not in REVIEW_ACTIONS:
        raise ReviewError(f"Unknown action {action!r}: approve, reject or return.")
    reason = (reason or "").strip()
    if action == "reject" and len(reason.split()) < MIN_REASON_WORDS:
        raise ReviewError(f"Rejecting needs a reason of at least {MIN_REASON_WORDS} words; the rater sees it. "
                          "Consider returning the work instead, which does not count against their record.")
    return reason


def _apply_review(tasks, action: str, reason: str, now) -> int:
    review = REVIEW_ACTIONS[action]
    if action == "approve":
        # Approving also overrides an earlier rejection or return (the work counts again).
        approved = tasks.filter(status=ACCEPTED).update(review=review, reviewed_at=now)
        return approved + tasks.filter(status=Task.Status.REJECTED_BY_RESEARCHER).update(
            status=ACCEPTED, status_reason="", review=review, reviewed_at=now)
    return tasks.filter(status__in=[ACCEPTED, Task.Status.REJECTED_BY_RESEARCHER]).update(
        status=Task.Status.REJECTED_BY_RESEARCHER, review=review, reviewed_at=now,
        status_reason=reason or ("Returned by the researcher." if action == "return" else ""))


def review_assignment(assignment: Assignment, action: str, reason: str = "") -> int:
    """Approve, reject (with a reason) or return a whole assignment; returns the number of tasks changed.
    Rejected or returned tasks leave the results and their items go back to the pool."""
    reason = _check_review(action, reason)
    now = clock.now()
    with transaction.atomic():
        changed = _apply_review(assignment.tasks.filter(purpose=Task.Purpose.RATING), action, reason, now)
        assignment.review, assignment.review_reason = REVIEW_ACTIONS[action], reason
        assignment.save(update_fields=["review", "review_reason"])
    return changed


def review_task(task: Task, action: str, reason: str = "") -> int:
    reason = _check_review(action, reason)
    if task.purpose != Task.Purpose.RATING:
        raise ReviewError("Only rating tasks are reviewed; quiz answers and attention checks are scored automatically.")
    return _apply_review(Task.objects.filter(pk=task.pk), action, reason, clock.now())
