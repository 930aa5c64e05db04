"""Backend side of the generation service without a broker: offers from worker inventories, idempotent
storing of a worker's JSON result, job state transitions and the job endpoint's permissions."""
import pytest

from backend.generation import jobs, storing, systems
from backend.generation.models import GenerationBatch, GenerationJob
from backend.studies.models import Candidate, MotionClip, Study, System
from tests.fixtures import accounts, studies
from tests.fixtures.clips import clip_joints
from worker.motion.wire import encode_joints

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

INVENTORY = {"models-x@a": {"worker": "models-x@a", "root": "/ck", "checkpoints": [
    {"name": "demo/m2t", "kind": "motion2text", "dataset": "t2m", "official": False, "default": True, "loaded": False},
    {"name": "kit/M2T", "kind": "motion2text", "dataset": "kit", "official": True, "default": False, "loaded": False},
    {"name": "demo/t2m", "kind": "text2motion", "dataset": "t2m", "official": False, "default": True, "loaded": True},
    {"name": "demo/retrieval", "kind": "retrieval", "dataset": "t2m", "official": False, "default": False,
     "loaded": False},
]}}


@pytest.fixture(autouse=True)
def _media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path


@pytest.fixture
def owner(django_user_model):
    return accounts.researcher("ada")


def motion_study(owner, n=3):
    study = studies.motion_study(owner, ["a person walks"] * n, slug="m", status=Study.Status.GENERATING)
    return study, list(study.items.order_by("pk"))


def test_offers_follow_the_study_direction_and_name_default_checkpoints_plainly(owner):
    names = {o.name for o in systems.offers(INVENTORY)}
    assert {"TM2T beam 2", "TM2T top-k 3", "TM2T text2motion sample", "TM2T beam 2 (kit/M2T)",
            "Retrieval: nearest caption (demo/retrieval)", "Retrieval: nearest motion (demo/retrieval)"} <= names
    study, _ = motion_study(owner)
    assert {o.generator for o in systems.offers_for(study, INVENTORY)} == {"text2motion"}
    offer = next(o for o in systems.offers(INVENTORY) if o.name == "TM2T beam 2")
    system = systems.system_for(offer)
    assert system.kind == "builtin" and system.checkpoint == "demo/m2t" and system.decoding["method"] == "beam"
    assert systems.system_for(offer) == system
    with pytest.raises(jobs.GenerationRefused, match="this study needs"):
        jobs.start_for_study(study, system, owner)


def _job_with_batch(study, system, items):
    job = GenerationJob.objects.create(study=study, system=system, task_name="worker.generate",
                                       checkpoint="demo/t2m", total=len(items))
    batch = GenerationBatch.objects.create(job=job, index=0, request_ids=[str(i.pk) for i in items])
    return job, batch


def test_a_result_stored_twice_creates_each_candidate_once(owner):
    study, items = motion_study(owner, n=4)
    system = System.objects.create(name="gen", kind="builtin", generator="text2motion", checkpoint="demo/t2m")
    job, batch = _job_with_batch(study, system, items)
    motion = encode_joints(clip_joints(0))
    huge = encode_joints(clip_joints(1) * 9)
    result = {"items": [{"request_id": str(items[0].pk), "motions": [motion], "error": None},
                        {"request_id": str(items[1].pk), "motions": [motion], "error": None},
                        {"request_id": str(items[2].pk), "motions": [], "error": "is empty"},
                        {"request_id": str(items[3].pk), "motions": [huge], "error": None}],
              "model_seconds": 1.5, "worker": "models-x@a"}
    first = storing.store(batch.pk, result)
    assert first["stored"] == 2 and first["errors"] == 2 and len(first["clips"]) == 2
    assert storing.store(batch.pk, result)["duplicate"] is True
    assert Candidate.objects.filter(system=system).count() == 2
    job.refresh_from_db()
    assert job.stored == 4 and job.item_errors[0] == {"request_id": str(items[2].pk), "label": "d2", "error": "is empty"}
    assert job.item_errors[1]["label"] == "d3" and "more than 3 m" in job.item_errors[1]["error"]
    jobs.finish_if_done(job.pk)
    job.refresh_from_db()
    study.refresh_from_db()
    assert job.state == "done" and job.finished_at
    assert study.status == Study.Status.DRAFT  # items still lack candidates: not ready
    assert not storing.record_failure(batch.pk, "late failure")  # a stored batch stays stored


def test_failed_batches_fail_the_job_with_their_reason(owner):
    study, items = motion_study(owner, n=1)
    system = System.objects.create(name="gen", kind="builtin", generator="text2motion", checkpoint="x")
    job, batch = _job_with_batch(study, system, items)
    assert storing.record_failure(batch.pk, "CheckpointError: no checkpoint called 'x'")
    jobs.finish_if_done(job.pk)
    job.refresh_from_db()
    assert job.state == "failed" and "'x'" in job.error


def test_job_endpoint_is_for_researchers_unless_the_job_has_no_study(owner, client, django_user_model):
    study, items = motion_study(owner, n=1)
    system = System.objects.create(name="gen", kind="builtin", generator="text2motion", checkpoint="x")
    job, _ = _job_with_batch(study, system, items)
    # A study's job is for those who may view the study (docs/security.md): others are told there is none.
    assert client.get(f"/generation/jobs/{job.uid}.json").status_code == 404
    stored = {"checkpoint": "demo/t2m", "texts": [{"text": "a person walks",
                                                   "motions": [{"clip": "6f1c0b9e-1111-4a4a-9b9b-123456789abc"}]}]}
    demo = GenerationJob.objects.create(task_name="demo.generate", queue="interactive", checkpoint="demo/t2m",
                                        total=1, outputs=[stored])
    body = client.get(f"/generation/jobs/{demo.uid}.json").json()  # anyone holding a study-less job's id
    assert body["outputs"] == [stored] and body["queue"] == "interactive"
    client.force_login(owner)
    body = client.get(f"/generation/jobs/{job.uid}.json").json()
    assert body["study"] == "m" and body["total"] == 1 and body["state"] == "queued"


def test_a_visitor_result_is_stored_whole_with_its_motions_as_clips():
    """A study-less job (the visitor demo's): each plausible motion becomes a clip named in the output in place
    of its array; an implausible one becomes its text's error, and the other texts are kept."""
    job = GenerationJob.objects.create(task_name="demo.generate", checkpoint="demo/t2m", total=1)
    batch = GenerationBatch.objects.create(job=job, index=0, request_ids=["0"])
    result = {"texts": [{"text": "a person walks", "motions": [{"joints": encode_joints(clip_joints(0)), "n_tokens": 3}]},
                        {"text": "a person flies", "motions": [{"joints": encode_joints(clip_joints(1) * 9)}]}],
              "model_seconds": 0.5}
    stored = storing.store(batch.pk, result)
    assert stored["stored"] == 1 and stored["errors"] == 0 and len(stored["clips"]) == 1
    job.refresh_from_db()
    walks, flies = job.outputs[0]["texts"]
    clip = MotionClip.objects.get(pk=stored["clips"][0])
    assert walks["motions"] == [{"n_tokens": 3, "clip": str(clip.uid)}] and clip.source.startswith("demo (demo/t2m)")
    assert flies["motions"] == [] and "could not be used" in flies["error"]
