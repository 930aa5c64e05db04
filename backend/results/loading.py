"""From the database to the aggregation library: which work counts, and the compact arrays.

Only rating tasks with status "accepted" on regular items (not attention checks) enter the results.
(The researcher's review sets rejected or returned work to "rejected_by_researcher" task by task, and
approving a task again restores "accepted", so the task status alone decides.) Everything else is counted
so the page can say what was excluded and why.

Merged candidates (backend/studies/duplicates.py): a candidate raters saw once for several systems puts
all of them in its place, as a tie (RankingData.ties): its own system first, then those of the candidates
merged into it, by system order.
"""
from __future__ import annotations

import hashlib
import json
from collections import Counter, defaultdict
from dataclasses import dataclass, field

import numpy as np

from backend.raters.models import Assignment, Task
from backend.studies.models import Candidate, Item, Study, System

from .aggregation import RankingData
from .aggregation.summary import VERSION
from .models import MetricScore

KIND_ORDER = {System.Kind.GROUND_TRUTH: 0, System.Kind.BUILTIN: 1, System.Kind.IMPORTED: 2, System.Kind.ATTENTION: 3}
EXCLUDED_STATUSES = [
    (Task.Status.REJECTED_TOO_FAST, "rejected: too fast"),
    (Task.Status.FAILED_ATTENTION, "failed attention check"),
    (Task.Status.REJECTED_BY_RESEARCHER, "rejected by researcher"),
    (Task.Status.ABANDONED, "abandoned"),
]


@dataclass
class StudyData:
    study: Study
    systems: list            # System objects, index = system index in the arrays
    items: list              # regular Item objects, index = item index
    raters: list             # Rater objects, index = rater index
    assignments: list        # Assignment per rater index
    data: RankingData
    task_ids: list           # accepted task id per ranking row
    status_counts: dict      # rating tasks on regular items by status
    attention: dict          # rater index -> {"passed": n, "failed": n, "pending": n}
    per_rater_status: dict   # rater index -> Counter of rating-task statuses
    metrics: list            # [{name, higher_is_better, item (n_items, n), system (n,) or None, n_values}]
    fingerprint: str = ""
    params: dict = field(default_factory=dict)
    # Per accepted row, for the protocols beyond the ranking (backend/results/protocols.py): the task's stored
    # answer and shown candidate ids; and every candidate's systems (merged ones: all of them) and system index.
    answers: list = field(default_factory=list)
    shown_ids: list = field(default_factory=list)
    groups: dict = field(default_factory=dict)
    cand_sys: dict = field(default_factory=dict)
    twins: list = field(default_factory=list)  # StudyData of the protocol twins (mixed designs), when loaded

    @property
    def n_accepted(self) -> int:
        return self.data.m

    @property
    def n_excluded(self) -> int:
        return sum(self.status_counts.get(s, 0) for s, _ in EXCLUDED_STATUSES)


def system_order(systems):
    return sorted(systems, key=lambda s: (KIND_ORDER.get(s.kind, 9), s.name.lower()))


def _seconds(a, b):
    if a and b:
        return (b - a).total_seconds()
    return float("nan")


def twin_studies(study: Study) -> list:
    """The protocol twins of a mixed design: the study's compare_with and the studies that name it."""
    out = [study.compare_with] if study.compare_with_id else []
    return out + [s for s in Study.objects.filter(compare_with=study).exclude(pk=study.pk).order_by("id") if s not in out]


def load_study(study: Study, params: dict | None = None, with_twins: bool = True) -> StudyData:
    """The study's accepted rows; with its protocol twins' data (mixed designs) beside, whose changes change
    this study's fingerprint too."""
    params = dict(params or {})
    items = list(Item.objects.filter(study=study).regular().order_by("id"))
    item_index = {it.id: k for k, it in enumerate(items)}
    cand_rows = list(Candidate.objects.filter(item__study=study).values_list("id", "system_id", "item_id",
                                                                             "merged_into_id"))
    regular_systems = {sid for _, sid, iid, _ in cand_rows if iid in item_index}
    systems = system_order(System.objects.filter(id__in=regular_systems).exclude(kind=System.Kind.ATTENTION))
    sys_index = {s.id: k for k, s in enumerate(systems)}
    cand_sys = {cid: sys_index.get(sid, -1) for cid, sid, _, _ in cand_rows}
    merged = candidate_groups([(cid, cand_sys[cid], into) for cid, _, _, into in cand_rows])

    assignments = list(Assignment.objects.filter(study=study).select_related("rater").order_by("id"))
    raters = [a.rater for a in assignments]
    rater_of_assignment = {a.id: k for k, a in enumerate(assignments)}

    tasks = Task.objects.filter(assignment__study=study).order_by("id").values_list(
        "id", "assignment_id", "item_id", "purpose", "status", "shown_order", "ranking", "ranked_candidates",
        "first_served_at", "submitted_at", "answer")
    status_counts: Counter = Counter()
    per_rater: dict = defaultdict(Counter)
    attention: dict = defaultdict(lambda: {"passed": 0, "failed": 0, "pending": 0})
    review = {a.id: a.review for a in assignments}
    rows, raters_col, items_col, shown_col, secs, task_ids = [], [], [], [], [], []
    fp = hashlib.sha256()
    fp.update(json.dumps(sorted([c, g] for c, g in merged.items() if len(g) > 1)).encode())
    ties_col, answers_col, shown_ids = [], [], []
    fp.update(json.dumps([study.protocol, study.criteria, study.compare_with_id]).encode())
    for (tid, aid, iid, purpose, status, shown, ranking, ranked, t0, t1, answer) in tasks:
        r = rater_of_assignment[aid]
        fp.update(json.dumps([tid, status, purpose, review[aid], ranked, ranking, shown, answer]).encode())
        if purpose == Task.Purpose.ATTENTION or (purpose == Task.Purpose.RATING and iid not in item_index):
            if status == Task.Status.ACCEPTED:
                attention[r]["passed"] += 1
            elif status == Task.Status.FAILED_ATTENTION:
                attention[r]["failed"] += 1
            elif status == Task.Status.PENDING:
                attention[r]["pending"] += 1
            continue
        if purpose != Task.Purpose.RATING:
            continue
        status_counts[status] += 1
        per_rater[r][status] += 1
        if status != Task.Status.ACCEPTED:
            continue
        if ranked is None and ranking is not None and shown is not None:
            ranked = [shown[i] for i in ranking if 0 <= i < len(shown)]
        sys_ranked, tied = ranked_with_ties(ranked or [], merged, cand_sys)
        rows.append(sys_ranked)
        ties_col.append(tied)
        shown_col.append([s for s in (cand_sys.get(c, -1) for c in (shown or [])) if s >= 0])
        raters_col.append(r)
        items_col.append(item_index[iid])
        secs.append(_seconds(t0, t1))
        task_ids.append(tid)
        answers_col.append(answer)
        shown_ids.append(list(shown or []))

    n = max(len(systems), 1)
    m = len(rows)
    width = max([len(x) for x in rows] + [1])
    arr = np.full((m, width), -1, dtype=np.int64)
    ties = np.zeros((m, width), dtype=bool)
    for k, x in enumerate(rows):
        arr[k, : len(x)] = x
        ties[k, : len(x)] = ties_col[k]
    swidth = max([len(x) for x in shown_col] + [1])
    sh = np.full((m, swidth), -1, dtype=np.int64)
    for k, x in enumerate(shown_col):
        sh[k, : len(x)] = x
    data = RankingData(rankings=arr, raters=np.asarray(raters_col, dtype=np.int64),
                       items=np.asarray(items_col, dtype=np.int64), n_systems=n, n_raters=len(raters),
                       n_items=len(items), shown=sh, seconds=np.asarray(secs, dtype=float),
                       ties=ties if ties.any() else None)

    metrics = _load_metrics(study, item_index, sys_index, len(items), n, fp)
    fp.update(json.dumps({"systems": [(s.id, s.name, s.kind) for s in systems], "params": params,
                          "version": VERSION, "items": len(items)}, sort_keys=True).encode())
    twins = [load_study(t, params, with_twins=False) for t in twin_studies(study)] if with_twins else []
    for t in twins:
        fp.update(t.fingerprint.encode())
    return StudyData(study=study, systems=systems, items=items, raters=raters, assignments=assignments, data=data,
                     task_ids=task_ids, status_counts=dict(status_counts), attention=dict(attention),
                     per_rater_status={k: dict(v) for k, v in per_rater.items()}, metrics=metrics,
                     fingerprint=fp.hexdigest(), params=params, answers=answers_col, shown_ids=shown_ids,
                     groups=merged, cand_sys=cand_sys, twins=twins)


def candidate_groups(cands) -> dict:
    """{candidate id: [system index, ...]} from (id, system index, merged_into id) rows: each candidate's own
    system, then those of the candidates merged into it (sorted). Systems outside the results (-1) are dropped."""
    groups = {cid: [s] if s >= 0 else [] for cid, s, _ in cands}
    extra: dict = defaultdict(list)
    for cid, s, into in cands:
        if into is not None and into in groups and s >= 0:
            extra[into].append(s)
    for cid, more in extra.items():
        groups[cid] = groups[cid] + sorted(set(more) - set(groups[cid]))
    return groups


def ranked_with_ties(ranked, groups: dict, cand_sys: dict) -> tuple[list[int], list[bool]]:
    """Ranked candidate ids → (system indices best-first, tie flags): a merged candidate's systems share its
    place. A task that listed a merged candidate itself (a legacy import that showed both) ranks it where it
    was put, not in the tie."""
    out, tied, seen = [], [], set()
    listed = {cand_sys.get(c, -1) for c in ranked}
    for c in ranked:
        own = cand_sys.get(c, -1)
        members = [s for s in groups.get(c, [own]) if s >= 0 and s not in seen and (s == own or s not in listed)]
        for k, s in enumerate(members):
            out.append(s)
            tied.append(k > 0)
            seen.add(s)
    return out, tied


def _load_metrics(study, item_index, sys_index, n_items, n, fp):
    by_metric: dict = {}
    for ms in MetricScore.objects.filter(study=study).order_by("id").values_list(
            "metric", "item_id", "system_id", "value", "higher_is_better"):
        fp.update(json.dumps(ms).encode())
        name, iid, sid, value, hib = ms
        if sid not in sys_index:
            continue
        entry = by_metric.setdefault(name, {"name": name, "higher_is_better": hib,
                                            "item": np.full((n_items, n), np.nan), "system": np.full(n, np.nan),
                                            "n_values": 0})
        entry["higher_is_better"] = hib
        if iid is None:
            entry["system"][sys_index[sid]] = value
        elif iid in item_index:
            entry["item"][item_index[iid], sys_index[sid]] = value
        else:
            continue
        entry["n_values"] += 1
    out = []
    for e in by_metric.values():
        if not np.isfinite(e["system"]).any():
            e["system"] = None
        out.append(e)
    return out
