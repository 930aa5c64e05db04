"""Validation: rows and motions → an :class:`ImportPlan`. Checks every name, text and pairing against the
study and what it holds already, so the researcher sees every problem before anything is stored.
Reads the database, writes nothing."""
from __future__ import annotations

import difflib
from pathlib import Path

from django.conf import settings

from backend.studies import duplicates
from backend.studies.models import Candidate, Item, Study, System

from .plan import (
    GROUND_TRUTH_NAMES,
    ITEM_ID_RE,
    MAX_TEXT_CHARS,
    TABLE_COLUMNS,
    ImportPlan,
    NewCandidate,
    NewItem,
    Problem,
    existing_candidate_counts,
)
from .readers import read_motion, read_table, read_zip


class _Builder:
    """Accumulates one import: rows and motions are added in any order, cross-checks run in finish()."""

    def __init__(self, study: Study, filename: str):
        self.study = study
        self.caption = study.kind == Study.Kind.CAPTION_RANKING
        self.plan = ImportPlan(study=study, filename=filename)
        self.existing_items = {
            i.external_id: i for i in Item.objects.filter(study=study).regular().select_related("motion")
        }
        self.existing_pairs = set(
            Candidate.objects.filter(item__study=study).values_list("item__external_id", "system__name"))
        self.systems = dict(System.objects.values_list("name", "kind"))
        self.pair_where: dict[tuple[str, str], str] = {}
        self.description_where: dict[str, str] = {}

    def problem(self, where, message):
        self.plan.problems.append(Problem(where, message))

    # -- names --
    def _check_item_id(self, where, item_id) -> bool:
        if not item_id:
            self.problem(where, "item_id is empty")
            return False
        if not ITEM_ID_RE.match(item_id):
            self.problem(where, f"item_id “{item_id[:120]}” may only contain letters, digits, '_', '-' and '.' "
                                "(at most 100 characters)")
            return False
        return True

    def _system(self, where, name) -> bool:
        if not name:
            self.problem(where, "system is empty")
            return False
        if len(name) > 100:
            self.problem(where, f"system name is {len(name)} characters long; at most 100")
            return False
        if name in self.systems:
            kind = self.systems[name]
            if kind == System.Kind.ATTENTION:
                self.problem(where, f"system name “{name}” is reserved for attention-check distractors")
                return False
            self.plan.reused_systems.setdefault(name, kind)
        elif name not in self.plan.new_systems:
            gt = name.lower() in GROUND_TRUTH_NAMES
            self.plan.new_systems[name] = System.Kind.GROUND_TRUTH if gt else System.Kind.IMPORTED
        return True

    def system_kind(self, name):
        return self.plan.new_systems.get(name) or self.systems.get(name)

    # -- rows --
    def add_caption(self, where, item_id, system, caption):
        ok = self._check_item_id(where, item_id) & self._system(where, system)
        if not caption:
            self.problem(where, "empty caption")
            ok = False
        elif len(caption) > MAX_TEXT_CHARS:
            self.problem(where, f"caption is {len(caption)} characters long; at most {MAX_TEXT_CHARS}")
            ok = False
        if ok:
            self._add_candidate(NewCandidate(item_id=item_id, system=system, where=where, text=caption))

    def add_description(self, where, item_id, text):
        ok = self._check_item_id(where, item_id)
        if not text:
            self.problem(where, "empty text: a motion-ranking item needs its description")
            ok = False
        elif len(text) > MAX_TEXT_CHARS:
            self.problem(where, f"text is {len(text)} characters long; at most {MAX_TEXT_CHARS}")
            ok = False
        if not ok:
            return
        if item_id in self.description_where:
            self.problem(where, f"item “{item_id}” is listed twice (first at {self.description_where[item_id]})")
            return
        self.description_where[item_id] = where
        existing = self.existing_items.get(item_id)
        if existing is not None:
            if existing.text == text:
                self.plan.unchanged.append(f"{where}: item “{item_id}” exists already with this text")
            else:
                self.problem(where, f"item “{item_id}” exists already with a different description "
                                    f"(“{existing.text[:80]}”); items are not overwritten")
            return
        self.plan.items[item_id] = NewItem(external_id=item_id, where=where, text=text)

    def add_motion(self, where, filename, data: bytes):
        stem = Path(filename).name[: -len(".npy")]
        item_id, sep, system = stem.partition("__")
        if not self._check_item_id(where, item_id):
            return
        if sep and not system:
            self.problem(where, "file name ends in '__' without a system: name it <item_id>__<system>.npy")
            return
        if sep and self.caption:
            self.problem(where, "a system's candidate motion (<item_id>__<system>.npy) belongs to a motion-ranking "
                                "study; this caption-ranking study takes <item_id>.npy (the item's motion) and "
                                "captions as CSV/JSON")
            return
        clip, problems = read_motion(where, where, data)
        self.plan.problems.extend(problems)
        if clip is None:
            return
        if self.caption:
            existing = self.existing_items.get(item_id)
            if item_id in self.plan.items or item_id in self.plan.item_motions:
                first = self.plan.items[item_id].where if item_id in self.plan.items else self.plan.item_motions[item_id][0]
                self.problem(where, f"a second motion for item “{item_id}” (first: {first})")
            elif existing is not None and existing.motion_id:
                self.problem(where, f"item “{item_id}” already has a motion ({existing.motion}); "
                                    "items are not overwritten")
            elif existing is not None:
                self.plan.item_motions[item_id] = (where, clip)
            else:
                self.plan.items[item_id] = NewItem(external_id=item_id, where=where, motion=clip)
        else:
            system = system or "ground_truth"
            if self._system(where, system):
                self._add_candidate(NewCandidate(item_id=item_id, system=system, where=where, motion=clip))

    def _add_candidate(self, cand: NewCandidate):
        key = (cand.item_id, cand.system)
        if key in self.pair_where:
            self.problem(cand.where, f"duplicate of {self.pair_where[key]}: item “{cand.item_id}”, "
                                     f"system “{cand.system}” appears twice")
            return
        if key in self.existing_pairs:
            self.problem(cand.where, f"item “{cand.item_id}” already has a candidate from system "
                                     f"“{cand.system}” (imported earlier); candidates are not overwritten")
            return
        self.pair_where[key] = cand.where
        self.plan.candidates.append(cand)

    # -- cross-checks --
    def finish(self) -> ImportPlan:
        plan = self.plan
        known = set(self.existing_items) | set(plan.items)
        hint_first = ("import its motion (<item_id>.npy) first or put it in the same zip" if self.caption
                      else "import its description (item_id,text) first or put it in the same zip")
        kept = []
        for c in plan.candidates:
            if c.item_id not in known:
                close = _close_id(c.item_id, known)
                guess = f" (did you mean “{close[0]}”?)" if close else ""
                self.problem(c.where, f"unknown item “{c.item_id}”{guess}: {hint_first}")
            else:
                kept.append(c)
        existing_counts = existing_candidate_counts(self.study)
        gt_existing = {}
        for ext, name in Candidate.objects.filter(
                item__study=self.study, system__kind=System.Kind.GROUND_TRUTH).values_list(
                "item__external_id", "system__name"):
            gt_existing.setdefault(ext, []).append(name)
        per_item: dict[str, list[NewCandidate]] = {}
        for c in kept:
            per_item.setdefault(c.item_id, []).append(c)
        n = self.study.candidates_per_item
        for item_id, cands in per_item.items():
            total = existing_counts.get(item_id, 0) + len(cands)
            if total > n:
                self.problem(cands[-1].where, f"item “{item_id}” would have {total} candidates, but the study shows "
                                              f"{n} per item: raise “candidates per item” or leave a system out")
            gts = gt_existing.get(item_id, []) + [c.system for c in cands
                                                  if self.system_kind(c.system) == System.Kind.GROUND_TRUTH]
            if len(gts) > 1:
                self.problem(cands[-1].where, f"item “{item_id}” would have {len(gts)} ground-truth candidates "
                                              f"({', '.join(gts)}); keep one")
        plan.duplicates = duplicates.planned_groups(self.study, {
            item_id: [duplicates.Entry(key=duplicates.content_key(self.study.kind, c.text,
                                                                  c.motion.sha256 if c.motion else None),
                                       system=c.system, system_kind=self.system_kind(c.system), order=(1, k),
                                       label=c.text if self.caption else f"motion from {c.where}")
                      for k, c in enumerate(cands)]
            for item_id, cands in per_item.items()})
        # Systems only referenced by rows that failed are not created.
        used = {c.system for c in kept}
        plan.new_systems = {k: v for k, v in plan.new_systems.items() if k in used}
        plan.reused_systems = {k: v for k, v in plan.reused_systems.items() if k in used}
        if plan.is_empty and not plan.problems:
            self.problem(plan.filename, "nothing to import: the file has no rows or motions")
        return plan


def _close_id(item_id: str, known: set[str]) -> list[str]:
    """A likely intended id: the same number with its zero padding (21 → 000021), else the closest spelling."""
    same_number = sorted(k for k in known if k.lstrip("0") == item_id.lstrip("0"))
    return same_number[:1] or difflib.get_close_matches(item_id, sorted(known), n=1)



def _add_table(builder: _Builder, where: str, name: str, data: bytes):
    label = "caption" if builder.caption else "description"
    rows, problems = read_table(where, name, data, TABLE_COLUMNS[builder.study.kind], label)
    builder.plan.problems.extend(problems)
    for row_where, row in rows:
        if builder.caption:
            builder.add_caption(row_where, row["item_id"], row["system"], row["caption"])
        else:
            builder.add_description(row_where, row["item_id"], row["text"])


def build_plan(study: Study, filename: str, data: bytes) -> ImportPlan:
    """Read one upload and check it into a plan. Reads the database, writes nothing."""
    builder = _Builder(study, filename)
    name = Path(filename).name or "upload"
    suffix = Path(name).suffix.lower()
    if len(data) > settings.MAX_UPLOAD_BYTES:
        builder.problem(name, f"{len(data) / 2**20:.1f} MiB; uploads are limited to "
                              f"{settings.MAX_UPLOAD_BYTES / 2**20:.1f} MiB")
        return builder.plan
    if suffix in (".csv", ".json"):
        _add_table(builder, name, name, data)
    elif suffix == ".npy":
        builder.add_motion(name, name, data)
    elif suffix == ".zip":
        motions, tables, problems = read_zip(name, data, builder.caption)
        builder.plan.problems.extend(problems)
        for m in motions:  # motions first: the tables' rows may refer to the items they create
            builder.add_motion(m.where, m.name, m.data)
        for t in tables:
            _add_table(builder, t.where, t.name, t.data)
    else:
        builder.problem(name, f"unsupported file type “{suffix or name}”: upload .csv, .json, .npy or .zip")
        return builder.plan
    return builder.finish()
