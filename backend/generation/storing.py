"""Storing a batch's result: candidates (and motion clips) for study jobs, the result for study-less (demo) jobs.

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


def _request_output(job: GenerationJob, result: dict, saved: list, new_clips: list) -> dict:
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
            clip = MotionClip.from_joints(joints, source=f"demo ({job.checkpoint}): {str(entry.get('text', ''))[:200]}")
            saved.extend(clip.files())
            new_clips.append(clip)
            kept.append({**{k: v for k, v in m.items() if k != "joints"}, "clip": str(clip.uid)})
        entry["motions"] = kept
    return out


def store(batch_id: int, result: dict) -> dict:
    """Store one batch's result. Returns {"stored", "errors", "clips"}: new clips get previews queued after."""
    saved: list = []
    new_clips: list[MotionClip] = []
    try:
        with transaction.atomic():
            batch = GenerationBatch.objects.select_for_update(of=("self",)).select_related("job", "job__system").get(pk=batch_id)
            if batch.state == GenerationBatch.State.STORED:
                return {"stored": 0, "errors": 0, "clips": [], "duplicate": True}
            job = GenerationJob.objects.select_for_update().get(pk=batch.job_id)
            items = Item.objects.in_bulk([int(r) for r in batch.request_ids]) if job.study_id else {}
            have = set(Candidate.objects.filter(item_id__in=list(items), system=job.system)
                       .values_list("item_id", flat=True)) if job.study_id else set()
            errors, outputs, n, new = [], [], 0, []
            if job.study_id is None:  # a visitor's request: its whole result, motions stored as clips
                outputs.append(_request_output(job, result, saved, new_clips))
                n = len(batch.request_ids)
            for entry in result.get("items", []) if job.study_id else ():
                rid = str(entry.get("request_id"))
                if entry.get("error"):
                    errors.append({"request_id": rid, "label": _label(job, items, rid), "error": entry["error"]})
                    continue
                n += 1
                if job.task_name == "worker.describe":
                    caption = str(entry.get("caption") or "").strip()
                    raw = str(entry.get("raw_caption") or "").strip()  # the model's words, beside a realised caption
                    if int(rid) in items and int(rid) not in have:
                        have.add(int(rid))
                        new.append(Candidate(item=items[int(rid)], system=job.system, text=caption,
                                             raw_text=raw if raw and entry.get("realised") else ""))
                    continue
                try:  # a motion that is not a plausible clip is that item's error, not the batch's
                    motions = [validate_joints(decode_joints(m, name=f"motion {k}"), name=f"motion {k}")[0]
                               for k, m in enumerate(entry.get("motions") or [])]
                    if not motions:
                        raise WireError("the worker returned no motion")
                except (WireError, MotionFormatError) as exc:
                    n -= 1
                    errors.append({"request_id": rid, "label": _label(job, items, rid), "error": str(exc)})
                    continue
                item = items.get(int(rid))
                if item is None or item.pk in have:
                    continue
                have.add(item.pk)
                clip = MotionClip.from_joints(motions[0], source=f"{job.system.name}: {item.text[:200]}")
                saved.extend(clip.files())
                new.append(Candidate(item=item, system=job.system, motion=clip))
                new_clips.append(clip)
            # One INSERT per table: a row at a time was most of the storing time of a 32-motion batch on SQLite.
            MotionClip.objects.bulk_create(new_clips)  # sets their pks (RETURNING), which the candidates need
            Candidate.objects.bulk_create(new)  # unique (item, system) still guards against any double
            if new:  # an item never shows the same caption (or motion) twice: identical ones are merged
                merge_duplicates({c.item_id for c in new})
            batch.state, batch.stored_at, batch.error = GenerationBatch.State.STORED, timezone.now(), ""
            batch.worker = str(result.get("worker", ""))[:200]
            batch.save(update_fields=["state", "stored_at", "error", "worker"])
            job.stored = F("stored") + len(batch.request_ids)
            job.model_seconds = F("model_seconds") + float(result.get("model_seconds") or 0)
            job.item_errors = job.item_errors + errors
            job.outputs = job.outputs + outputs
            if job.started_at is None:
                job.started_at = timezone.now()
            if job.state == GenerationJob.State.QUEUED:
                job.state = GenerationJob.State.RUNNING
            job.save(update_fields=["stored", "model_seconds", "item_errors", "outputs", "started_at", "state"])
    except BaseException:
        for f in saved:
            f.storage.delete(f.name)
        raise
    return {"stored": n, "errors": len(errors), "clips": [c.pk for c in new_clips]}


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
