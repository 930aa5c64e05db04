"""The generation service end to end: a private Redis, a real model worker process holding tiny checkpoints,
a real web-queue worker process storing on the test database; the researcher drives it through the pages."""
import time

import numpy as np
import pytest
from django.db import connection

from backend.generation.models import GenerationBatch, GenerationJob
from backend.studies.models import Candidate, MotionClip, Study, System
from tests.fixtures import accounts, tiny_models
from tests.fixtures.services import (
    database_url,
    kill_tree,
    start_models_worker,
    start_redis,
    start_web_worker,
    stop,
    wait_job,
)
from tests.fixtures.studies import caption_study, motion_study

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    base = tmp_path_factory.mktemp("gen")
    return {"ckpt": tiny_models.build(base / "checkpoints"), "media": base / "media", "logs": base}


@pytest.fixture(scope="module")
def redis_gen(paths):
    proc, url = start_redis(paths["logs"])
    yield url
    stop(proc, timeout=10)


@pytest.fixture(scope="module")
def models(redis_gen, paths):
    procs = {"a": start_models_worker(redis_gen, paths["ckpt"], paths["media"], paths["logs"] / "models-a.log")}
    yield procs
    for p in procs.values():
        if p.poll() is None:
            stop(p)


@pytest.fixture
def services(models, redis_gen, paths, settings, transactional_db, request):
    """Both workers up on the same Redis; the web worker on this test's database (queueing previews of what it
    stores only for tests marked ``previews``: renders are slow on a small box)."""
    settings.MEDIA_ROOT = paths["media"]
    web = start_web_worker(redis_gen, database_url(connection), paths["media"], paths["logs"] / "web.log",
                           previews=request.node.get_closest_marker("previews") is not None)
    yield models
    stop(web)


@pytest.fixture
def researcher(django_user_model, client):
    user = accounts.researcher("ada")
    client.force_login(user)
    return user


def offer_key(client, study, checkpoint, label):
    html = client.get(f"/studies/{study.slug}/").content.decode()
    key = f"{checkpoint}|{label} ({checkpoint})"
    assert f'value="{key}"' in html, html[html.find('id="generation"'):][:3000]
    return key


def test_caption_study_is_filled_by_the_model_worker(services, researcher, client):
    study = caption_study(researcher, n=5)
    key = offer_key(client, study, tiny_models.M2T, "TM2T beam 2")
    r = client.post(f"/generation/studies/{study.slug}/generate/", {"offer": key})
    assert r.status_code == 302
    job = GenerationJob.objects.get(study=study)
    study.refresh_from_db()
    assert study.status in (Study.Status.GENERATING, Study.Status.READY)
    seen = wait_job(client, job)
    assert seen[-1]["state"] == "done", seen[-1]
    assert seen[-1]["done"] == seen[-1]["total"] == 5 and seen[-1]["stored"] == 5
    beam = System.objects.get(name=f"TM2T beam 2 ({tiny_models.M2T})")
    cands = Candidate.objects.filter(item__study=study, system=beam)
    assert cands.count() == 5 and all(c.text.strip() for c in cands)
    study.refresh_from_db()
    assert study.status == Study.Status.READY
    html = client.get(f"/studies/{study.slug}/").content.decode()
    assert "no item lacks it" in html


@pytest.mark.previews
def test_motion_study_is_filled_and_previews_are_queued(services, researcher, client, paths):
    from backend.studies import previews

    study = motion_study(researcher, ["a person walks forward", "the man turns left", "a person jumps",
                                      "123 ???"])
    key = offer_key(client, study, tiny_models.T2M, "TM2T text2motion sample")
    client.post(f"/generation/studies/{study.slug}/generate/", {"offer": key})
    job = GenerationJob.objects.get(study=study)
    seen = wait_job(client, job)
    last = seen[-1]
    assert last["state"] == "done" and last["stored"] == 4
    assert last["failed_items"] == 1 and last["item_errors"][0]["label"] == "d3"
    assert "no words" in last["item_errors"][0]["error"]
    cands = list(Candidate.objects.filter(item__study=study).select_related("motion"))
    assert len(cands) == 3 and all(c.motion and c.motion.n_joints == 22 and c.motion.n_frames >= 4 for c in cands)
    joints = np.load(paths["media"] / cands[0].motion.joints.name, allow_pickle=False)
    assert joints.dtype == np.float32 and joints.shape == (cands[0].motion.n_frames, 22, 3)
    for c in cands:  # a render was queued (or already done) for each generated clip
        c.motion.refresh_from_db()
        assert previews.refresh(c.motion) in ("queued", "ready"), c.motion.preview_error
    study.refresh_from_db()
    assert study.status == Study.Status.DRAFT  # d3 still lacks a candidate: not ready to publish
    html = client.get(f"/studies/{study.slug}/").content.decode()
    assert "refused by the model" in html and "no words" in html


def test_a_missing_checkpoint_fails_with_its_name_and_can_be_retried(services, researcher, client):
    study = caption_study(researcher, n=2, slug="miss")
    ghost = System.objects.create(name="Ghost", kind=System.Kind.BUILTIN, generator=System.Generator.MOTION2TEXT,
                                  checkpoint="nowhere/m2t_missing", decoding={"method": "greedy"})
    from backend.generation import jobs

    job = jobs.start_for_study(study, ghost, researcher)
    last = wait_job(client, job)[-1]
    assert last["state"] == "failed" and "nowhere/m2t_missing" in last["error"] and last["can_retry"]
    assert "CheckpointError" in last["error"]
    html = client.get(f"/studies/{study.slug}/").content.decode()
    assert "nowhere/m2t_missing" in html and ">Retry</button>" in html
    study.refresh_from_db()
    assert study.status == Study.Status.DRAFT
    r = client.post(f"/generation/jobs/{job.uid}/retry/", HTTP_ACCEPT="application/json")
    assert r.json()["resent"] == 1
    assert wait_job(client, job)[-1]["state"] == "failed"
    assert GenerationBatch.objects.get(job=job).attempts == 2


def test_a_result_delivered_twice_is_stored_once(services, researcher, client):
    from backend.celery import app
    from backend.generation import jobs

    study = caption_study(researcher, n=3, slug="twice")
    system = System.objects.create(name="greedy tiny", kind=System.Kind.BUILTIN,
                                   generator=System.Generator.MOTION2TEXT, checkpoint=tiny_models.M2T,
                                   decoding={"method": "greedy"})
    job = jobs.start_for_study(study, system, researcher)
    wait_job(client, job)
    batch = GenerationBatch.objects.get(job=job)
    result = app.AsyncResult(batch.task_id).get(timeout=10)
    again = app.send_task("generation.store_batch", args=[result], kwargs={"batch_id": batch.pk}, queue="web")
    assert again.get(timeout=30)["duplicate"] is True
    assert Candidate.objects.filter(item__study=study, system=system).count() == 3
    job.refresh_from_db()
    assert job.stored == 3


def test_sigkill_mid_batch_then_a_new_worker_completes_exactly_once(services, researcher, client, redis_gen, paths):
    from backend.generation import jobs

    texts = [f"a person {w} forward" for w in ("walks", "runs", "jumps", "steps")] * 60  # 240 items
    study = motion_study(researcher, texts, slug="kill")
    system = System.objects.create(name="kill t2m", kind=System.Kind.BUILTIN, generator=System.Generator.TEXT2MOTION,
                                   checkpoint=tiny_models.T2M, decoding={"top_k": 10})
    job = jobs.start_for_study(study, system, researcher)
    assert job.batches.count() == 8
    deadline = time.time() + 120
    while time.time() < deadline:  # wait until the worker is inside a batch and has reported progress
        body = client.get(f"/generation/jobs/{job.uid}.json").json()
        if any(b.get("celery_state") == "PROGRESS" and b["done"] < b["size"] for b in body["batches"]):
            break
        time.sleep(0.05)
    else:
        raise AssertionError("the batch never reported progress")
    stored_before = body["stored"]
    kill_tree(services["a"])
    assert stored_before < 240
    services["a"] = start_models_worker(redis_gen, paths["ckpt"], paths["media"], paths["logs"] / "models-b.log",
                                        name="b")
    last = wait_job(client, job, timeout=240)[-1]
    assert last["state"] == "done", last
    assert last["stored"] == 240
    per_item = Candidate.objects.filter(item__study=study, system=system).values_list("item_id", flat=True)
    assert len(per_item) == len(set(per_item)) == 240
    assert MotionClip.objects.filter(candidates__system=system).count() == 240
    assert GenerationBatch.objects.filter(job=job, state="stored").count() == 8


def test_health_lists_queues_workers_and_their_checkpoints(services, client):
    body = client.get("/health/", HTTP_ACCEPT="application/json").json()
    assert body["status"] == "ok" and body["redis"]["ok"] and body["database"]["ok"]
    for queue in ("interactive", "batch"):
        (models_worker,) = body["workers"]["queues"][queue]
        assert {tiny_models.M2T, tiny_models.T2M} <= {c["name"] for c in models_worker["checkpoints"]}
    assert len(body["workers"]["queues"]["render"]) == len(body["workers"]["queues"]["web"]) == 1
    assert set(body["redis"]["waiting"]) == {"interactive", "batch", "render", "web"}
    html = client.get("/health/").content.decode()
    assert tiny_models.M2T in html and "Queue <code>web</code> (storing results, aggregation): 1 worker" in html


def test_a_request_without_a_study_is_stored_by_the_web_queue_and_polled(services, client):
    """The demo's path: one message on the interactive queue, stored by the web queue, read by polling."""
    from backend.generation import jobs

    job = jobs.start_request("demo.generate", {"texts": ["a person walks forward"], "n_samples": 2, "seed": 1,
                                               "checkpoint": tiny_models.T2M})
    assert job.queue == "interactive"
    last = wait_job(client, job)[-1]  # anyone holding the job id may poll it (the visitor is not logged in)
    assert last["state"] == "done", last
    (out,) = last["outputs"]
    motions = out["texts"][0]["motions"]
    assert len(motions) == 2 and all("joints" not in m for m in motions)  # stored as clips, not kept inline
    clip = MotionClip.objects.get(uid=motions[0]["clip"])
    from django.core.files.storage import default_storage

    from backend.studies.clip_views import mclip_name

    assert default_storage.exists(mclip_name(clip))  # encoded by the web queue: the player's request is a file read
    job2 = jobs.start_request("demo.describe", {"joints_path": clip.joints.name, "checkpoint": tiny_models.M2T,
                                                "n_samples": 2, "seed": 0})
    last = wait_job(client, job2)[-1]
    assert last["state"] == "done", last
    assert last["outputs"][0]["beam"] and len(last["outputs"][0]["samples"]) == 2
