"""Every clip that enters a study gets its pyrender preview: seeding and imports queue
`worker.render_preview` on the `render` queue (once per motion: clips with the same content hash share one
render), a real worker renders it, and the clip then serves its poster and video (and the player markup
points at them)."""
import hashlib

import pytest
import redis
from celery.result import AsyncResult
from django.core.management import call_command

from backend.celery import app as backend_app
from backend.studies import player_markup, previews
from backend.studies.models import MotionClip, Study
from tests.fixtures.services import point_app_at
from worker.celery_config import INSTALLATION

pytestmark = [pytest.mark.integration, pytest.mark.django_db(transaction=True)]
RENDER_QUEUE = f"{INSTALLATION}:render"  # Redis key of the `render` queue (keys carry the installation prefix)


@pytest.fixture
def on_redis(redis_url, settings, tmp_path):
    settings.VAR = tmp_path
    settings.PREVIEWS_ON_IMPORT = True
    old = backend_app.conf.broker_url, backend_app.conf.result_backend
    point_app_at(backend_app, redis_url)
    redis.Redis.from_url(redis_url).delete(RENDER_QUEUE)
    yield redis_url
    # Renders this test queued and no worker took must not reach the session's worker in a later test (their
    # clips and files are gone by then).
    redis.Redis.from_url(redis_url).delete(RENDER_QUEUE)
    point_app_at(backend_app, *old)


@pytest.fixture
def unconsumed_redis(on_redis):
    """Another database of the same Redis server: no worker consumes its queues (the session's worker may be
    running already, and would take the messages this test counts)."""
    url = on_redis.rsplit("/", 1)[0] + "/15"
    point_app_at(backend_app, url)
    redis.Redis.from_url(url).flushdb()
    yield url
    redis.Redis.from_url(url).flushdb()
    point_app_at(backend_app, on_redis)


def test_seeding_queues_one_render_per_motion(unconsumed_redis, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    call_command("seed_example_study")
    study = Study.objects.get(slug="demo-captions")
    clips = list(previews.study_clips(study))
    assert clips, "the demo study shows motions"
    assert {c.preview_state for c in clips} == {"queued"} and all(c.preview_task_id for c in clips)
    motions = {previews.content_key(c) for c in clips}
    assert None not in motions
    # one message per motion, nothing rendered yet; twins wait on their motion's render
    assert redis.Redis.from_url(unconsumed_redis).llen(RENDER_QUEUE) == len(motions)
    assert len({c.preview_task_id for c in clips}) == len(motions)
    html = player_markup.motion_player(clips[0])
    assert "being made" in html and "data-fallback-video" not in html
    call_command("seed_example_study")  # idempotent: nothing queued twice
    assert redis.Redis.from_url(unconsumed_redis).llen(RENDER_QUEUE) == len(motions)


@pytest.fixture
def shared_media(settings):
    """The worker process resolves storage names against the default MEDIA_ROOT, so these tests use it
    too and remove what they wrote."""
    from worker.render.preview import media_root

    assert media_root().resolve() == settings.MEDIA_ROOT.resolve()
    made = []
    yield made
    for clip in made:
        clip.joints.delete(save=False)
        for ext in previews.FORMATS:
            (settings.MEDIA_ROOT / previews.preview_name(clip, ext)).unlink(missing_ok=True)


def _clip(shared_media, joints, name: str) -> MotionClip:
    from django.core.files.base import ContentFile

    from tests.backend.studies.motion_files import npy_bytes

    data = npy_bytes(joints)
    clip = MotionClip(skeleton="humanml3d", fps=20, n_frames=len(joints), n_joints=22,
                      sha256=hashlib.sha256(data).hexdigest())
    clip.joints.save(name, ContentFile(data), save=False)
    clip.save()
    shared_media.append(clip)
    return clip


def _render_finished(clip, timeout: float):
    """Wait for the event the test needs: the worker has stored the render's result, which it does only after
    every file is in place. Polling the clip's state instead raced the worker's writes: the MP4 used to be
    written (and the clip then counted as ready) before the GIF and the poster, and under a loaded full suite
    the GIF's encoding left a poll enough time to land in between."""
    AsyncResult(clip.preview_task_id, app=backend_app).get(timeout=timeout, propagate=False)


@pytest.mark.slow
def test_a_real_worker_renders_the_queued_preview(on_redis, models_worker, shared_media, client):
    from tests.backend.studies.motion_files import fk_joints

    clip = _clip(shared_media, fk_joints(12), "c.npy")
    assert previews.queue_preview(clip) == "queued"
    _render_finished(clip, timeout=240)
    assert previews.refresh(clip) == "ready", clip.preview_error
    assert previews.queue_preview(clip) == "ready"  # nothing sent again
    html = player_markup.motion_player(clip)
    assert f'poster="/clips/{clip.uid}.png"' in html and f'data-fallback-video="/clips/{clip.uid}.mp4"' in html
    assert client.get(f"/clips/{clip.uid}.png").status_code == 200
    assert b"ftyp" in b"".join(client.get(f"/clips/{clip.uid}.mp4").streaming_content)[:16]

    # the same motion in another clip (another study, say): no second render, the files are linked at once
    twin = _clip(shared_media, fk_joints(12), "twin.npy")
    assert previews.queue_preview(twin) == "ready" and twin.preview_task_id == ""
    assert f'poster="/clips/{twin.uid}.png"' in player_markup.motion_player(twin)
    assert b"".join(client.get(f"/clips/{twin.uid}.png").streaming_content) == \
        b"".join(client.get(f"/clips/{clip.uid}.png").streaming_content)


@pytest.mark.slow
def test_a_failed_render_is_recorded_with_its_reason(on_redis, models_worker, shared_media):
    import numpy as np

    from tests.backend.studies.motion_files import fk_joints

    joints = fk_joints(8)
    joints[2, 3, 1] = np.nan
    clip = _clip(shared_media, joints, "bad.npy")
    previews.queue_preview(clip)
    _render_finished(clip, timeout=120)
    assert previews.refresh(clip) == "failed" and "NaN" in clip.preview_error
    assert "No video of this motion could be made" in player_markup.motion_player(clip)
