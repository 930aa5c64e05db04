"""Studies for the generation tests: caption ranking over plausible clips, motion ranking over texts, and a
poller of the job endpoint."""
import io
import time

import numpy as np
from django.core.files.base import ContentFile

from backend.studies.models import Candidate, Item, MotionClip, Study, System
from tests import tiny_models


def _clip(seed: int) -> MotionClip:
    joints = tiny_models.clip_joints(seed)
    buf = io.BytesIO()
    np.save(buf, joints, allow_pickle=False)
    clip = MotionClip(skeleton="humanml3d", fps=20, n_frames=len(joints), n_joints=22, sha256=f"{seed:064d}")
    clip.joints.save(f"item{seed}.npy", ContentFile(buf.getvalue()), save=False)
    clip.save()
    return clip


def caption_study(owner, n=4, slug="cap") -> Study:
    study = Study.objects.create(owner=owner, slug=slug, title="Captions", kind=Study.Kind.CAPTION_RANKING,
                                 candidates_per_item=2, items_per_assignment=min(n, 5))
    gt = System.objects.get_or_create(name="Ground truth", kind=System.Kind.GROUND_TRUTH)[0]
    for i in range(n):
        item = Item.objects.create(study=study, external_id=f"m{i}", motion=_clip(i))
        Candidate.objects.create(item=item, system=gt, text="a person walks forward")
    return study


def motion_study(owner, texts, slug="mot") -> Study:
    study = Study.objects.create(owner=owner, slug=slug, title="Motions", kind=Study.Kind.MOTION_RANKING,
                                 candidates_per_item=2, items_per_assignment=max(1, min(len(texts), 5)))
    for i, t in enumerate(texts):
        Item.objects.create(study=study, external_id=f"d{i}", text=t)
    return study


def wait_job(client, job, timeout=120, until=("done", "failed")):
    seen, deadline = [], time.time() + timeout
    while time.time() < deadline:
        body = client.get(f"/generation/jobs/{job.uid}.json").json()
        seen.append(body)
        if body["state"] in until:
            return seen
        time.sleep(0.2)
    raise AssertionError(f"job did not end: {seen[-1]}")
