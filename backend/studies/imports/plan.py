"""What an import would create: the plan a researcher previews, and the validated motions it carries."""
from __future__ import annotations

import hashlib
import io
import json
import re
from dataclasses import dataclass, field

import numpy as np

from backend.studies.models import Candidate, Study

MAX_TEXT_CHARS = 2000
ITEM_ID_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,100}$")
GROUND_TRUTH_NAMES = {"ground_truth", "human"}
TABLE_COLUMNS = {
    Study.Kind.CAPTION_RANKING: ["item_id", "system", "caption"],
    Study.Kind.MOTION_RANKING: ["item_id", "text"],
}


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
    # Identical candidates this import leaves in an item (backend/studies/duplicates.py): merged when applied,
    # unless the study keeps them apart. Notes, not problems.
    duplicates: list = field(default_factory=list)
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
        existing = existing_candidate_counts(self.study)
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


def existing_candidate_counts(study) -> dict[str, int]:
    counts: dict[str, int] = {}
    for ext in Candidate.objects.filter(item__study=study).values_list("item__external_id", flat=True):
        counts[ext] = counts.get(ext, 0) + 1
    return counts
