"""The generation seam: how built-in systems will fill a study's candidates on the model workers.

Generation is wired by a later issue (the generation service). Until then :func:`start_generation`
refuses with :class:`GenerationUnavailable` and the study page says so; imports are the way in. Nothing
here pretends to generate.

Message contract (Celery over Redis, JSON only; the backend sends task *names*, never imports torch):

``worker.describe`` (queue ``models``, motion → text, for caption-ranking studies)
    kwargs: ``{"request_id": str, "clip_url": str, "n_frames": int, "n_joints": int, "fps": float,
    "checkpoint": str, "decoding": dict}``. ``clip_url`` is the immutable media URL of the item's joints
    ``.npy`` (T, J, 3). Result: ``{"request_id": str, "captions": [str, ...]}`` (the first caption is used).

``worker.generate`` (queue ``models``, text → motion, for motion-ranking studies)
    kwargs: ``{"request_id": str, "text": str, "checkpoint": str, "decoding": dict, "seed": int}``.
    Result: ``{"request_id": str, "joints_npy_b64": str, "fps": float}``: joints (T, J, 3) float32 as a
    base64 ``.npy`` (``allow_pickle=False``).

Results are stored by a task on the ``web`` queue (``studies.store_generation``), linked with
``.set(link=…)`` so the worker never touches Django. Storing is idempotent: the key is
``request_id = "<item pk>:<system pk>"`` and ``Candidate(item, system)`` is unique, so a task that runs twice
(``acks_late`` + ``reject_on_worker_lost`` redeliver) stores one candidate. Progress is reported with
``update_state(state="PROGRESS", meta={"done": i, "total": n})`` and polled by the study page; while
requests run the study is ``generating``, then ``ready``.
"""
from dataclasses import dataclass

from backend.studies.models import Candidate, Item, Study, System

GENERATION_AVAILABLE = False
UNAVAILABLE_MESSAGE = ("Generation on the model workers is not available yet (a later release wires the "
                       "generation service). Import the systems' outputs instead.")


class GenerationUnavailable(Exception):
    pass


@dataclass(frozen=True)
class GenerationRequest:
    task_name: str  # "worker.describe" or "worker.generate"
    request_id: str
    kwargs: dict


def task_name_for(study: Study) -> str:
    return "worker.describe" if study.kind == Study.Kind.CAPTION_RANKING else "worker.generate"


def pending_requests(study: Study, system: System) -> list[GenerationRequest]:
    """The messages a built-in system's generation would send: one per item that lacks its candidate."""
    if system.kind != System.Kind.BUILTIN:
        raise ValueError(f"{system} is not a built-in system")
    have = set(Candidate.objects.filter(item__study=study, system=system).values_list("item_id", flat=True))
    out = []
    for item in Item.objects.filter(study=study, check_kind="").select_related("motion").order_by("id"):
        if item.pk in have:
            continue
        request_id = f"{item.pk}:{system.pk}"
        base = {"request_id": request_id, "checkpoint": system.checkpoint, "decoding": system.decoding}
        if study.kind == Study.Kind.CAPTION_RANKING:
            if not item.motion:
                continue
            clip = item.motion
            kwargs = {**base, "clip_url": clip.joints.url, "n_frames": clip.n_frames,
                      "n_joints": clip.n_joints, "fps": clip.fps}
        else:
            kwargs = {**base, "text": item.text, "seed": study.seed}
        out.append(GenerationRequest(task_name_for(study), request_id, kwargs))
    return out


def start_generation(study: Study, systems: list[System]):
    """Send the generation requests of built-in systems. Not wired yet: always refuses, with the reason."""
    raise GenerationUnavailable(UNAVAILABLE_MESSAGE)
