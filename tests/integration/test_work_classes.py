"""The work classes as make run starts them, one worker process each (interactive, batch, render) plus the web
worker, on a private Redis and the test database: a visitor's request never depends on the batch or render
workers, a render worker killed mid-render costs only a delay, and a dead interactive worker is the demo's
friendly 503 until it is back."""
import io
import json
import time

import numpy as np
import pytest
from django.core.files.base import ContentFile
from django.db import connection
from django.test import Client

from backend.generation import jobs
from backend.studies import previews
from backend.studies.models import MotionClip, System
from tests.fixtures import accounts, tiny_models
from tests.fixtures.clips import clip_joints
from tests.fixtures.services import (
    database_url,
    kill_tree,
    live_workers,
    start_models_worker,
    start_redis,
    start_web_worker,
    stop,
    wait_job,
)
from tests.fixtures.studies import motion_study
from tests.fixtures.tiny_models import build_demo_root

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    base = tmp_path_factory.mktemp("classes")
    ckpt = tiny_models.build(base / "checkpoints")
    build_demo_root(ckpt)  # demo/t2m, demo/m2t beside the tiny study checkpoints
    return {"ckpt": ckpt, "media": base / "media", "logs": base}


@pytest.fixture
def stack(paths, settings, transactional_db, django_user_model):
    from django.core.cache import cache

    proc_redis, url = start_redis(paths["logs"])
    settings.MEDIA_ROOT = paths["media"]
    cache.clear()  # the rate limits count per address in the cache
    procs = {}
    try:
        for q in ("interactive", "batch", "render"):
            procs[q] = start_models_worker(url, paths["ckpt"], paths["media"], paths["logs"] / f"{q}.log", name="",
                                           queues=q)
        procs["web"] = start_web_worker(url, database_url(connection), paths["media"], paths["logs"] / "web.log",
                                        previews=True)
        yield {"url": url, "procs": procs, "researcher": accounts.researcher("ada")}
    finally:
        for p in procs.values():
            if p.poll() is None:
                stop(p)
        stop(proc_redis, timeout=10)


def _long_clip(n_frames=400) -> MotionClip:
    t = np.linspace(0, 8 * np.pi, n_frames, dtype=np.float32)
    joints = np.tile(clip_joints(0)[:1], (n_frames, 1, 1))
    joints[:, :, 0] += 0.3 * np.sin(t)[:, None]
    buf = io.BytesIO()
    np.save(buf, joints.astype(np.float32), allow_pickle=False)
    clip = MotionClip(skeleton="humanml3d", fps=20, n_frames=n_frames, n_joints=22, sha256="f" * 64)
    clip.joints.save("long.npy", ContentFile(buf.getvalue()), save=False)
    clip.save()
    return clip


def _demo(client, text, seed):
    return client.post("/demo/api/generate", json.dumps({"text": text, "seed": seed}),
                       content_type="application/json")


def _finish(client, body, timeout=60):
    assert "status" in body, body
    deadline = time.time() + timeout
    while body["status"] in ("queued", "running"):
        assert time.time() < deadline, body
        time.sleep(0.05)
        body = client.get(body["poll"]).json()
    return body


def _wait(predicate, seconds, what):
    deadline = time.time() + seconds
    while time.time() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    raise AssertionError(what)


def test_render_worker_killed_mid_render_costs_only_a_delay(stack, paths):
    clip = _long_clip()
    assert previews.queue_preview(clip) == "queued"

    def rendering():
        state, _info = previews._task_state(MotionClip.objects.get(pk=clip.pk).preview_task_id)
        return state == "PROGRESS"

    _wait(rendering, 90, "the render never reported progress")
    kill_tree(stack["procs"]["render"])

    # The visitor and the researcher go on: neither waits on the render queue.
    visitor = Client(REMOTE_ADDR="203.0.113.50")
    t0 = time.perf_counter()
    done = _finish(visitor, _demo(visitor, "a person walks forward", 1).json())
    assert done["status"] == "done" and done["texts"][0]["motions"], done
    assert time.perf_counter() - t0 < 30
    study = motion_study(stack["researcher"], ["a person walks forward", "a person jumps"], slug="go-on")
    system = System.objects.create(name="t2m", kind=System.Kind.BUILTIN, generator=System.Generator.TEXT2MOTION,
                                   checkpoint=tiny_models.T2M, decoding={"top_k": 10})
    job = jobs.start_for_study(study, system, stack["researcher"])
    assert job.queue == "batch"
    researcher = Client()
    researcher.force_login(stack["researcher"])
    assert wait_job(researcher, job)[-1]["state"] == "done"

    # A new render worker picks the killed render up again (late acks: the message comes back) and finishes it.
    stack["procs"]["render"] = start_models_worker(stack["url"], paths["ckpt"], paths["media"],
                                                   paths["logs"] / "render-2.log", name="2", queues="render")
    _wait(lambda: previews.refresh(MotionClip.objects.get(pk=clip.pk)) == "ready", 180,
          "the preview did not complete after the render worker came back")
    assert previews.has_preview(MotionClip.objects.get(pk=clip.pk), "mp4")


def test_a_dead_interactive_worker_is_a_friendly_503_until_it_is_back(stack, paths):
    visitor = Client(REMOTE_ADDR="203.0.113.51")
    assert _finish(visitor, _demo(visitor, "a person waves", 2).json())["status"] == "done"
    kill_tree(stack["procs"]["interactive"])
    _wait(lambda: not any("interactive" in e["queues"] for e in live_workers(stack["url"]).values()), 30,
          "the killed worker stayed in the inventory")
    refused = _demo(visitor, "a person waves", 3)
    assert refused.status_code == 503 and int(refused["Retry-After"]) > 0
    assert "not running" in refused.json()["error"]
    assert visitor.get("/demo/api/health").json()["workers_up"] is False
    # The batch worker does not stand in for it: interactive work has its own process.
    stack["procs"]["interactive"] = start_models_worker(stack["url"], paths["ckpt"], paths["media"],
                                                        paths["logs"] / "interactive-2.log", name="2",
                                                        queues="interactive")
    back = _demo(visitor, "a person waves", 3)
    assert back.status_code in (200, 202), back.content
    assert _finish(visitor, back.json())["status"] == "done"
