"""Every clip that enters a study gets its pyrender preview: seeding and imports queue
`worker.render_preview` on the `models` queue, a real worker renders it, and the clip then serves its
poster and video (and the player markup points at them)."""
import time

import pytest
import redis
from django.core.management import call_command

from backend.celery import app as backend_app
from backend.celery_settings import INSTALLATION
from backend.studies import player_markup, previews
from backend.studies.models import MotionClip, Study
from tests.services import point_app_at

pytestmark = [pytest.mark.integration, pytest.mark.django_db(transaction=True)]
MODELS_QUEUE = f"{INSTALLATION}:models"  # Redis key of the `models` queue (keys carry the installation prefix)


@pytest.fixture
def on_redis(redis_url, settings, tmp_path):
    settings.VAR = tmp_path
    settings.PREVIEWS_ON_IMPORT = True
    old = backend_app.conf.broker_url, backend_app.conf.result_backend
    point_app_at(backend_app, redis_url)
    redis.Redis.from_url(redis_url).delete(MODELS_QUEUE)
    yield redis_url
    point_app_at(backend_app, *old)


def test_seeding_queues_one_render_per_clip(on_redis, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    call_command("seed_demo")
    study = Study.objects.get(slug="demo-captions")
    clips = list(previews.study_clips(study))
    assert clips, "the demo study shows motions"
    assert {c.preview_state for c in clips} == {"queued"} and all(c.preview_task_id for c in clips)
    assert redis.Redis.from_url(on_redis).llen(MODELS_QUEUE) == len(clips)  # one message each, nothing rendered yet
    html = player_markup.motion_player(clips[0])
    assert "being made" in html and "data-fallback-video" not in html
    call_command("seed_demo")  # idempotent: nothing queued twice
    assert redis.Redis.from_url(on_redis).llen(MODELS_QUEUE) == len(clips)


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


@pytest.mark.slow
def test_a_real_worker_renders_the_queued_preview(on_redis, models_worker, shared_media, client):
    from django.core.files.base import ContentFile

    from tests.backend.studies.motion_files import fk_joints, npy_bytes

    clip = MotionClip(skeleton="humanml3d", fps=20, n_frames=12, n_joints=22, sha256="0" * 64)
    clip.joints.save("c.npy", ContentFile(npy_bytes(fk_joints(12))), save=False)
    clip.save()
    shared_media.append(clip)
    assert previews.queue_preview(clip) == "queued"
    deadline = time.time() + 240
    while previews.refresh(clip) == "queued" and time.time() < deadline:
        time.sleep(0.5)
    assert clip.preview_state == "ready", clip.preview_error
    assert previews.queue_preview(clip) == "ready"  # nothing sent again
    html = player_markup.motion_player(clip)
    assert f'poster="/clips/{clip.uid}.png"' in html and f'data-fallback-video="/clips/{clip.uid}.mp4"' in html
    assert client.get(f"/clips/{clip.uid}.png").status_code == 200
    assert b"ftyp" in b"".join(client.get(f"/clips/{clip.uid}.mp4").streaming_content)[:16]


@pytest.mark.slow
def test_a_failed_render_is_recorded_with_its_reason(on_redis, models_worker, shared_media):
    import numpy as np
    from django.core.files.base import ContentFile

    from tests.backend.studies.motion_files import fk_joints, npy_bytes

    joints = fk_joints(8)
    joints[2, 3, 1] = np.nan
    clip = MotionClip(skeleton="humanml3d", fps=20, n_frames=8, n_joints=22, sha256="0" * 64)
    clip.joints.save("bad.npy", ContentFile(npy_bytes(joints)), save=False)
    clip.save()
    shared_media.append(clip)
    previews.queue_preview(clip)
    deadline = time.time() + 120
    while previews.refresh(clip) == "queued" and time.time() < deadline:
        time.sleep(0.5)
    assert clip.preview_state == "failed" and "NaN" in clip.preview_error
    assert "No video of this motion could be made" in player_markup.motion_player(clip)
