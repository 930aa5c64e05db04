"""The pool of work: which items are open, which task a rater gets next, and the counterbalanced candidate
order it shows. No HTTP here.

An item is open while fewer than ratings_per_item of its tasks are accepted or in flight (pending and not
expired). Everything else (too fast, failed checks, rejected or returned by the researcher, abandoned) frees
the slot automatically. Each item gets ratings_per_item distinct raters; nobody sees an item (or its
attention check) twice; pending tasks past expires_at are abandoned and their item goes back to the pool.

Counterbalancing: a seeded base order per item; rater slot k sees cyclic shift k (ranking). The choice
protocols (pairwise, best of N: backend/raters/answers.py) show m of an item's C candidates: slot k sees the
k-th window of m along the base order, wrapping, so every candidate is shown equally often; each lap over the
order is shown rotated by one more place, so over m laps every candidate sits in every screen position
equally often (a pair: A and B swapped); after m laps a fresh seeded order pairs candidates anew
(`choice_window`). Attention checks and quiz questions always show the ground truth (and a check its
distractor) beside the others.

Concurrency: a rater's request locks only that rater's assignment row and the one item row it is about to
take a slot of (claimed with SKIP LOCKED, so raters of one study pass each other instead of queueing); the
item's slots are recounted under its lock, which keeps exactly ratings_per_item distinct raters and the
shifts. (SQLite has no row locks; there every writing transaction takes the database's write lock at BEGIN.)
"""
import hashlib
import math
import random
import threading
from collections import Counter
from datetime import datetime, timedelta

from django.conf import settings
from django.db import transaction
from django.db.models import Count, Q

from backend.raters import adaptive, answers, clock
from backend.raters.models import Assignment, Task
from backend.studies import protocols
from backend.studies.models import Item, Study, System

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


def choice_window(base: list[int], m: int, slot: int, seed_parts: tuple) -> list[int]:
    """The m candidate ids rater slot `slot` of an item is shown (display order), from the item's base order.

    Slots walk along the order in windows of m (wrapping), lcm(C, m)/m windows a lap, so in each lap every
    candidate is shown lcm(C, m)/C times. Lap q shows its windows rotated by q mod m, so over m laps every
    candidate is in each position equally often. Laps m·b … m·b+m−1 use order b: the base order for b = 0,
    else a fresh seeded shuffle of it (seed_parts + (b,)), so later raters see other pairings."""
    c = len(base)
    m = min(m, c)
    if m == 0:
        return []
    per_lap = math.lcm(c, m) // m
    lap, window = divmod(slot, per_lap)
    block, rotation = divmod(lap, m)
    order = base if block == 0 else seeded_rng(*seed_parts, block).sample(base, c)
    shown = [order[(window * m + j) % c] for j in range(m)]
    return shifted(shown, rotation)


def choice_slots(c: int, m: int, k: int) -> int:
    """How many distinct slots _next_shift chooses among: one block of m laps, or k when k is larger."""
    m = min(m, c)
    return max(m * (math.lcm(c, m) // m) if m else 1, k)


def anchored_window(anchors: list[int], others: list[int], m: int, slot: int, seed_parts: tuple) -> list[int]:
    """A check or quiz task's m shown ids: the `anchors` (ground truth, and a check's distractor) always, the
    rest from `others` in windows along their order by slot; positions seeded, then rotated by slot so the
    anchors move across positions from rater to rater."""
    m = max(min(m, len(anchors) + len(others)), len(anchors))
    rest = m - len(anchors)
    fill = [others[(slot * rest + j) % len(others)] for j in range(rest)] if rest and others else []
    shown = anchors + fill
    seeded_rng(*seed_parts).shuffle(shown)
    return shifted(shown, slot)


def _anchors(item: Item) -> tuple[list[int], list[int]]:
    """(ground truth and distractor ids, the other shown ids) of an item, both in the item's base order."""
    kinds = dict(item.candidates.filter(merged_into__isnull=True).values_list("id", "system__kind"))
    special = [pk for pk in sorted(kinds) if kinds[pk] in (System.Kind.GROUND_TRUTH, System.Kind.ATTENTION)]
    return special, [pk for pk in sorted(kinds) if pk not in special]


def _next_shift(item: Item, n: int, now, prefer=None) -> int:
    """Rater slot k of an item gets cyclic shift k: the least-used shift among the item's live tasks,
    so a slot freed by a too-fast or rejected rating is refilled with the same shift. `prefer(slot)` (an
    adaptive study's choice tasks) orders the least-used slots, highest first."""
    used = Counter(Task.objects.filter(in_flight(now), item=item).values_list("shift", flat=True))
    return min(range(n), key=lambda s: (used[s], -prefer(s) if prefer else 0.0, s))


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
    item = claim_slot(item_order(assignment, study, blocked, now), study.ratings_per_item, now)
    return make_task(assignment, item, Task.Purpose.RATING, now, position) if item is not None else None


def item_order(assignment: Assignment, study: Study, blocked, now) -> list[int]:
    """The one choice of which item a rater gets next: the open items this rater may see (ids), best first."""
    open_items = (regular_items(study).exclude(id__in=blocked)
                  .annotate(live=Count("tasks", filter=in_flight(now, "tasks__")))
                  .filter(live__lt=study.ratings_per_item).values_list("id", "live"))
    # Fewest accepted + in-flight ratings first; ties broken by a seeded per-rater hash, not by id. An adaptive
    # study with scores from a refit puts the items whose systems' intervals overlap most first
    # (backend/raters/adaptive.py); before its first refit the priorities are all 0.
    open_items = list(open_items)
    priority = adaptive.item_priorities(study, [pk for pk, _ in open_items])
    return [pk for pk, _ in sorted(open_items, key=lambda c: (-priority[c[0]], c[1],
                                                              seeded_hash(study.seed, assignment.pk, c[0])))]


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
    if answers.is_choice(study):
        return _make_choice_task(assignment, item, purpose, now, order, position)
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


def preview_order(study: Study, item: Item, purpose: str) -> list[int]:
    """The candidate ids the researchers' preview shows for an item: the first rater slot's."""
    order = base_order(item, study.seed)
    if not answers.is_choice(study):
        return order
    m = protocols.shown_per_task(study, len(order))
    if purpose == Task.Purpose.RATING:
        return choice_window(order, m, 0, (study.seed, "order", item.pk))
    anchors, others = _anchors(item)
    return anchored_window(anchors, [pk for pk in order if pk in others], m, 0, (study.seed, "check", item.pk))


def _make_choice_task(assignment: Assignment, item: Item, purpose: str, now, order: list[int],
                      position: int | None) -> Task:
    """make_task for the pairwise and best-of-N protocols: which m candidates the task shows, and where."""
    study = assignment.study
    m = protocols.shown_per_task(study, len(order))
    expires = now + timedelta(minutes=study.assignment_timeout_minutes)
    if purpose == Task.Purpose.RATING:
        parts = (study.seed, "order", item.pk)
        scores = adaptive.candidate_scores(study, order)  # empty unless adaptive and refitted
        prefer = (lambda slot: sum(scores[c] for c in choice_window(order, m, slot, parts))) if scores else None
        shift = _next_shift(item, choice_slots(len(order), m, study.ratings_per_item), now, prefer)
        shown = choice_window(order, m, shift, parts)
    else:  # a check shows its distractor and the ground truth; a quiz question its ground truth
        anchors, others = _anchors(item)
        others = [pk for pk in order if pk in others]
        if purpose == Task.Purpose.QUIZ:
            shift, expires = 0, None  # the quiz holds no pool slot
            seeded_rng(study.seed, "quiz", assignment.pk, item.pk).shuffle(others)
            shown = anchored_window(anchors, others, m, 0, (study.seed, "quiz", assignment.pk, item.pk))
        else:
            shift = _next_shift(item, max(m, study.ratings_per_item), now)
            shown = anchored_window(anchors, others, m, shift, (study.seed, "check", item.pk))
    position = assignment.tasks.count() if position is None else position
    return Task.objects.create(assignment=assignment, item=item, purpose=purpose, position=position,
                               shown_order=shown, shift=shift, expires_at=expires)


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
