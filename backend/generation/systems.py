"""Which built-in systems exist: the model workers say which checkpoints they hold, the backend never looks.

Every model worker keeps its checkpoints (registry name, kind, data set) in the worker inventory in Redis
(backend/broker.py); each usable checkpoint offers a few decoding presets ("TM2T beam 2", "TM2T top-k 3", …),
each a ``System`` of kind built-in, created when first chosen (or by ``manage.py register_builtin_systems``).
The registry's default checkpoints (the shipped demo models) get the plain names; others carry their
checkpoint name in brackets.
"""
from __future__ import annotations

from dataclasses import dataclass

from backend import broker
from backend.studies.models import Study, System

GENERATORS = {"motion2text": (System.Generator.MOTION2TEXT,), "text2motion": (System.Generator.TEXT2MOTION,),
              "text2motion_transformer": (System.Generator.TEXT2MOTION,),
              "t2mgpt": (System.Generator.TEXT2MOTION,),  # T2M-GPT (worker/t2mgpt), the second model family
              # the evaluation's retrieval baselines answer with the nearest training caption / motion
              "retrieval": (System.Generator.MOTION2TEXT, System.Generator.TEXT2MOTION)}
TASK_FOR = {System.Generator.MOTION2TEXT: "worker.describe", System.Generator.TEXT2MOTION: "worker.generate"}
# (label, decoding sent to the worker). The paper's study compares beam search with sampling.
PRESETS = {
    System.Generator.MOTION2TEXT: [("TM2T beam 2", {"method": "beam", "beam_size": 2}),
                                   ("TM2T top-k 3", {"method": "sample", "top_k": 3}),
                                   ("TM2T greedy", {"method": "greedy"})],
    System.Generator.TEXT2MOTION: [("TM2T text2motion sample", {"top_k": 100}),
                                   ("TM2T text2motion top-k 10", {"top_k": 10})],
}
# Presets of one kind of checkpoint, where its family decodes differently. T2M-GPT's release samples from the
# whole distribution (top_k None) until the end token is drawn, up to 50 codes (max_tokens None: its own limit).
KIND_PRESETS = {"t2mgpt": [("T2M-GPT sample", {"top_k": None, "max_tokens": None}),
                           ("T2M-GPT top-k 10", {"top_k": 10, "max_tokens": None}),
                           ("T2M-GPT greedy", {"top_k": 1, "max_tokens": None})]}
RETRIEVAL_PRESETS = {System.Generator.MOTION2TEXT: [("Retrieval: nearest caption", {})],
                     System.Generator.TEXT2MOTION: [("Retrieval: nearest motion", {})]}
DATASET_OF_SKELETON = {"humanml3d": "t2m", "kit": "kit"}


@dataclass(frozen=True)
class Offer:
    """A system a researcher can choose: a preset over a checkpoint some worker holds (or a registered one)."""

    name: str
    generator: str
    checkpoint: str
    decoding: dict
    dataset: str
    workers: tuple[str, ...]

    @property
    def key(self) -> str:
        return f"{self.checkpoint}|{self.name}"


def worker_checkpoints(queue: str = broker.BATCH) -> dict[str, dict]:
    """{worker name: its inventory entry} for the live model workers on ``queue`` (a study's generation runs on
    the batch queue, the demo's on the interactive one). One Redis read; raises redis' error when it is away."""
    inv = broker.inventory()
    return {name: e for name, e in inv.items() if queue in e.get("queues", ()) and isinstance(e.get("checkpoints"), list)}


def system_name(label: str, checkpoint: str, default: bool) -> str:
    return label if default else f"{label} ({checkpoint})"


def offers(inventories: dict[str, dict]) -> list[Offer]:
    """Every preset over every checkpoint the workers hold, one offer per (checkpoint, preset)."""
    by_ckpt: dict[str, tuple[dict, list[str]]] = {}
    for worker, inv in sorted(inventories.items()):
        for c in inv["checkpoints"]:
            if c.get("kind") in GENERATORS:
                by_ckpt.setdefault(c["name"], (c, []))[1].append(worker)
    out = []
    for name, (c, holders) in sorted(by_ckpt.items(), key=lambda kv: (not kv[1][0].get("default"), kv[0])):
        for gen in GENERATORS[c["kind"]]:
            presets = (RETRIEVAL_PRESETS[gen] if c["kind"] == "retrieval"
                       else KIND_PRESETS.get(c["kind"]) or PRESETS[gen])
            for label, decoding in presets:
                out.append(Offer(system_name(label, name, bool(c.get("default"))), gen, name, decoding,
                                 c.get("dataset", "t2m"), tuple(holders)))
    return out


def study_generator(study: Study) -> str:
    return System.Generator.MOTION2TEXT if study.kind == Study.Kind.CAPTION_RANKING else System.Generator.TEXT2MOTION


def offers_for(study: Study, inventories: dict[str, dict]) -> list[Offer]:
    """The offers that fit the study: its direction, and for caption ranking its clips' data set."""
    gen = study_generator(study)
    skeletons = set(study.items.regular().exclude(motion=None).values_list("motion__skeleton", flat=True))
    datasets = {DATASET_OF_SKELETON.get(s, s) for s in skeletons}
    fitting = [o for o in offers(inventories) if o.generator == gen]
    if gen == System.Generator.MOTION2TEXT and datasets:
        fitting = [o for o in fitting if o.dataset in datasets]
    registered = {(o.checkpoint, o.name) for o in fitting}
    for s in System.objects.filter(kind=System.Kind.BUILTIN, generator=gen).order_by("name"):
        if (s.checkpoint, s.name) not in registered:  # registered earlier; no worker holds it right now
            fitting.append(Offer(s.name, gen, s.checkpoint, s.decoding, "", ()))
    return fitting


def system_for(offer: Offer) -> System:
    """The System row behind an offer (created on first use; an existing name must match its checkpoint)."""
    system, created = System.objects.get_or_create(
        name=offer.name, defaults={"kind": System.Kind.BUILTIN, "generator": offer.generator,
                                   "checkpoint": offer.checkpoint, "decoding": offer.decoding,
                                   "description": f"{offer.generator} with {offer.checkpoint}, {offer.decoding}"})
    if not created and (system.kind != System.Kind.BUILTIN or system.checkpoint != offer.checkpoint):
        raise ValueError(f"a system called “{offer.name}” already exists and is not this built-in system")
    return system
