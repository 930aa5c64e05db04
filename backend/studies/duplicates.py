"""Identical candidates of one item: found at import, after generation and at Publish, merged so raters see one.

Two candidates of an item are identical when their captions are the same after `normalise_caption` (caption
ranking), or their motions have the same `MotionClip.sha256` (motion ranking: the same joints, byte for byte).

By default (`Study.keep_duplicate_candidates` off) identical candidates are *merged*: the representative (the
ground truth if one of them is, else the one stored first) stays, the others point at it with
`Candidate.merged_into`. Raters are shown only candidates that are not merged (backend.raters.pool.base_order),
and the results credit the representative's rank to every system of the group, as a tie
(backend/results/loading.py, docs/results.md "Merged candidates"). Every system keeps its own Candidate row, so
"which items lack this system's candidate" and the candidate counts per item are unchanged.

With the setting on, identical candidates stay apart and raters see the same caption twice; Publish then lists
them instead of refusing. Merges change only before a study goes live: what a live study shows never changes.
"""
from __future__ import annotations

import unicodedata
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field

from django.db import transaction
from django.db.models import QuerySet

from backend.studies.models import Candidate, Item, Study, System, regular_items_q
from backend.studies.ordering import natural_key

FROZEN = (Study.Status.LIVE, Study.Status.CLOSED)


def normalise_caption(text: str | None) -> str:
    """The one rule for "the same caption": Unicode NFKC, case folded, runs of whitespace as one space, and no
    punctuation or spaces at the end. "A person  walks." == "a person walks" == "a person walks!"; words,
    their order and punctuation inside the caption still count ("walks, then runs" != "walks then runs")."""
    t = " ".join(unicodedata.normalize("NFKC", text or "").split()).casefold()
    end = len(t)
    while end and (t[end - 1].isspace() or unicodedata.category(t[end - 1]).startswith("P")):
        end -= 1
    return t[:end]


def content_key(kind: str, text: str | None, motion_sha256: str | None):
    """What makes two candidates of an item identical for a study of `kind`; None: never identical to anything
    (a candidate without its caption or motion is a problem of its own)."""
    if kind == Study.Kind.CAPTION_RANKING:
        norm = normalise_caption(text)
        return ("caption", norm) if norm else None
    return ("motion", motion_sha256) if motion_sha256 else None


def _is_gt(kind) -> bool:
    return kind == System.Kind.GROUND_TRUTH


@dataclass
class Entry:
    """One candidate as the duplicate search sees it (stored, or only planned by an import)."""

    key: object
    system: str
    system_kind: str
    order: tuple  # stored candidates by id first, then planned ones in file order
    label: str = ""  # the caption, or a short description of the motion
    pk: int | None = None
    merged_into: int | None = None


def groups_of(entries: Iterable[Entry]) -> list[list[Entry]]:
    """Groups of two or more identical entries, each representative first (ground truth, then the earliest)."""
    by_key = defaultdict(list)
    for e in entries:
        if e.key is not None:
            by_key[e.key].append(e)
    out = []
    for group in by_key.values():
        if len(group) > 1:
            out.append(sorted(group, key=lambda e: (0 if _is_gt(e.system_kind) else 1, e.order)))
    return sorted(out, key=lambda g: g[0].order)


def _entries(study: Study, item_ids=None) -> dict[int, list[Entry]]:
    """The stored candidates of the study's regular items (or of `item_ids`), as entries per item id."""
    qs = Candidate.objects.filter(regular_items_q("item__"), item__study=study)
    if item_ids is not None:
        qs = qs.filter(item_id__in=list(item_ids))
    rows = qs.order_by("id").values_list("id", "item_id", "system__name", "system__kind", "text", "motion__sha256",
                                         "motion__n_frames", "merged_into_id")
    out: dict[int, list[Entry]] = defaultdict(list)
    for pk, item_id, system, kind, text, sha, frames, merged in rows:
        label = text if study.kind == Study.Kind.CAPTION_RANKING else (f"motion of {frames} frames, sha256 {sha[:12]}…"
                                                                       if sha else "")
        out[item_id].append(Entry(key=content_key(study.kind, text, sha), system=system, system_kind=kind,
                                  order=(0, pk), label=label, pk=pk, merged_into=merged))
    return out


def _item_ids(items) -> list[int]:
    if isinstance(items, Item):
        return [items.pk]
    if isinstance(items, int):
        return [items]
    if isinstance(items, QuerySet):
        return list(items.values_list("pk", flat=True))
    return [i.pk if isinstance(i, Item) else int(i) for i in items]


def merge_duplicates(items) -> int:
    """Merge the identical candidates of `items` (an Item, an item id, or an iterable / QuerySet of either) as the
    study's setting says, and return how many candidates were newly merged.

    Call it after storing candidates, inside the storing transaction: it locks the items' rows, so two stores of
    one item (two systems' batches at once) see each other's candidates and the second one merges. Idempotent.
    Does nothing for studies that keep identical candidates apart, for live or closed studies (what raters see
    must not change under them), and for attention-check items."""
    ids = _item_ids(items)
    if not ids:
        return 0
    merged = 0
    with transaction.atomic():
        locked = list(Item.objects.select_for_update(of=("self",)).filter(pk__in=ids).regular()
                      .select_related("study").order_by("pk"))
        by_study = defaultdict(list)
        for item in locked:
            if item.study.status not in FROZEN and not item.study.keep_duplicate_candidates:
                by_study[item.study_id].append(item)
        for group_items in by_study.values():
            study = group_items[0].study
            merged += _sync(_entries(study, [i.pk for i in group_items]), merge=True)
    return merged


def unmerge(items) -> int:
    """Show every candidate of `items` again (keep identical candidates apart); returns how many changed.
    Refuses nothing but leaves live and closed studies alone."""
    ids = _item_ids(items)
    return (Candidate.objects.filter(item_id__in=ids, merged_into__isnull=False)
            .exclude(item__study__status__in=FROZEN).update(merged_into=None))


def apply_setting(study: Study) -> int:
    """Bring a draft or ready study in line with its keep_duplicate_candidates setting (after it changed):
    merge every item's identical candidates, or show them all. Returns the candidates changed."""
    if study.status in FROZEN:
        return 0
    items = Item.objects.filter(study=study).regular()
    if study.keep_duplicate_candidates:
        return unmerge(items)
    return merge_duplicates(items)


def _sync(entries: dict[int, list[Entry]], merge: bool) -> int:
    """Set merged_into on the entries' candidates: group members point at their representative, the rest at
    nothing. Returns how many candidates became merged (or changed representative)."""
    changed = []
    newly = 0
    for cands in entries.values():
        want = {e.pk: None for e in cands}
        if merge:
            for group in groups_of(cands):
                for e in group[1:]:
                    want[e.pk] = group[0].pk
        for e in cands:
            if e.merged_into != want[e.pk]:
                changed.append(Candidate(pk=e.pk, merged_into_id=want[e.pk]))
                newly += want[e.pk] is not None
    if changed:
        Candidate.objects.bulk_update(changed, ["merged_into"], batch_size=500)
    return newly


# ---------------------------------------------------------------- what the researcher is told

@dataclass
class ItemDuplicates:
    """One item's identical candidates: `shown` is what raters see (merged) or the first of them (kept apart)."""

    item: str
    label: str
    systems: list[str] = field(default_factory=list)

    def __str__(self):
        return f"{self.item}: “{self.label}” from {_and(self.systems)}"


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def report(study: Study) -> dict:
    """{"merged": [...], "shown_twice": [...]} for the study's regular items, in natural item order.
    merged: items whose identical candidates are shown once (every system credited); shown_twice: items that
    would show identical candidates side by side (merging is off for the study, or has not run on them yet)."""
    ext = dict(Item.objects.filter(study=study).regular().values_list("pk", "external_id"))
    merged, twice = [], []
    for item_id, cands in _entries(study).items():
        by_pk = {e.pk: e for e in cands}
        heads = defaultdict(list)
        for e in cands:
            if e.merged_into is not None and e.merged_into in by_pk:
                heads[e.merged_into].append(e)
        for head_pk, members in sorted(heads.items()):
            head = by_pk[head_pk]
            merged.append(ItemDuplicates(ext[item_id], head.label, [head.system] + [m.system for m in members]))
        shown = [e for e in cands if e.merged_into is None or e.merged_into not in by_pk]
        for group in groups_of(shown):
            twice.append(ItemDuplicates(ext[item_id], group[0].label, [e.system for e in group]))
    def key(d):
        return natural_key(d.item)

    return {"merged": sorted(merged, key=key), "shown_twice": sorted(twice, key=key)}


def planned_groups(study: Study, planned: dict[str, list[Entry]]) -> list[ItemDuplicates]:
    """Identical candidates an import would leave in its items: `planned` maps item external ids to the entries
    the import adds; they are compared with each other and with what the item holds already."""
    if not planned:
        return []
    items = dict(Item.objects.filter(study=study, external_id__in=list(planned)).regular()
                 .values_list("external_id", "pk"))
    stored = _entries(study, list(items.values())) if items else {}
    out = []
    for ext_id, new in planned.items():
        old = [e for e in stored.get(items.get(ext_id), []) if e.merged_into is None]
        for group in groups_of(old + new):
            if any(e.pk is None for e in group):
                out.append(ItemDuplicates(ext_id, group[0].label, [e.system for e in group]))
    return sorted(out, key=lambda d: natural_key(d.item))
