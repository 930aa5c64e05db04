"""The visitor demo through HTTP against a real `models` worker (tiny random-weight demo checkpoints): text →
motion, caching, fair use, downloads, motion → text for generated, corpus and uploaded motions, bad input."""
import io
import json
import time

import numpy as np
import pytest
from django.test import Client

from backend.demo.models import DemoMotion, DemoRequest
from worker.motion import clip_format
from worker.motion.bvh import bvh_to_joints, joints_to_bvh, parse_bvh
from worker.render.synthetic import walking_figure

pytestmark = [pytest.mark.integration, pytest.mark.django_db(transaction=True)]


def post(client, url, data, **extra):
    return client.post(url, json.dumps(data), content_type="application/json", **extra)


def finish(client, body, timeout=60):
    deadline = time.time() + timeout
    while body["status"] in ("queued", "running"):
        assert time.time() < deadline, body
        time.sleep(0.05)
        body = client.get(body["poll"]).json()
    return body


@pytest.fixture
def client(demo_backend):
    return Client(REMOTE_ADDR="203.0.113.7")


def test_generate_play_download_and_describe(client):
    resp = post(client, "/demo/api/generate", {"text": "a person walks forward then waves", "samples": 2, "seed": 3})
    assert resp.status_code in (200, 202), resp.content
    assert resp["X-Demo-Cache"] == "miss"
    body = finish(client, resp.json())
    assert body["status"] == "done", body
    [text] = body["texts"]
    assert text["words"] == ["a", "person", "walk", "forward", "then", "wave"] and text["unknown"] == []
    assert len(text["motions"]) == 2
    m = text["motions"][0]
    clip = clip_format.decode(client.get(m["player"]["data-clip-url"]).content)
    assert clip["joints"].shape == (m["n_frames"], 22, 3) and m["duration_s"] == round(m["n_frames"] / 20, 2)

    joints = np.load(io.BytesIO(client.get(m["downloads"]["npy"]).content), allow_pickle=False)
    assert joints.shape == (m["n_frames"], 22, 3) and joints.dtype == np.float32
    features = np.load(io.BytesIO(client.get(m["downloads"]["features"]).content), allow_pickle=False)
    assert features.shape == (m["n_frames"] - 1, 263)
    bvh = client.get(m["downloads"]["bvh"])
    assert bvh["Content-Disposition"].startswith("attachment;")
    parsed = parse_bvh(bvh.content.decode())
    assert len(parsed.frames) == m["n_frames"] and parsed.fps == 20
    err = np.abs(bvh_to_joints(bvh.content.decode()) - joints)  # BVH keeps one length per bone
    assert err[:, 0].max() < 1e-3 and err.mean() < 0.01  # opens as the same motion: root exact, joints close
    assert client.get(m["downloads"]["mp4"]).status_code == 404  # not rendered yet: says how to ask

    page = client.get(body["url"])
    assert page.status_code == 200 and m["uid"].encode() in page.content

    d = post(client, "/demo/api/describe", {"clip": m["uid"]})
    assert d.status_code in (200, 202), d.content
    d = finish(client, d.json())
    assert d["status"] == "done" and d["captions"]["beam"] and len(d["captions"]["samples"]) == 3


def test_identical_requests_come_from_the_cache(client):
    first = finish(client, post(client, "/demo/api/generate", {"text": "a man jumps twice", "seed": 11}).json())
    n = DemoRequest.objects.count()
    again = post(client, "/demo/api/generate", {"text": "  a man   jumps twice ", "seed": 11})
    assert again.status_code == 200 and again["X-Demo-Cache"] == "hit"
    assert again.json()["uid"] == first["uid"] and again.json()["status"] == "done"
    assert DemoRequest.objects.count() == n
    other = post(client, "/demo/api/generate", {"text": "a man jumps twice", "seed": 12})
    assert other["X-Demo-Cache"] == "miss" and other.json()["uid"] != first["uid"]


def test_rate_limit_per_visitor(client, settings):
    settings.DEMO_RATE_LIMIT, settings.DEMO_QUEUE_CAP_PER_VISITOR = 2, 5
    for seed in (1, 2):
        finish(client, post(client, "/demo/api/generate", {"text": "a person turns left", "seed": seed}).json())
    refused = post(client, "/demo/api/generate", {"text": "a person turns left", "seed": 3})
    assert refused.status_code == 429 and int(refused["Retry-After"]) > 0
    assert "2 requests in the last 10 minutes" in refused.json()["error"]
    assert post(client, "/demo/api/generate", {"text": "a person turns left", "seed": 1}).status_code == 200  # cached
    other = Client(REMOTE_ADDR="198.51.100.9")
    assert post(other, "/demo/api/generate", {"text": "a person turns left", "seed": 3}).status_code in (200, 202)


def test_queue_cap_per_visitor_and_overall(client, settings):
    from backend.demo.fairuse import visitor_id

    class Req:
        META = {"REMOTE_ADDR": "203.0.113.7"}
        headers = {}
    from backend.generation.models import GenerationJob

    never_sent = GenerationJob.objects.create(task_name="demo.generate", queue="interactive", total=1)
    DemoRequest.objects.create(kind="generate", key="x", visitor=visitor_id(Req), job=never_sent)
    settings.DEMO_QUEUE_CAP_PER_VISITOR = 1
    resp = post(client, "/demo/api/generate", {"text": "a person walks", "seed": 5})
    assert resp.status_code == 429 and "1 requests waiting" in resp.json()["error"]
    settings.DEMO_QUEUE_CAP_PER_VISITOR, settings.DEMO_QUEUE_CAP = 5, 1
    resp = post(client, "/demo/api/generate", {"text": "a person walks", "seed": 5})
    assert resp.status_code == 503 and "queue is full" in resp.json()["error"]


def test_bad_prompts(client):
    empty = post(client, "/demo/api/generate", {"text": "   "})
    assert empty.status_code == 400 and "empty" in empty.json()["error"]
    assert post(client, "/demo/api/generate", {"text": "walk", "samples": 9}).status_code == 400
    assert "top_k" in post(client, "/demo/api/generate", {"text": "walk", "top_k": "lots"}).json()["error"]

    long = finish(client, post(client, "/demo/api/generate", {"text": ("a person walks forward " * 500)[:10_000]}).json())
    assert long["status"] == "done"
    assert any("10,000 characters; only the first" in n for n in long["notices"]), long["notices"]
    assert any("more were left out" in n for n in long["notices"]), long["notices"]
    assert len(long["texts"][0]["text"]) <= 300

    unknown = finish(client, post(client, "/demo/api/generate", {"text": "florp zibble quux"}).json())
    assert unknown["status"] == "done" and unknown["texts"][0]["motions"] == []
    assert unknown["texts"][0]["error"] == "the model knows none of these words: florp, zibble, quux"
    some = finish(client, post(client, "/demo/api/generate", {"text": "a person walks zorbly"}).json())
    assert any("zorbly" in n and "unknown" in n for n in some["notices"])

    html = '<script>alert("x")</script> a person <b>waves</b>'
    body = finish(client, post(client, "/demo/api/generate", {"text": html}).json())
    page = client.get(body["url"]).content.decode()
    assert "<script>alert" not in page and "<b>waves" not in page  # JSON for the page escapes < and >
    assert "&lt;script&gt;alert" in page  # the server-rendered prompt line is escaped text


def test_describe_corpus_clip_and_uploads(client):
    page = client.get("/demo/").content.decode()
    uid = page.split('<select id="gallery-clip" name="clip"><option value="')[1].split('"')[0]
    d = finish(client, post(client, "/demo/api/describe", {"clip": uid}).json())
    assert d["status"] == "done" and d["source"]["uid"] == uid and d["captions"]["beam"]

    joints = walking_figure("humanml3d", 60, speed=0.5)
    buf = io.BytesIO()
    np.save(buf, joints)
    up = client.post("/demo/api/describe", {"file": _file("walk.npy", buf.getvalue())}, HTTP_ACCEPT="application/json")
    assert up.status_code in (200, 202), up.content
    assert finish(client, up.json())["captions"]["beam"]
    again = client.post("/demo/api/describe", {"file": _file("same.npy", buf.getvalue())}, HTTP_ACCEPT="application/json")
    assert again["X-Demo-Cache"] == "hit"  # the same motion, uploaded again

    bvh = client.post("/demo/api/describe", {"file": _file("walk.bvh", joints_to_bvh(joints).encode())}, HTTP_ACCEPT="application/json")
    assert bvh.status_code in (200, 202), bvh.content
    assert finish(client, bvh.json())["status"] == "done"


def _file(name, data):
    from django.core.files.uploadedfile import SimpleUploadedFile
    return SimpleUploadedFile(name, data)


@pytest.mark.parametrize("name,data,message", [
    ("notes.npy", b"just some text, not an array", "not a NumPy .npy/.npz file"),
    ("evil.npy", b"\x80\x04\x95 pickled", "pickle"),
    ("x.bvh", b"HIERARCHY\nROOT Hips\n{", "x.bvh"),
    ("picture.png", b"\x89PNG\r\n\x1a\n....", "not a NumPy"),
])
def test_uploads_that_are_not_motions(client, name, data, message):
    resp = client.post("/demo/api/describe", {"file": _file(name, data)}, HTTP_ACCEPT="application/json")
    assert resp.status_code == 400 and message in resp.json()["error"], resp.json()
    assert not DemoRequest.objects.filter(kind="describe").exists()


def test_describe_refuses_clips_that_are_not_the_demos(client):
    resp = post(client, "/demo/api/describe", {"clip": "00000000-0000-0000-0000-000000000000"})
    assert resp.status_code == 404 and "no demo motion" in resp.json()["error"]


def test_results_are_stored_once_however_often_polled(client):
    body = post(client, "/demo/api/generate", {"text": "a woman squats", "seed": 21, "samples": 3}).json()
    for _ in range(3):
        client.get(body["poll"] + "?wait=2")
    body = finish(client, body)
    assert DemoMotion.objects.filter(request__uid=body["uid"]).count() == 3


def test_workers_down_is_a_friendly_message(client, monkeypatch, tmp_path):
    from django.core.cache import cache

    from backend.celery import app as backend_app
    from backend.demo import jobs
    from tests.fixtures.services import free_port, point_app_at, start_redis, stop

    proc, url = start_redis(tmp_path)  # a broker no worker listens on
    try:
        point_app_at(backend_app, url)
        monkeypatch.setattr(jobs, "STALL_SECONDS", 0)
        n = DemoRequest.objects.count()
        refused = post(client, "/demo/api/generate", {"text": "a person bows", "seed": 99})
        assert refused.status_code == 503 and int(refused["Retry-After"]) > 0, refused.content
        assert "not running" in refused.json()["error"] and DemoRequest.objects.count() == n  # nothing kept
        # A request queued before its worker went away says so while it waits.
        req = jobs.submit("generate", {"texts": ["a person bows"], "seed": 99}, "v",
                          task_kwargs={"texts": ["a person bows"], "seed": 99})
        body = client.get(f"/demo/api/r/{req.uid}").json()
        assert body["status"] == "queued" and body["queue_position"] >= 1
        assert "model workers are not running" in body["waiting_message"]
        health = client.get("/demo/api/health").json()
        assert health["workers_up"] is False and "not running" in health["message"]
        point_app_at(backend_app, f"redis://127.0.0.1:{free_port()}/0")  # no broker at all
        cache.clear()
        refused = post(client, "/demo/api/generate", {"text": "a person bows", "seed": 100})
        assert refused.status_code == 503 and "try again" in refused.json()["error"].lower()
    finally:
        stop(proc)


def test_landing_page_and_login_stay_reachable(client):
    home = client.get("/").content.decode()
    assert 'class="motion-player landing-example"' in home and 'href="/demo/"' in home
    assert client.get("/accounts/login/").status_code == 200
    assert client.get("/studies/").status_code == 302
    assert client.get("/docs/").status_code == 200 and client.get("/docs/demo").status_code == 200


def test_token_gallery(client):
    page = client.get("/demo/tokens/")
    assert page.status_code == 200
    req = DemoRequest.objects.get(kind="tokens")
    deadline = time.time() + 120
    while req.pending:
        assert time.time() < deadline
        client.get(f"/demo/api/r/{req.uid}?wait=2")
        req.refresh_from_db()
    assert req.status == "done", req.error
    page = client.get("/demo/tokens/").content.decode()
    assert "Token #" in page and "of 32 codebook entries are never used" in page
    url = page.split('data-clip-url="')[1].split('"')[0]
    clip = clip_format.decode(client.get(url).content)
    assert clip["joints"].shape == (4, 22, 3)


@pytest.mark.slow
def test_mp4_and_gif_are_rendered_on_request(client):
    joints = walking_figure("humanml3d", 16, speed=0.5)
    buf = io.BytesIO()
    np.save(buf, joints)
    up = finish(client, client.post("/demo/api/describe", {"file": _file("short.npy", buf.getvalue())}, HTTP_ACCEPT="application/json").json())
    source = up["source"]
    assert client.get(source["downloads"]["gif"]).status_code == 404
    resp = client.post(source["previews"]["render"])
    assert resp.status_code == 202, resp.content
    deadline = time.time() + 240
    status = client.get(source["previews"]["status"]).json()
    while status["preview"] != "ready" or not status["formats"]["gif"]:
        assert time.time() < deadline and status["preview"] != "failed", status  # (a busy worker may miss a ping)
        time.sleep(0.5)
        status = client.get(source["previews"]["status"]).json()
    assert client.post(source["previews"]["render"]).status_code == 200  # done: not rendered again
    mp4 = client.get(source["downloads"]["mp4"])
    assert mp4.status_code == 200, (mp4.content, status)
    assert b"ftyp" in b"".join(mp4.streaming_content)[:16]
    gif = client.get(source["downloads"]["gif"])
    assert b"".join(gif.streaming_content)[:6] in (b"GIF89a", b"GIF87a")


def test_prompt_variants_side_by_side(client):
    page = client.get("/demo/variants/").content.decode()
    assert 'value="a person raises the left hand"' in page and 'value="a person raises both hands"' in page
    texts = ["a person raises the left hand", "a person raises the right hand", "a person raises both hands"]
    body = finish(client, post(client, "/demo/api/generate", {"texts": texts, "seed": 7}).json())
    assert [t["text"] for t in body["texts"]] == texts
    assert all(len(t["motions"]) == 1 for t in body["texts"])
    too_many = post(client, "/demo/api/generate", {"texts": texts * 2})
    assert too_many.status_code == 400 and "1 to 5" in too_many.json()["error"]


def test_without_javascript_forms_lead_to_pages(client):
    resp = client.post("/demo/api/generate", {"text": "a person walks forward", "seed": 41})
    assert resp.status_code == 302 and resp["Location"].startswith("/demo/r/")
    page = client.get(resp["Location"])
    assert page.status_code == 200 and b"a person walks forward" in page.content
    refused = client.post("/demo/api/generate", {"text": "  "})
    assert refused.status_code == 400 and b"the prompt is empty" in refused.content
    assert refused["Content-Type"].startswith("text/html")
