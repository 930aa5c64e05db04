"""Attention checks built automatically from the study's own media (rule "attention checks" in docs/platform.md).

Each check is an Item of the study (check_kind, check_source) that copies a regular item and replaces one
non-ground-truth candidate by a distractor that must lose to the ground truth:

caption ranking (one motion, N captions)
  other_clip  the ground-truth caption of another item (the least similar one);
  lr_swap     the ground-truth caption with left and right swapped (only when it mentions a side).
motion ranking (one description, N motions)
  frozen      the ground-truth clip's middle pose held for the whole clip;
  reversed    the ground-truth clip played backwards;
  mirrored    the ground-truth clip mirrored left↔right (only when the description mentions a side,
              otherwise a mirrored motion would still match it).

Distractors belong to one System of kind "attention", which raters never see and results ignore.
Everything is seeded by study.seed, so a study's checks can be rebuilt identically.
"""
import hashlib
import io
import random
import re
import uuid

import numpy as np
from django.core.files.base import ContentFile

from backend.studies.duplicates import normalise_caption
from backend.studies.models import Candidate, Item, MotionClip, Study, System

DISTRACTOR_SYSTEM = "attention-check distractor"
MAX_CHECK_ITEMS = 24
_SIDE = re.compile(r"\b(left|right)", re.IGNORECASE)

def mentions_side(text: str) -> bool:
    return bool(_SIDE.search(text or ""))


def swap_left_right(text: str) -> str:
    """'raises the left arm, then the Right leg' → 'raises the right arm, then the Left leg'."""

    def repl(m: re.Match) -> str:
        word = m.group(1)
        other = "right" if word.lower() == "left" else "left"
        if word.isupper():
            return other.upper()
        return other.capitalize() if word[0].isupper() else other

    return _SIDE.sub(repl, text)


def mirror_joints(joints: np.ndarray, skeleton: str = "humanml3d") -> np.ndarray:
    """Left↔right mirror of (T, J, 3) joints: the motion core's (x negated, left/right joints swapped)."""
    from worker.motion.features import mirror_joints as core_mirror  # NumPy only; loaded when a check needs it

    return np.asarray(core_mirror(joints, skeleton), dtype=np.float32)


def frozen_clip(joints: np.ndarray) -> np.ndarray:
    return np.repeat(joints[len(joints) // 2][None], len(joints), axis=0)


def reversed_clip(joints: np.ndarray) -> np.ndarray:
    return joints[::-1].copy()


def load_joints(clip: MotionClip) -> np.ndarray:
    with clip.joints.open("rb") as f:
        joints = np.load(f, allow_pickle=False)
    if joints.ndim != 3 or joints.shape[2] != 3:
        raise ValueError(f"clip {clip.uid} has shape {joints.shape}, expected (T, J, 3)")
    return joints.astype(np.float32, copy=False)


def save_clip(joints: np.ndarray, like: MotionClip, source: str) -> MotionClip:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(joints, dtype=np.float32), allow_pickle=False)
    data = buf.getvalue()
    # The file name is opaque: nothing in it tells a rater (or a URL) that this is a check.
    return MotionClip.objects.create(
        joints=ContentFile(data, name=f"{uuid.uuid4().hex}.npy"),
        skeleton=like.skeleton, fps=like.fps, n_frames=joints.shape[0], n_joints=joints.shape[1],
        source=source, sha256=hashlib.sha256(data).hexdigest(),
    )


def distractor_system() -> System:
    system, _ = System.objects.get_or_create(
        name=DISTRACTOR_SYSTEM,
        defaults={"kind": System.Kind.ATTENTION, "description": "Distractors of automatic attention checks."},
    )
    return system


def ground_truth(item: Item) -> Candidate | None:
    gts = [c for c in item.candidates.all() if c.system.kind == System.Kind.GROUND_TRUTH]
    return gts[0] if len(gts) == 1 else None


def shown_candidates(item: Item) -> list[Candidate]:
    """The candidates raters see: not those merged into an identical one (backend/studies/duplicates.py)."""
    return [c for c in item.candidates.all() if c.merged_into_id is None]


def _words(text: str) -> set[str]:
    return set(re.findall(r"[a-z]+", (text or "").lower()))


def _kinds(study: Study, gt: Candidate, item: Item) -> list[str]:
    if study.kind == Study.Kind.CAPTION_RANKING:
        kinds = [Item.Check.OTHER_CLIP]
        if mentions_side(gt.text):
            kinds.append(Item.Check.LR_SWAP)
    else:
        kinds = [Item.Check.FROZEN, Item.Check.REVERSED]
        if mentions_side(item.text):
            kinds.append(Item.Check.MIRRORED)
    return kinds


def eligible_sources(study: Study) -> list[tuple[Item, Candidate]]:
    """Regular items with exactly one ground truth, one other candidate at least, and the media a check needs."""
    out = []
    items = study.items.regular().filter(is_gold=False).prefetch_related("candidates__system", "candidates__motion")
    for item in items:
        gt = ground_truth(item)
        if gt is None or len(shown_candidates(item)) < 2:
            continue
        if study.kind == Study.Kind.CAPTION_RANKING and not (gt.text and item.motion_id):
            continue
        if study.kind == Study.Kind.MOTION_RANKING and not gt.motion_id:
            continue
        out.append((item, gt))
    return out


def build_attention_checks(study: Study, limit: int = MAX_CHECK_ITEMS) -> int:
    """Create up to `limit` check items for the study; returns how many were made."""
    sources = eligible_sources(study)
    rng = random.Random(f"{study.seed}:attention")
    rng.shuffle(sources)
    system = distractor_system()
    gt_texts = [(item, gt.text) for item, gt in sources]
    made = 0
    for n, (item, gt) in enumerate(sources[:limit]):
        kinds = _kinds(study, gt, item)
        kind = kinds[n % len(kinds)]
        distractor_text, distractor_motion = "", None
        if kind == Item.Check.OTHER_CLIP:
            # Never a distractor identical to a caption the item shows already.
            shown = {normalise_caption(c.text) for c in shown_candidates(item)}
            others = [(len(_words(t) & _words(gt.text)), rng.random(), t) for other, t in gt_texts
                      if other.pk != item.pk and t and normalise_caption(t) not in shown]
            if not others:
                continue
            distractor_text = min(others)[2]
        elif kind == Item.Check.LR_SWAP:
            distractor_text = swap_left_right(gt.text)
            if normalise_caption(distractor_text) in {normalise_caption(c.text) for c in shown_candidates(item)}:
                continue  # another candidate says it already: the check would show it twice
        else:
            joints = load_joints(gt.motion)
            if kind == Item.Check.FROZEN:
                joints = frozen_clip(joints)
            elif kind == Item.Check.REVERSED:
                joints = reversed_clip(joints)
            else:
                joints = mirror_joints(joints, gt.motion.skeleton)
            distractor_motion = save_clip(joints, gt.motion, f"attention check ({kind}) of clip {gt.motion.uid}")

        replaced = rng.choice([c for c in shown_candidates(item) if c.pk != gt.pk])
        check = Item.objects.create(
            study=study, external_id=f"attention-{item.pk}-{kind}", motion=item.motion, text=item.text,
            check_kind=kind, check_source=item,
        )
        for c in shown_candidates(item):  # a check shows what its item shows
            if c.pk == replaced.pk:
                Candidate.objects.create(item=check, system=system, text=distractor_text, motion=distractor_motion)
            else:
                Candidate.objects.create(item=check, system=c.system, text=c.text, motion=c.motion)
        made += 1
    return made
