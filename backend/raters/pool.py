"""The pool of work: which items are open, which task a rater gets next, and the counterbalanced candidate
order it shows. No HTTP here.

An item is open while fewer than ratings_per_item of its tasks are accepted or in flight (pending and not
expired). Everything else (too fast, failed checks, rejected or returned by the researcher, abandoned) frees
the slot automatically. Each item gets ratings_per_item distinct raters; nobody sees an item (or its
attention check) twice; pending tasks past expires_at are abandoned and their item goes back to the pool.

Counterbalancing: a seeded base order per item; rater slot k sees cyclic shift k.

Concurrency: a rater's request locks only that rater's assignment row and the one item row it is about to
take a slot of (claimed with SKIP LOCKED, so raters of one study pass each other instead of queueing); the
item's slots are recounted under its lock, which keeps exactly ratings_per_item distinct raters and the
shifts. (SQLite has no row locks; there every writing transaction takes the database's write lock at BEGIN.)
"""
import hashlib
import random
import threading
from collections import Counter
from datetime import datetime, timedelta

from django.conf import settings
from django.db import transaction
from django.db.models import Count, Q

from backend.raters import clock
from backend.raters.models import Assignment, Task
from backend.studies.models import Item, Study

MAX_CHECK_RATE = 0.5

ACCEPTED, PENDING = Task.Status.ACCEPTED, Task.Status.PENDING


def seeded_rng(*parts) -> random.Random:
    return random.Random(":".join(str(p) for p in parts))


def seeded_hash(*parts) -> int:
    return int.from_bytes(hashlib.sha256(":".join(str(p) for p in parts).encode()).digest()[:8], "big")


def regular_items(study: Study):
    """The items raters rate for the results (not gold quiz items, not attention checks)."""
    return study.items.regular().filter(is_gold=False)


def gold_items(study: Study):
    return study.items.regular().filter(is_gold=True)


def check_items(study: Study):
    return study.items.checks()


def accepted_tasks(study: Study):
    """What the results use: accepted rating tasks (too fast, failed checks, rejected work all excluded)."""
    return Task.objects.filter(assignment__study=study, purpose=Task.Purpose.RATING, status=ACCEPTED)


def in_flight(now, prefix: str = "") -> Q:
    p = prefix
    return Q(**{f"{p}status": ACCEPTED}) | (
        Q(**{f"{p}status": PENDING}) & (Q(**{f"{p}expires_at__isnull": True}) | Q(**{f"{p}expires_at__gt": now}))
    )


# ---------------------------------------------------------------- counterbalancing

def base_order(item: Item, seed: int) -> list[int]:
    """The item's seeded random candidate order (candidate ids). Candidates merged into an identical one
    (backend/studies/duplicates.py) are not shown: the one they were merged into stands for them."""
    ids = sorted(item.candidates.filter(merged_into__isnull=True).values_list("id", flat=True))
    seeded_rng(seed, "order", item.pk).shuffle(ids)
    return ids


def shifted(order: list[int], shift: int) -> list[int]:
    s = shift % len(order) if order else 0
    return order[s:] + order[:s]


def _next_shift(item: Item, n: int, now) -> int:
    """Rater slot k of an item gets cyclic shift k: the least-used shift among the item's live tasks,
    so a slot freed by a too-fast or rejected rating is refilled with the same shift."""
    used = Counter(Task.objects.filter(in_flight(now), item=item).values_list("shift", flat=True))
    return min(range(n), key=lambda s: (used[s], s))


# ---------------------------------------------------------------- the next task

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
    positions = set(seeded_rng(study.seed, "checks", assignment.pk).sample(range(1, total), n_checks)) if n_checks else set()
    return total, positions


def has_open_items(study: Study) -> bool:
    """Is there anything a new rater could rate?"""
    now = clock.now()
    return (regular_items(study).annotate(live=Count("tasks", filter=in_flight(now, "tasks__")))
            .filter(live__lt=study.ratings_per_item).exists())


def _blocked_items(assignment: Assignment):
    """Items this rater must not get: seen ones, their attention checks, and the sources of seen checks (and
    those sources' other checks). A subquery of the caller's query, not a round trip of its own."""
    seen = Task.objects.filter(assignment_id=assignment.pk).values("item_id")
    sources = Item.objects.filter(id__in=seen, check_source__isnull=False).values("check_source_id")
    return Item.objects.filter(Q(id__in=seen) | Q(id__in=sources) | Q(check_source_id__in=seen)
                               | Q(check_source_id__in=sources)).values("id")


def create_next(assignment: Assignment, study: Study, now) -> Task | None:
    """The next rating or attention-check task of the assignment, or None when its work is done or the pool
    has nothing left for this rater."""
    counts = assignment.tasks.aggregate(all=Count("id"), work=Count("id", filter=~Q(purpose=Task.Purpose.QUIZ)))
    done, position = counts["work"], counts["all"]  # the caller holds the assignment's row lock
    total, check_positions = plan(assignment)
    if done >= total:
        return None
    blocked = _blocked_items(assignment)
    if done in check_positions:
        checks = (check_items(study).exclude(id__in=blocked)
                  .annotate(uses=Count("tasks")).values_list("id", "uses"))
        if checks:
            pk = min(checks, key=lambda c: (c[1], seeded_hash(study.seed, assignment.pk, c[0])))[0]
            return make_task(assignment, Item.objects.get(pk=pk), Task.Purpose.ATTENTION, now, position)
    open_items = (regular_items(study).exclude(id__in=blocked)
                  .annotate(live=Count("tasks", filter=in_flight(now, "tasks__")))
                  .filter(live__lt=study.ratings_per_item).values_list("id", "live"))
    # Fewest accepted + in-flight ratings first; ties broken by a seeded per-rater hash, not by id.
    ranked = [pk for pk, _ in sorted(open_items, key=lambda c: (c[1], seeded_hash(study.seed, assignment.pk, c[0])))]
    item = claim_slot(ranked, study.ratings_per_item, now)
    return make_task(assignment, item, Task.Purpose.RATING, now, position) if item is not None else None


def claim_slot(ranked: list[int], k: int, now) -> Item | None:
    """Lock the first item of `ranked` (ids, best first) that still has a free slot, inside the caller's
    transaction. Items another rater is claiming right now are skipped; when every one is, wait for them in
    turn. The count runs after the lock, so it sees what the previous holder committed. A full item's lock
    is released at once (its savepoint is rolled back), so a request holds at most one item lock and two
    requests can never wait for each other's items."""
    for skip_locked in (True, False):
        for pk in ranked:
            try:
                with transaction.atomic():
                    # NO KEY UPDATE: does not block the foreign-key checks of tasks inserted for other items.
                    item = Item.objects.select_for_update(skip_locked=skip_locked, no_key=True).filter(pk=pk).first()
                    if item is None:
                        continue
                    if Task.objects.filter(in_flight(now), item_id=pk).count() >= k:
                        raise _Full
            except _Full:
                continue
            return item
    return None


class _Full(Exception):
    """The claimed item has no free slot: roll its savepoint back, releasing the lock."""


def make_task(assignment: Assignment, item: Item, purpose: str, now, position: int | None = None) -> Task:
    """`position`: the assignment's number of tasks so far, when the caller has counted them."""
    study = assignment.study
    order = base_order(item, study.seed)
    if purpose == Task.Purpose.QUIZ:
        shift = 0
        seeded_rng(study.seed, "quiz", assignment.pk, item.pk).shuffle(order)
        expires = None  # the quiz holds no pool slot
    else:
        shift = _next_shift(item, len(order), now)
        order = shifted(order, shift)
        expires = now + timedelta(minutes=study.assignment_timeout_minutes)
    position = assignment.tasks.count() if position is None else position
    return Task.objects.create(assignment=assignment, item=item, purpose=purpose, position=position,
                               shown_order=order, shift=shift, expires_at=expires)


_expiry_lock = threading.Lock()
_last_expiry: dict[int, datetime] = {}


def expire_due(study: Study | int) -> int:
    """expire_tasks for one study, at most once per RATER_EXPIRY_INTERVAL seconds in this process.

    Rater requests call this. Nothing depends on it running at once: in_flight() already treats a pending
    task past expires_at as free, and a late submission checks its own expiry; this only keeps statuses
    true for the researcher pages without an UPDATE on every request."""
    pk = getattr(study, "pk", study)
    now = clock.now()
    with _expiry_lock:
        last = _last_expiry.get(pk)
        if last is not None and timedelta(0) <= now - last < timedelta(seconds=settings.RATER_EXPIRY_INTERVAL):
            return 0
        _last_expiry[pk] = now
    return expire_tasks(pk)


def forget_expiry_runs() -> None:
    """Tests: the next expire_due runs whatever the interval."""
    with _expiry_lock:
        _last_expiry.clear()


def expire_tasks(study: Study | int | None = None) -> int:
    """Pending tasks past their expiry become abandoned; their items are back in the pool.
    `study` (a Study or its id) limits it to one study."""
    qs = Task.objects.filter(status=PENDING, expires_at__lt=clock.now())
    if study is not None:
        qs = qs.filter(assignment__study_id=getattr(study, "pk", study))
    return qs.update(status=Task.Status.ABANDONED, status_reason="Not submitted before the task expired.")
