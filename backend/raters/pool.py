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
shifts. An item found full under its lock rolls the decision back (SlotTaken), so a request never holds two
item locks. (SQLite has no row locks; there every writing transaction takes the database's write lock at
BEGIN.)
"""
import hashlib
import math
import random
import threading
from collections import Counter
from datetime import datetime, timedelta
from typing import NamedTuple

from django.conf import settings
from django.db import connection
from django.db.models import Count

from backend.raters import adaptive, answers, clock, lookups
from backend.raters.models import Assignment, Task
from backend.studies import protocols
from backend.studies.models import Candidate, Item, Study, System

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


# ---------------------------------------------------------------- counterbalancing

def base_order(item: Item, seed: int) -> list[int]:
    """The item's seeded random candidate order (candidate ids). Candidates merged into an identical one
    (backend/studies/duplicates.py) are not shown: the one they were merged into stands for them."""
    return _seeded_order(sorted(item.candidates.filter(merged_into__isnull=True).values_list("id", flat=True)),
                         seed, item.pk)


def _seeded_order(ids: list[int], seed: int, item_id: int) -> list[int]:
    """base_order from the item's shown candidate ids, sorted."""
    ids = list(ids)
    seeded_rng(seed, "order", item_id).shuffle(ids)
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


def _anchors(item_id: int) -> tuple[list[int], list[int]]:
    """(ground truth and distractor ids, the other shown ids) of an item, both in the item's base order."""
    kinds = dict(Candidate.objects.filter(item_id=item_id, merged_into__isnull=True).values_list("id", "system__kind"))
    special = [pk for pk in sorted(kinds) if kinds[pk] in (System.Kind.GROUND_TRUTH, System.Kind.ATTENTION)]
    return special, [pk for pk in sorted(kinds) if pk not in special]


def _next_shift(item_id: int, n: int, now, prefer=None, used: Counter | None = None) -> int:
    """Rater slot k of an item gets cyclic shift k: the least-used shift among the item's live tasks,
    so a slot freed by a too-fast or rejected rating is refilled with the same shift. `prefer(slot)` (an
    adaptive study's choice tasks) orders the least-used slots, highest first. `used`: the live tasks' shifts
    when the caller has them (slot_state)."""
    if used is None:
        used = slot_state(item_id, now).used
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
    """Is there anything a new rater could rate? (A regular, non-gold item with fewer than ratings_per_item live
    tasks; every rater's study link asks, so plain SQL as item_order.)"""
    return bool(lookups.rows(f"SELECT 1 FROM studies_item i WHERE i.study_id = %s AND i.check_kind = '' AND i.is_gold = %s "
                      f"AND (SELECT COUNT(*) FROM raters_task t WHERE t.item_id = i.id AND {_IN_FLIGHT}) < %s LIMIT 1",
                      [study.pk, False, *_in_flight_params(clock.now()), study.ratings_per_item]))


# ---------------------------------------------------------------- the hand-out's statements
# A hand-out runs in every submission (the answer names the next task). Its statements are small, and Django's
# ORM spends about 1 ms of CPU building and reading each, more than the database spends running it
# (docs/load.md), so the hot ones below are written out: plain SQL that PostgreSQL and SQLite both run (the
# rater tests run on both). Table and column names are the models' (backend/raters/models.py,
# backend/studies/models.py).

# A task holds its item's slot while in flight: accepted, or pending and not past expires_at (task `t`).
_IN_FLIGHT = "(t.status = %s OR (t.status = %s AND (t.expires_at IS NULL OR t.expires_at > %s)))"


def _in_flight_params(now) -> list:
    return [ACCEPTED.value, PENDING.value, connection.ops.adapt_datetimefield_value(now)]


class TaskRow(NamedTuple):
    """What a hand-out needs of each task of the assignment (assignment_tasks)."""

    id: int
    item_id: int
    purpose: str
    position: int
    status: str
    check_source_id: int | None  # the item's, when it is an attention check


def lock_assignment(assignment_id: int) -> tuple[str, bool] | None:
    """(status, consented) of the assignment, read after taking its row lock: one decision at a time per rater
    (a double-clicked /next/ waits for the first). SQLite: BEGIN IMMEDIATE already holds the write lock."""
    lock = " FOR UPDATE" if connection.vendor == "postgresql" else ""
    rows = lookups.rows(f"SELECT status, consented_at FROM raters_assignment WHERE id = %s{lock}", [assignment_id])
    return (rows[0][0], rows[0][1] is not None) if rows else None


def assignment_tasks(assignment_id: int) -> list[TaskRow]:
    """The assignment's tasks by position, with their items' check sources: its pending task, how many it has
    and which items it must not get, in one query. Under the assignment's lock (a statement after the lock sees
    what the previous holder committed)."""
    return [TaskRow(*r) for r in lookups.rows(
        "SELECT t.id, t.item_id, t.purpose, t.position, t.status, i.check_source_id FROM raters_task t "
        "JOIN studies_item i ON i.id = t.item_id WHERE t.assignment_id = %s ORDER BY t.position", [assignment_id])]


def task_of(row: TaskRow, assignment: Assignment) -> Task:
    """The Task of a TaskRow without fetching it again; its other fields load when first read."""
    task = Task.from_db(connection.alias, ["id", "assignment_id", "item_id", "purpose", "position", "status"],
                        [row.id, assignment.pk, row.item_id, row.purpose, row.position, row.status])
    task.assignment = assignment
    return task


def blocked_ids(rows: list[TaskRow]) -> set[int]:
    """Items this rater must not get: seen ones and the sources of seen checks; the attention checks of these
    items (check_source in the set) are left out too, by the callers' queries."""
    return {r.item_id for r in rows} | {r.check_source_id for r in rows if r.check_source_id is not None}


class SlotState(NamedTuple):
    order: list[int]  # the item's shown candidates (ids, sorted; base_order shuffles them)
    used: Counter  # shifts of its live tasks
    live: int  # how many live tasks it has


def slot_state(item_id: int, now) -> SlotState:
    """An item's live tasks (their shifts) and its shown candidates, in one query. Run after the item's lock it
    is the recount: a statement's snapshot sees what the lock's previous holder committed."""
    rows = lookups.rows(f"SELECT 0, t.shift FROM raters_task t WHERE t.item_id = %s AND {_IN_FLIGHT} "
                 "UNION ALL SELECT 1, c.id FROM studies_candidate c WHERE c.item_id = %s AND c.merged_into_id IS NULL",
                 [item_id, *_in_flight_params(now), item_id])
    shifts = [v for kind, v in rows if kind == 0]
    return SlotState(sorted(v for kind, v in rows if kind == 1), Counter(shifts), len(shifts))


def create_next(assignment: Assignment, study: Study, now, rows: list[TaskRow] | None = None) -> Task | None:
    """The next rating or attention-check task of the assignment, or None when its work is done or the pool
    has nothing left for this rater. `rows`: assignment_tasks, read under the assignment's lock (the caller
    holds it). Raises SlotTaken when the item it locked proved full (the caller decides again)."""
    rows = assignment_tasks(assignment.pk) if rows is None else rows
    done, position = sum(1 for r in rows if r.purpose != Task.Purpose.QUIZ), len(rows)
    total, check_positions = plan(assignment)
    if done >= total:
        return None
    blocked = blocked_ids(rows)
    if done in check_positions:
        checks = (check_items(study).exclude(id__in=blocked).exclude(check_source_id__in=blocked)
                  .annotate(uses=Count("tasks")).values_list("id", "uses"))
        if checks:
            pk = min(checks, key=lambda c: (c[1], seeded_hash(study.seed, assignment.pk, c[0])))[0]
            return make_task(assignment, pk, Task.Purpose.ATTENTION, now, position)
    claimed = claim_slot(item_order(assignment, study, blocked, now), study.ratings_per_item, now)
    if claimed is None:
        return None
    return make_task(assignment, claimed[0], Task.Purpose.RATING, now, position, claimed[1])


def item_order(assignment: Assignment, study: Study, blocked: set[int], now) -> list[int]:
    """The one choice of which item a rater gets next: the open items this rater may see (ids), best first.
    Open: a regular, non-gold item with fewer than ratings_per_item live tasks (regular_items, in_flight)."""
    sql = ("SELECT i.id, COUNT(t.id) FROM studies_item i LEFT JOIN raters_task t ON t.item_id = i.id AND "
           f"{_IN_FLIGHT} WHERE i.study_id = %s AND i.check_kind = '' AND i.is_gold = %s")
    params = [*_in_flight_params(now), study.pk, False]
    if blocked:
        marks = ", ".join(["%s"] * len(blocked))
        sql += f" AND i.id NOT IN ({marks}) AND (i.check_source_id IS NULL OR i.check_source_id NOT IN ({marks}))"
        params += [*blocked, *blocked]
    open_items = lookups.rows(sql + " GROUP BY i.id HAVING COUNT(t.id) < %s", [*params, study.ratings_per_item])
    # Fewest accepted + in-flight ratings first; ties broken by a seeded per-rater hash, not by id. An adaptive
    # study with scores from a refit puts the items whose systems' intervals overlap most first
    # (backend/raters/adaptive.py); before its first refit the priorities are all 0.
    priority = adaptive.item_priorities(study, [pk for pk, _ in open_items])
    return [pk for pk, _ in sorted(open_items, key=lambda c: (-priority[c[0]], c[1],
                                                              seeded_hash(study.seed, assignment.pk, c[0])))]


class SlotTaken(Exception):
    """The item locked for this hand-out proved full: another rater took its last slot after the items were
    ranked. The caller rolls its transaction back, which releases the lock, and decides again."""


def claim_slot(ranked: list[int], k: int, now) -> tuple[int, SlotState] | None:
    """Lock the first item of `ranked` (ids, best first) that no other rater is claiming right now (SKIP
    LOCKED), or, when every one is, wait for the best; then recount its live tasks under the lock, which sees
    what the previous holder committed, and return (item id, its slot_state). Inside the caller's transaction.

    A request holds at most one item lock: an item found full raises SlotTaken instead of trying the next one
    under the same transaction, so two requests can never wait for each other's items (no deadlocks), and no
    savepoint is needed on the way that succeeds. SQLite has no row locks: there the transaction's BEGIN
    IMMEDIATE holds the database's write lock, and the recount alone decides."""
    if not ranked:
        return None
    pk = ranked[0]
    if connection.vendor == "postgresql":
        # NO KEY UPDATE: does not block the foreign-key checks of tasks inserted for other items.
        pk = next((pk for pk in ranked if lookups.rows("SELECT id FROM studies_item WHERE id = %s "
                                                 "FOR NO KEY UPDATE SKIP LOCKED", [pk])), None)
        if pk is None:  # every open item is being claimed: wait for the best one's holder
            pk = ranked[0]
            lookups.rows("SELECT id FROM studies_item WHERE id = %s FOR NO KEY UPDATE", [pk])
    state = slot_state(pk, now)
    if state.live >= k:
        raise SlotTaken
    return pk, state


def make_task(assignment: Assignment, item: Item | int, purpose: str, now, position: int | None = None,
              state: SlotState | None = None) -> Task:
    """`item`: the item or its id. `position`: the assignment's number of tasks so far, when the caller has
    counted them; `state`: the item's slot_state, when the caller has read it under the item's lock."""
    study = assignment.study
    item_id = getattr(item, "pk", item)
    state = slot_state(item_id, now) if state is None else state
    order = _seeded_order(state.order, study.seed, item_id)
    if answers.is_choice(study):
        return _make_choice_task(assignment, item_id, purpose, now, order, position, state)
    if purpose == Task.Purpose.QUIZ:
        shift = 0
        seeded_rng(study.seed, "quiz", assignment.pk, item_id).shuffle(order)
        expires = None  # the quiz holds no pool slot
    else:
        shift = _next_shift(item_id, len(order), now, used=state.used)
        order = shifted(order, shift)
        expires = now + timedelta(minutes=study.assignment_timeout_minutes)
    position = assignment.tasks.count() if position is None else position
    return lookups.insert_task(assignment=assignment, item_id=item_id, purpose=purpose, position=position,
                               shown_order=order, shift=shift, expires_at=expires)


def preview_order(study: Study, item: Item, purpose: str) -> list[int]:
    """The candidate ids the researchers' preview shows for an item: the first rater slot's."""
    order = base_order(item, study.seed)
    if not answers.is_choice(study):
        return order
    m = protocols.shown_per_task(study, len(order))
    if purpose == Task.Purpose.RATING:
        return choice_window(order, m, 0, (study.seed, "order", item.pk))
    anchors, others = _anchors(item.pk)
    return anchored_window(anchors, [pk for pk in order if pk in others], m, 0, (study.seed, "check", item.pk))


def _make_choice_task(assignment: Assignment, item_id: int, purpose: str, now, order: list[int],
                      position: int | None, state: SlotState) -> Task:
    """make_task for the pairwise and best-of-N protocols: which m candidates the task shows, and where."""
    study = assignment.study
    m = protocols.shown_per_task(study, len(order))
    expires = now + timedelta(minutes=study.assignment_timeout_minutes)
    if purpose == Task.Purpose.RATING:
        parts = (study.seed, "order", item_id)
        scores = adaptive.candidate_scores(study, order)  # empty unless adaptive and refitted
        prefer = (lambda slot: sum(scores[c] for c in choice_window(order, m, slot, parts))) if scores else None
        shift = _next_shift(item_id, choice_slots(len(order), m, study.ratings_per_item), now, prefer, state.used)
        shown = choice_window(order, m, shift, parts)
    else:  # a check shows its distractor and the ground truth; a quiz question its ground truth
        anchors, others = _anchors(item_id)
        others = [pk for pk in order if pk in others]
        if purpose == Task.Purpose.QUIZ:
            shift, expires = 0, None  # the quiz holds no pool slot
            seeded_rng(study.seed, "quiz", assignment.pk, item_id).shuffle(others)
            shown = anchored_window(anchors, others, m, 0, (study.seed, "quiz", assignment.pk, item_id))
        else:
            shift = _next_shift(item_id, max(m, study.ratings_per_item), now, used=state.used)
            shown = anchored_window(anchors, others, m, shift, (study.seed, "check", item_id))
    position = assignment.tasks.count() if position is None else position
    return lookups.insert_task(assignment=assignment, item_id=item_id, purpose=purpose, position=position,
                               shown_order=shown, shift=shift, expires_at=expires)


_expiry_lock = threading.Lock()
_last_expiry: dict[int, datetime] = {}


def expire_due(study: Study | int) -> int:
    """expire_tasks for one study, at most once per RATER_EXPIRY_INTERVAL seconds in this process.

    Rater requests call this. Nothing depends on it running at once: _IN_FLIGHT already treats a pending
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
