"""Build small studies directly with the models (tiny NumPy clips in a temporary MEDIA_ROOT)."""
import hashlib
import io

import numpy as np
from django.core.files.base import ContentFile

from backend.raters import clock
from backend.raters.models import Task
from backend.studies.models import Candidate, Item, MotionClip, Study, System
from tests.backend.factories import make_study
from worker.render.synthetic import walking_figure

# Distinctive names, so a test can prove that none of them reaches a rater's page.
SYSTEM_NAMES = ["GT-human-Zq", "TM2T-beam4-Zq", "TM2T-topk3-Zq", "Imported-Xyz-Zq", "Baseline-Nn-Zq", "TM2T-sample-Zq",
                "Extra-Seven-Zq", "Extra-Eight-Zq"]


def make_clip(n_frames: int = 40, seed: int = 0) -> MotionClip:
    """A synthetic walking figure (HumanML3D skeleton, 20 fps); the seed varies its speed and turn."""
    joints = walking_figure("humanml3d", n_frames, speed=0.4 + 0.15 * (seed % 7), turn=0.04 * (seed % 5))
    n_joints = joints.shape[1]
    buf = io.BytesIO()
    np.save(buf, joints, allow_pickle=False)
    data = buf.getvalue()
    return MotionClip.objects.create(joints=ContentFile(data, name=f"test-{seed}.npy"), n_frames=n_frames,
                                     n_joints=n_joints, sha256=hashlib.sha256(data).hexdigest(), source="tests")


def systems(n: int) -> list[System]:
    out = [System.objects.get_or_create(name=SYSTEM_NAMES[0], defaults={"kind": System.Kind.GROUND_TRUTH})[0]]
    out += [System.objects.get_or_create(name=name, defaults={"kind": System.Kind.BUILTIN})[0] for name in SYSTEM_NAMES[1:n]]
    return out


CAPTIONS = ["walks forward and waves the left hand", "jumps up twice", "sits down on a chair", "turns around and kneels",
            "kicks with the right foot", "runs in a circle", "climbs stairs", "throws a ball overhand"]


# Plausible but wrong captions for the other systems.
OTHERS = ["a person walks slowly in place", "someone steps to the side and stops", "a man waves with both hands",
          "a person stands still and looks around", "someone jogs forward a few steps", "a figure bends down and stands up",
          "a person shuffles backwards", "someone raises both arms above the head"]


def live_study(kind=Study.Kind.CAPTION_RANKING, n_items=4, n_candidates=6, gold=0, slug="s1", **fields) -> Study:
    """A live study with items (plus `gold` gold items) whose candidates come from distinctive systems."""
    fields.setdefault("status", Study.Status.LIVE)
    fields.setdefault("candidates_per_item", n_candidates)
    fields.setdefault("title", f"Study {slug}")
    study = make_study(slug=slug, kind=kind, **fields)
    syss = systems(n_candidates)
    for i in range(n_items + gold):
        is_gold = i >= n_items
        caption = f"a person {CAPTIONS[i % len(CAPTIONS)]} (clip {i})"
        if kind == Study.Kind.CAPTION_RANKING:
            item = Item.objects.create(study=study, external_id=f"item{i}", motion=make_clip(seed=i), is_gold=is_gold)
            for j, system in enumerate(syss):
                text = caption if j == 0 else f"{OTHERS[(i + j) % len(OTHERS)]} ({i}.{j})"
                Candidate.objects.create(item=item, system=system, text=text)
        else:
            item = Item.objects.create(study=study, external_id=f"item{i}", text=caption, is_gold=is_gold)
            for j, system in enumerate(syss):
                Candidate.objects.create(item=item, system=system, motion=make_clip(seed=100 * i + j))
    return study


def join(client, study, consent="agree", **params):
    """Open the study link (with provider parameters) and answer the consent form."""
    client.get(f"/r/{study.slug}/", params)
    return client.post(f"/r/{study.slug}/consent/", {"consent": consent})


def next_task(client, study) -> Task | None:
    """Follow /next/ to the current task (served with a GET); None when the assignment is over."""
    response = client.get(f"/r/{study.slug}/next/")
    url = response["Location"]
    if "/task/" not in url:
        return None
    client.get(url)
    return Task.objects.get(pk=int(url.rstrip("/").split("/")[-1]))


def gt_first(task: Task) -> str:
    """A ranking with the ground truth first and the attention distractor (if any) last."""
    kinds = {c.pk: c.system.kind for c in task.item.candidates.select_related("system")}
    order = sorted(range(len(task.shown_order)), key=lambda k: {System.Kind.GROUND_TRUTH: 0, System.Kind.ATTENTION: 2}
                   .get(kinds[task.shown_order[k]], 1))
    return ",".join(map(str, order))


def gt_last(task: Task) -> str:
    """A ranking with the attention distractor first and the ground truth last: fails a check."""
    return ",".join(reversed(gt_first(task).split(",")))


def answer(client, task: Task, ranking: str | None = None, wait: float = 25, events: str = ""):
    """Wait `wait` seconds on the server clock, then post the ranking."""
    clock.advance(wait)
    return client.post(f"/r/{task.assignment.study.slug}/task/{task.pk}/",
                       {"ranking": ranking if ranking is not None else gt_first(task), "events": events})
