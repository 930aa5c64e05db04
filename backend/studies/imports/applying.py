"""Applying: a confirmed plan without problems → database rows and stored clips, all or nothing."""
from __future__ import annotations

from django.db import IntegrityError, transaction

from backend.studies import duplicates, status
from backend.studies.models import Candidate, Item, MotionClip, Study, System

from .plan import Clip, ImportPlan, Problem
from .validation import build_plan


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


def _store_clip(clip: Clip, saved: list) -> MotionClip:
    # Stored names are opaque (the clip's uid): media URLs must not leak system or file names.
    obj = MotionClip.from_joints(clip.joints, source=clip.source, features=clip.features, data=clip.npy_bytes)
    saved.extend(obj.files())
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
            items = {i.external_id: i for i in Item.objects.filter(study=plan.study).regular()}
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
            touched = set()
            for c in plan.candidates:
                motion = _store_clip(c.motion, saved_files) if c.motion else None
                Candidate.objects.create(item=items[c.item_id], system=systems[c.system], text=c.text, motion=motion)
                touched.add(items[c.item_id].pk)
            merged = duplicates.merge_duplicates(touched)  # identical candidates are shown once (setting permitting)
            status.refresh_readiness(plan.study)  # a fully imported study is ready to publish
    except (IntegrityError, KeyError) as exc:
        _delete_files(saved_files)
        raise StaleImport(f"the study changed since the preview ({exc}); upload the file again") from exc
    except BaseException:
        _delete_files(saved_files)
        raise
    return {**plan.counts(), "merged": merged}


def _delete_files(files):
    for f in files:
        try:
            f.storage.delete(f.name)
        except OSError:
            pass
