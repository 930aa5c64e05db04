"""Storing a batch's result: candidates (and motion clips) for study jobs, the whole result for study-less jobs
(a visitor's request in the demo).

Runs on the ``web`` queue (generation.store_batch). Idempotent: the batch row is locked for the whole store
and a batch already stored is left alone, and Candidate(item, system) is unique, so a result delivered twice
(acks_late redelivery, a batch re-run after a lost worker) is stored once.
"""
from __future__ import annotations

import logging

from django.db import transaction
from django.db.models import F
from django.utils import timezone

from backend.generation.models import GenerationBatch, GenerationJob
from backend.studies.duplicates import merge_duplicates
from backend.studies.models import Candidate, Item, MotionClip
from worker.motion.io import MotionFormatError, validate_joints
from worker.motion.wire import WireError, decode_joints

log = logging.getLogger(__name__)


def _label(job: GenerationJob, items: dict, rid: str) -> str:
    item = items.get(int(rid)) if job.study_id and rid.isdigit() else None
    return item.external_id if item else f"input {rid}"


def _request_output(job: GenerationJob, result: dict, stored: _Stored) -> dict:
    """A study-less job's result as its page reads it: every motion (``{"joints": <wire array>, …}`` in
    ``demo.generate``'s texts) written as a clip, its uid in place of the array; a motion that is not a plausible
    clip becomes that text's error."""
    out = dict(result)
    for ti, entry in enumerate(out.get("texts") or []):
        kept = []
        for si, m in enumerate(entry.get("motions") or []):
            name = f"text {ti} motion {si}"
            try:
                joints = validate_joints(decode_joints(m["joints"], name=name), name=name)[0]
            except (WireError, MotionFormatError, KeyError, TypeError) as exc:
                entry["error"] = entry.get("error") or f"the model's motion could not be used: {exc}"
                continue
            clip = stored.clip(joints, source=f"demo ({job.checkpoint}): {str(entry.get('text', ''))[:200]}")
            kept.append({**{k: v for k, v in m.items() if k != "joints"}, "clip": str(clip.uid)})
        entry["motions"] = kept
    return out


class _Stored:
    """What one store writes: new candidates and clips, the files written (deleted again if it fails), the
    items' errors, a visitor job's output, and how many requests it stored."""

    def __init__(self):
        self.saved: list = []
        self.clips: list[MotionClip] = []
        self.candidates: list[Candidate] = []
        self.errors: list[dict] = []
        self.outputs: list[dict] = []
        self.n = 0

    def clip(self, joints, source: str) -> MotionClip:
        clip = MotionClip.from_joints(joints, source=source)
        self.saved.extend(clip.files())
        self.clips.append(clip)
        return clip


def store(batch_id: int, result: dict) -> dict:
    """Store one batch's result. Returns {"stored", "errors", "clips"}: new clips get previews queued after."""
    out = _Stored()
    try:
        with transaction.atomic():
            batch = GenerationBatch.objects.select_for_update(of=("self",)).select_related("job", "job__system").get(pk=batch_id)
            if batch.state == GenerationBatch.State.STORED:
                return {"stored": 0, "errors": 0, "clips": [], "duplicate": True}
            job = GenerationJob.objects.select_for_update().get(pk=batch.job_id)
            if job.study_id is None:  # a visitor's request: its whole result, motions stored as clips
                out.outputs.append(_request_output(job, result, out))
                out.n = len(batch.request_ids)
            else:
                _study_entries(job, batch, result, out)
            # One INSERT per table: a row at a time was most of the storing time of a 32-motion batch on SQLite.
            MotionClip.objects.bulk_create(out.clips)  # sets their pks (RETURNING), which the candidates need
            Candidate.objects.bulk_create(out.candidates)  # unique (item, system) still guards against any double
            if out.candidates:  # an item never shows the same caption (or motion) twice: identical ones are merged
                merge_duplicates({c.item_id for c in out.candidates})
            _mark_stored(batch, job, result, out)
    except BaseException:
        for f in out.saved:
            f.storage.delete(f.name)
        raise
    return {"stored": out.n, "errors": len(out.errors), "clips": [c.pk for c in out.clips]}


def _study_entries(job: GenerationJob, batch: GenerationBatch, result: dict, out: _Stored):
    """A study job's items: a candidate for each item that has none from the job's system yet (a caption for
    worker.describe, else the first motion), or the item's error."""
    items = Item.objects.in_bulk([int(r) for r in batch.request_ids])
    have = set(Candidate.objects.filter(item_id__in=list(items), system=job.system).values_list("item_id", flat=True))
    for entry in result.get("items", []):
        rid = str(entry.get("request_id"))
        if entry.get("error"):
            out.errors.append({"request_id": rid, "label": _label(job, items, rid), "error": entry["error"]})
            continue
        if job.task_name == "worker.describe":
            out.n += 1
            item = items.get(int(rid))
            if item is not None and item.pk not in have:
                have.add(item.pk)
                out.candidates.append(_caption_candidate(job, item, entry))
            continue
        try:  # a motion that is not a plausible clip is that item's error, not the batch's
            motion = _first_motion(entry)
        except (WireError, MotionFormatError) as exc:
            out.errors.append({"request_id": rid, "label": _label(job, items, rid), "error": str(exc)})
            continue
        out.n += 1
        item = items.get(int(rid))
        if item is None or item.pk in have:
            continue
        have.add(item.pk)
        clip = out.clip(motion, source=f"{job.system.name}: {item.text[:200]}")
        out.candidates.append(Candidate(item=item, system=job.system, motion=clip))


def _caption_candidate(job: GenerationJob, item: Item, entry: dict) -> Candidate:
    caption = str(entry.get("caption") or "").strip()
    raw = str(entry.get("raw_caption") or "").strip()  # the model's words, beside a realised caption
    return Candidate(item=item, system=job.system, text=caption, raw_text=raw if raw and entry.get("realised") else "")


def _first_motion(entry: dict):
    """Every motion of the entry checked as a plausible clip; the first is the candidate."""
    motions = [validate_joints(decode_joints(m, name=f"motion {k}"), name=f"motion {k}")[0]
               for k, m in enumerate(entry.get("motions") or [])]
    if not motions:
        raise WireError("the worker returned no motion")
    return motions[0]


def _mark_stored(batch: GenerationBatch, job: GenerationJob, result: dict, out: _Stored):
    batch.state, batch.stored_at, batch.error = GenerationBatch.State.STORED, timezone.now(), ""
    batch.worker = str(result.get("worker", ""))[:200]
    batch.save(update_fields=["state", "stored_at", "error", "worker"])
    job.stored = F("stored") + len(batch.request_ids)
    job.model_seconds = F("model_seconds") + float(result.get("model_seconds") or 0)
    job.item_errors = job.item_errors + out.errors
    job.outputs = job.outputs + out.outputs
    if job.started_at is None:
        job.started_at = timezone.now()
    if job.state == GenerationJob.State.QUEUED:
        job.state = GenerationJob.State.RUNNING
    job.save(update_fields=["stored", "model_seconds", "item_errors", "outputs", "started_at", "state"])


def record_failure(batch_id: int, message: str) -> bool:
    """Mark a batch failed with its reason, unless a later run stored it. True when marked."""
    return bool(GenerationBatch.objects.filter(pk=batch_id).exclude(state=GenerationBatch.State.STORED).update(
        state=GenerationBatch.State.FAILED, error=message[:4000]))


def readable_failure(result) -> str:
    """A worker failure in words: the exception's own message, time limits said plainly."""
    info = result.info if result is not None else None
    kind = type(info).__name__ if info is not None else "unknown error"
    if kind == "TimeLimitExceeded":
        return "the batch ran past the hard time limit (MOTIONEVAL_TASK_HARD_LIMIT) and was stopped"
    if kind == "SoftTimeLimitExceeded":
        return "the batch ran past the soft time limit (MOTIONEVAL_TASK_SOFT_LIMIT) and was stopped"
    text = str(info).strip() if info is not None else ""
    return f"{kind}: {text}" if text else kind


def queue_previews(clip_pks: list[int]):
    """Generated clips get their pyrender preview like imported ones (no-WebGL and no-JS raters see the motion);
    previews.queue_preview records a broker failure on the clip instead of raising."""
    from django.conf import settings

    from backend.studies import previews

    if not settings.PREVIEWS_ON_IMPORT:
        return
    for clip in MotionClip.objects.filter(pk__in=clip_pks):
        previews.queue_preview(clip)


def encode_for_players(clip_pks: list[int]):
    """Write the .mclip of new clips now, on the web worker, so no page request pays for encoding them."""
    from backend.studies.clip_views import clip_bytes

    for clip in MotionClip.objects.filter(pk__in=clip_pks):
        clip_bytes(clip)
