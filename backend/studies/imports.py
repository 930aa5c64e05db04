"""Imports with a preview step: an upload is parsed into an :class:`ImportPlan` (nothing is stored), the
researcher sees exactly what the plan creates and every problem, and only a confirmed plan without
problems is applied, in one transaction.

Accepted files (DESIGN.md §4):

* caption ranking — items are motions, candidates are captions:
  ``<item_id>.npy`` creates the item with its motion; ``.csv``/``.json`` rows ``item_id, system, caption``
  add captions to items that exist already or are created by the same import (a ``.zip`` may carry both).
* motion ranking — items are descriptions, candidates are motions:
  ``.csv``/``.json`` rows ``item_id, text`` create the items; ``<item_id>__<system>.npy`` adds a system's
  motion; ``<item_id>.npy`` is the item's ground-truth motion (the candidate of system ``ground_truth``).

Motions are ``(T, 22, 3)`` joint positions (or KIT's 21 joints) or ``(T, 263)`` HumanML3D features (251
for KIT), validated and converted by the motion core (``worker.motion``).
"""
from __future__ import annotations

import csv
import difflib
import hashlib
import io
import json
import re
import secrets
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from django.conf import settings
from django.core.files.base import ContentFile
from django.db import IntegrityError, transaction

from backend.studies.models import Candidate, Item, MotionClip, Study, System

MAX_TEXT_CHARS = 2000
MAX_ZIP_MEMBERS = 20000
ITEM_ID_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,100}$")
GROUND_TRUTH_NAMES = {"ground_truth", "human"}
TABLE_COLUMNS = {
    Study.Kind.CAPTION_RANKING: ["item_id", "system", "caption"],
    Study.Kind.MOTION_RANKING: ["item_id", "text"],
}
STAGING_MAX_AGE_S = 3600


def max_unpacked_bytes() -> int:
    """A zip may unpack to at most this many bytes in all (zip-bomb guard)."""
    return settings.MAX_UNPACKED_BYTES or 4 * settings.MAX_UPLOAD_BYTES


@dataclass
class Problem:
    where: str
    message: str

    def __str__(self):
        return f"{self.where}: {self.message}" if self.where else self.message


@dataclass
class Clip:
    """A validated motion, ready to store: joints (T, J, 3) float32 in metres."""

    source: str
    joints: np.ndarray
    skeleton: str
    fps: float
    input_format: str  # "joints" or "features"
    features: np.ndarray | None = None
    _npy: bytes | None = field(default=None, repr=False)

    @property
    def n_frames(self) -> int:
        return int(self.joints.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.joints.shape[1])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    @property
    def npy_bytes(self) -> bytes:
        if self._npy is None:
            buf = io.BytesIO()
            np.save(buf, np.ascontiguousarray(self.joints, dtype=np.float32), allow_pickle=False)
            self._npy = buf.getvalue()
        return self._npy

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.npy_bytes).hexdigest()

    def describe(self) -> str:
        src = "joints" if self.input_format == "joints" else f"{self.features.shape[1]}-dim features → joints"
        return f"{self.n_frames} frames × {self.n_joints} joints, {self.duration_s:.1f} s at {self.fps:g} fps ({src})"


@dataclass
class NewItem:
    external_id: str
    where: str
    text: str = ""
    motion: Clip | None = None


@dataclass
class NewCandidate:
    item_id: str
    system: str
    where: str
    text: str = ""
    motion: Clip | None = None


@dataclass
class ImportPlan:
    study: Study
    filename: str
    items: dict[str, NewItem] = field(default_factory=dict)
    # Motions for items that exist already but have none (caption ranking).
    item_motions: dict[str, tuple[str, Clip]] = field(default_factory=dict)
    candidates: list[NewCandidate] = field(default_factory=list)
    new_systems: dict[str, str] = field(default_factory=dict)  # name -> kind
    reused_systems: dict[str, str] = field(default_factory=dict)  # name -> kind
    unchanged: list[str] = field(default_factory=list)  # notes: rows that match what is stored already
    problems: list[Problem] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def is_empty(self) -> bool:
        return not (self.items or self.item_motions or self.candidates)

    def counts(self) -> dict:
        clips = sum(1 for i in self.items.values() if i.motion) + len(self.item_motions)
        clips += sum(1 for c in self.candidates if c.motion)
        return {"items": len(self.items), "candidates": len(self.candidates), "systems": len(self.new_systems),
                "clips": clips, "item_motions": len(self.item_motions)}

    def candidates_after(self) -> list[dict]:
        """Per touched item: how many candidates it will have, against the study's candidates per item."""
        existing = _existing_candidate_counts(self.study)
        touched: dict[str, int] = {}
        for c in self.candidates:
            touched[c.item_id] = touched.get(c.item_id, 0) + 1
        n = self.study.candidates_per_item
        return [{"item_id": i, "before": existing.get(i, 0), "after": existing.get(i, 0) + k, "wanted": n}
                for i, k in sorted(touched.items())]

    def digest(self) -> str:
        """Fingerprint of what the plan creates: a confirm applies a plan only if it matches the preview."""
        doc = {
            "items": [(i.external_id, i.text, i.motion.sha256 if i.motion else None) for i in self.items.values()],
            "item_motions": sorted((k, c.sha256) for k, (_, c) in self.item_motions.items()),
            "candidates": [(c.item_id, c.system, c.text, c.motion.sha256 if c.motion else None)
                           for c in self.candidates],
            "systems": sorted(self.new_systems.items()),
        }
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _existing_candidate_counts(study) -> dict[str, int]:
    counts: dict[str, int] = {}
    for ext in Candidate.objects.filter(item__study=study).values_list("item__external_id", flat=True):
        counts[ext] = counts.get(ext, 0) + 1
    return counts


# --- parsing ---------------------------------------------------------------------------------------------
class _Builder:
    """Accumulates one import: rows and motions are added in any order, cross-checks run in finish()."""

    def __init__(self, study: Study, filename: str):
        self.study = study
        self.caption = study.kind == Study.Kind.CAPTION_RANKING
        self.plan = ImportPlan(study=study, filename=filename)
        self.existing_items = {
            i.external_id: i for i in Item.objects.filter(study=study, check_kind="").select_related("motion")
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
        clip = load_motion(where, where, data, self.problem)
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
        existing_counts = _existing_candidate_counts(self.study)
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


def load_motion(where, source, data: bytes, problem) -> Clip | None:
    """Validate one .npy upload with the motion core; joints (T,J,3) or features (T,D) → a Clip."""
    try:
        from worker.motion.features import features_to_joints
        from worker.motion.io import MotionFormatError, load_array, validate_features, validate_joints
    except ImportError as exc:  # the motion core is a separate part of the tree; say so plainly
        problem(where, f"motion imports need the motion core (worker.motion), which is not installed: {exc}")
        return None
    limit = settings.MAX_UPLOAD_BYTES
    if len(data) > limit:
        problem(where, f"{len(data) / 2**20:.1f} MiB; a motion file may have at most {limit / 2**20:.1f} MiB")
        return None
    try:
        arr = load_array(data, max_bytes=limit)
        if arr.ndim == 3 or (arr.ndim == 2 and arr.shape[1] in (66, 63)):
            joints, skeleton = validate_joints(arr)
            return Clip(source=source, joints=joints, skeleton=skeleton.name, fps=skeleton.fps,
                        input_format="joints")
        if arr.ndim == 2:
            feats, skeleton = validate_features(arr)
            try:
                joints, _ = validate_joints(features_to_joints(feats, skeleton))
            except MotionFormatError as exc:
                problem(where, f"the features do not decode to a usable motion: {exc.problem}")
                return None
            return Clip(source=source, joints=joints, skeleton=skeleton.name, fps=skeleton.fps,
                        input_format="features", features=feats)
        problem(where, f"array of shape {tuple(arr.shape)}: expected joints (T, 22, 3) or HumanML3D features (T, 263)")
    except MotionFormatError as exc:
        problem(where, exc.problem)
    return None


def _decode_text(where, data: bytes, problem) -> str | None:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        problem(where, f"not UTF-8 text: byte 0x{data[exc.start]:02x} on line {line}. Save the file as UTF-8 "
                       "(“CSV UTF-8” in spreadsheet programs)")
        return None
    if "\x00" in text:
        problem(where, "contains NUL bytes: this is not a text file")
        return None
    return text


def _header_problem(columns, wanted, kind_label) -> str | None:
    missing = [c for c in wanted if c not in columns]
    unknown = [c for c in columns if c not in wanted]
    dupes = sorted({c for c in columns if columns.count(c) > 1})
    if not (missing or unknown or dupes):
        return None
    parts = []
    if missing:
        parts.append("missing column" + ("s " if len(missing) > 1 else " ") + ", ".join(missing))
    if unknown:
        parts.append("unknown column" + ("s " if len(unknown) > 1 else " ") + ", ".join(c or "(empty)" for c in unknown))
    if dupes:
        parts.append("repeated column" + ("s " if len(dupes) > 1 else " ") + ", ".join(dupes))
    return f"{'; '.join(parts)}. A {kind_label} table has the header: {','.join(wanted)}"


def read_csv(name, data: bytes, wanted: list[str], kind_label: str, problem) -> list[tuple[str, dict]]:
    text = _decode_text(name, data, problem)
    if text is None:
        return []
    if not text.strip():
        problem(name, "the file is empty")
        return []
    reader = csv.reader(io.StringIO(text, newline=""))
    rows = []
    try:
        header = [h.strip().lower() for h in next(reader)]
        msg = _header_problem(header, wanted, kind_label)
        if msg:
            problem(f"{name} row 1", msg)
            return []
        for number, row in enumerate(reader, start=2):
            where = f"{name} row {number}"
            if not any(cell.strip() for cell in row):
                continue
            if len(row) != len(header):
                extra = " (a caption that contains a comma must be in double quotes)" if len(row) > len(header) else ""
                problem(where, f"{len(row)} fields, but the header has {len(header)}{extra}")
                continue
            rows.append((where, {h: cell.strip() for h, cell in zip(header, row)}))
    except csv.Error as exc:
        problem(f"{name} row {reader.line_num}", f"malformed CSV: {exc}")
        return []
    return rows


def read_json(name, data: bytes, wanted: list[str], kind_label: str, problem) -> list[tuple[str, dict]]:
    text = _decode_text(name, data, problem)
    if text is None:
        return []
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        problem(name, f"not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}")
        return []
    if not isinstance(doc, list):
        problem(name, f"expected a JSON array of objects with keys {', '.join(wanted)}; got a {type(doc).__name__}")
        return []
    rows = []
    for number, entry in enumerate(doc, start=1):
        where = f"{name} entry {number}"
        if not isinstance(entry, dict):
            problem(where, f"expected an object with keys {', '.join(wanted)}; got {json.dumps(entry)[:60]}")
            continue
        msg = _header_problem(list(entry), wanted, kind_label)
        if msg:
            problem(where, msg.replace("column", "key").replace("the header", "the keys"))
            continue
        values, bad = {}, False
        for key in wanted:
            value = entry[key]
            if key == "item_id" and isinstance(value, int) and not isinstance(value, bool):
                value = str(value)
            if not isinstance(value, str):
                problem(where, f"{key} must be a string; got {json.dumps(value)[:60]}")
                bad = True
                continue
            values[key] = value.strip()
        if not bad:
            rows.append((where, values))
    return rows


def _read_zip(builder: _Builder, name: str, data: bytes):
    problem = builder.problem
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        problem(name, "not a valid zip archive")
        return
    members = [i for i in zf.infolist() if not i.is_dir() and "__MACOSX/" not in i.filename
               and not Path(i.filename).name.startswith(".")]
    if len(members) > MAX_ZIP_MEMBERS:
        problem(name, f"{len(members)} files; a zip may hold at most {MAX_ZIP_MEMBERS}")
        return
    limit, total_limit = settings.MAX_UPLOAD_BYTES, max_unpacked_bytes()
    total = sum(i.file_size for i in members)
    if total > total_limit:
        problem(name, f"unpacks to {total / 2**20:.1f} MiB, more than the {total_limit / 2**20:.1f} MiB allowed "
                      "(zip-bomb guard): split it into smaller zips")
        return
    seen: dict[str, str] = {}
    tables, motions = [], []
    for info in members:
        base = Path(info.filename).name
        where = f"{name}: {info.filename}"
        if base in seen:
            problem(where, f"same file name as {seen[base]}: every member needs a unique name")
            continue
        seen[base] = info.filename
        if info.flag_bits & 0x1:
            problem(where, "encrypted: upload an unencrypted zip")
            continue
        if info.file_size > limit:
            problem(where, f"unpacks to {info.file_size / 2**20:.1f} MiB; a file may have at most "
                           f"{limit / 2**20:.1f} MiB")
            continue
        suffix = Path(base).suffix.lower()
        if suffix not in (".npy", ".csv", ".json"):
            what = "a nested zip is not supported" if suffix == ".zip" else "unexpected file"
            problem(where, f"{what}: a zip holds <item_id>.npy"
                           + ("" if builder.caption else ", <item_id>__<system>.npy")
                           + " and .csv/.json tables")
            continue
        try:
            with zf.open(info) as fh:
                content = fh.read(info.file_size + 1)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, OSError, EOFError) as exc:
            problem(where, f"cannot be unpacked: {exc}")
            continue
        if len(content) > info.file_size:
            problem(where, "holds more data than its header declares: the archive is corrupt")
            continue
        (motions if suffix == ".npy" else tables).append((where, base, content))
    for where, base, content in motions:
        builder.add_motion(where, base, content)
    for where, base, content in tables:
        _read_table(builder, where, base, content)


def _read_table(builder: _Builder, where: str, base: str, data: bytes):
    study = builder.study
    wanted = TABLE_COLUMNS[study.kind]
    label = "caption" if builder.caption else "description"
    reader = read_csv if base.lower().endswith(".csv") else read_json
    for row_where, row in reader(where, data, wanted, label, builder.problem):
        if builder.caption:
            builder.add_caption(row_where, row["item_id"], row["system"], row["caption"])
        else:
            builder.add_description(row_where, row["item_id"], row["text"])


def build_plan(study: Study, filename: str, data: bytes) -> ImportPlan:
    """Parse one upload into a plan. Reads the database, writes nothing."""
    builder = _Builder(study, filename)
    name = Path(filename).name or "upload"
    suffix = Path(name).suffix.lower()
    if len(data) > settings.MAX_UPLOAD_BYTES:
        builder.problem(name, f"{len(data) / 2**20:.1f} MiB; uploads are limited to "
                              f"{settings.MAX_UPLOAD_BYTES / 2**20:.1f} MiB")
        return builder.plan
    if suffix in (".csv", ".json"):
        _read_table(builder, name, name, data)
    elif suffix == ".npy":
        builder.add_motion(name, name, data)
    elif suffix == ".zip":
        _read_zip(builder, name, data)
    else:
        builder.problem(name, f"unsupported file type “{suffix or name}”: upload .csv, .json, .npy or .zip")
        return builder.plan
    return builder.finish()


class ImportProblems(Exception):
    def __init__(self, problems: list[Problem]):
        self.problems = problems
        super().__init__("; ".join(str(p) for p in problems))


def import_now(study: Study, filename: str, data: bytes) -> dict:
    """Parse and apply in one go (management commands, seeding): raises ImportProblems, storing nothing,
    when the file has any problem. Returns the counts created."""
    plan = build_plan(study, filename, data)
    if not plan.ok:
        raise ImportProblems(plan.problems)
    return apply_plan(plan)


# --- applying --------------------------------------------------------------------------------------------
def _store_clip(clip: Clip, saved: list) -> MotionClip:
    # Stored names are opaque (a random uid): media URLs must not leak system or file names.
    obj = MotionClip(skeleton=clip.skeleton, fps=clip.fps, n_frames=clip.n_frames, n_joints=clip.n_joints,
                     source=clip.source[:300], sha256=clip.sha256)
    obj.joints.save(f"{obj.uid.hex}.npy", ContentFile(clip.npy_bytes), save=False)
    saved.append(obj.joints)
    if clip.features is not None:
        buf = io.BytesIO()
        np.save(buf, clip.features, allow_pickle=False)
        obj.features.save(f"{obj.uid.hex}.npy", ContentFile(buf.getvalue()), save=False)
        saved.append(obj.features)
    obj.save()
    return obj


class StaleImport(Exception):
    """The database changed between preview and confirm in a way that conflicts with the plan."""


def apply_plan(plan: ImportPlan) -> dict:
    """Create exactly what the plan lists, all or nothing. Returns the counts created."""
    if not plan.ok:
        raise ValueError("a plan with problems cannot be applied")
    saved_files: list = []
    try:
        with transaction.atomic():
            Study.objects.select_for_update().get(pk=plan.study.pk)
            systems = {}
            for name in list(plan.new_systems) + list(plan.reused_systems):
                kind = plan.new_systems.get(name, System.Kind.IMPORTED)
                systems[name], _ = System.objects.get_or_create(name=name, defaults={"kind": kind})
            items = {i.external_id: i for i in Item.objects.filter(study=plan.study, check_kind="")}
            for new in plan.items.values():
                motion = _store_clip(new.motion, saved_files) if new.motion else None
                items[new.external_id] = Item.objects.create(
                    study=plan.study, external_id=new.external_id, text=new.text, motion=motion)
            for item_id, (_, clip) in plan.item_motions.items():
                item = items[item_id]
                if item.motion_id:
                    raise StaleImport(f"item “{item_id}” got a motion since the preview")
                item.motion = _store_clip(clip, saved_files)
                item.save(update_fields=["motion"])
            for c in plan.candidates:
                motion = _store_clip(c.motion, saved_files) if c.motion else None
                Candidate.objects.create(item=items[c.item_id], system=systems[c.system], text=c.text, motion=motion)
    except (IntegrityError, KeyError) as exc:
        _delete_files(saved_files)
        raise StaleImport(f"the study changed since the preview ({exc}); upload the file again") from exc
    except BaseException:
        _delete_files(saved_files)
        raise
    return plan.counts()


def _delete_files(files):
    for f in files:
        try:
            f.storage.delete(f.name)
        except OSError:
            pass


# --- staging between preview and confirm -----------------------------------------------------------------
# The upload waits outside media storage and the database, under a random token bound to the session.
def staging_dir() -> Path:
    path = Path(settings.IMPORT_STAGING_DIR)
    path.mkdir(parents=True, exist_ok=True)
    return path


def _clean_staging(now: float):
    for f in staging_dir().glob("*.upload"):
        try:
            if now - f.stat().st_mtime > STAGING_MAX_AGE_S:
                f.unlink()
        except OSError:
            pass


def stage_upload(session, study: Study, filename: str, data: bytes) -> str:
    now = time.time()
    _clean_staging(now)
    token = secrets.token_urlsafe(18)
    (staging_dir() / f"{token}.upload").write_bytes(data)
    staged = session.get("staged_imports", {})
    staged = {k: v for k, v in staged.items() if now - v["at"] < STAGING_MAX_AGE_S}
    staged[token] = {"study": study.pk, "name": filename, "at": now}
    session["staged_imports"] = staged
    return token


def load_staged(session, study: Study, token: str) -> tuple[str, bytes] | None:
    entry = session.get("staged_imports", {}).get(token)
    if not entry or entry["study"] != study.pk or time.time() - entry["at"] > STAGING_MAX_AGE_S:
        return None
    path = staging_dir() / f"{token}.upload"
    if not re.fullmatch(r"[A-Za-z0-9_\-]+", token) or not path.exists():
        return None
    return entry["name"], path.read_bytes()


def discard_staged(session, token: str):
    staged = session.get("staged_imports", {})
    if staged.pop(token, None) is not None:
        session["staged_imports"] = staged
    if re.fullmatch(r"[A-Za-z0-9_\-]+", token or ""):
        (staging_dir() / f"{token}.upload").unlink(missing_ok=True)
