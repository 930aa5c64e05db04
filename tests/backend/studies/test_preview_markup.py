"""What a clip's player markup promises: the video and poster only once they exist, an honest note while a
preview is being made or after it failed, and the poster/video URLs serving the files."""
import pytest
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage
from django.utils import timezone

from backend.studies import player_markup, previews
from backend.studies.models import MotionClip
from tests.backend.studies.motion_files import fk_joints, npy_bytes

pytestmark = pytest.mark.django_db


@pytest.fixture
def clip():
    c = MotionClip(skeleton="humanml3d", fps=20, n_frames=40, n_joints=22, sha256="0" * 64)
    c.joints.save("c.npy", ContentFile(npy_bytes(fk_joints())), save=False)
    c.save()
    return c


def _write_preview(clip, exts=("mp4", "png")):
    for ext in exts:
        default_storage.save(previews.preview_name(clip, ext), ContentFile(b"\0\0\0\x18ftypisom" + b"x" * 2000))


def test_no_preview_yet_points_at_no_video(clip, client):
    html = player_markup.motion_player(clip)
    assert 'data-preview="none"' in html and "data-fallback-video" not in html and "<video" not in html
    assert "No video of this motion has been made yet" in html
    assert client.get(f"/clips/{clip.uid}.mp4").status_code == 404
    assert client.get(f"/clips/{clip.uid}.png").status_code == 404


def test_queued_preview_says_it_is_being_made(clip):
    MotionClip.objects.filter(pk=clip.pk).update(preview_state="queued", preview_task_id="t-1",
                                                 preview_requested_at=timezone.now())
    clip.refresh_from_db()
    html = player_markup.motion_player(clip, label=3)
    assert 'data-preview="queued"' in html and 'data-label="3"' in html
    assert "<noscript><p class=\"mp-note\">A video of this motion is being made" in html
    assert "data-fallback-video" not in html


def test_a_render_that_never_finishes_becomes_a_failure(clip, settings):
    settings.PREVIEW_GIVE_UP_SECONDS = 60
    MotionClip.objects.filter(pk=clip.pk).update(preview_state="queued", preview_task_id="t-2",
                                                 preview_requested_at=timezone.now() - timezone.timedelta(hours=1))
    clip.refresh_from_db()
    assert previews.refresh(clip) == "failed"
    clip.refresh_from_db()
    assert clip.preview_state == "failed" and "did not finish" in clip.preview_error
    assert "No video of this motion could be made" in player_markup.motion_player(clip)


def test_ready_preview_gives_poster_and_video_with_and_without_javascript(clip, client):
    MotionClip.objects.filter(pk=clip.pk).update(preview_state="queued", preview_task_id="t-3",
                                                 preview_requested_at=timezone.now())
    clip.refresh_from_db()
    _write_preview(clip)
    html = player_markup.motion_player(clip)
    clip.refresh_from_db()
    assert clip.preview_state == "ready"
    assert f'data-fallback-video="/clips/{clip.uid}.mp4"' in html and f'data-poster="/clips/{clip.uid}.png"' in html
    assert f'<noscript><video class="mp-video" src="/clips/{clip.uid}.mp4" poster="/clips/{clip.uid}.png"' in html
    assert client.get(f"/clips/{clip.uid}.png")["Content-Type"] == "image/png"
    assert client.get(f"/clips/{clip.uid}.mp4").status_code == 200


def test_deleted_files_are_noticed(clip):
    _write_preview(clip)
    assert previews.refresh(clip) == "ready"
    default_storage.delete(previews.preview_name(clip, "mp4"))
    assert previews.refresh(clip) == "none"


def test_queue_preview_with_no_broker_records_the_reason_and_does_not_raise(clip, settings):
    from backend.celery import app
    from tests.fixtures.services import point_app_at

    old = app.conf.broker_url, app.conf.result_backend
    point_app_at(app, "redis://127.0.0.1:1/0")
    try:
        assert previews.queue_preview(clip) == "failed"
    finally:
        point_app_at(app, *old)
    clip.refresh_from_db()
    assert clip.preview_state == "failed" and "not queued" in clip.preview_error and "not reachable" in clip.preview_error


def test_clip_page_uses_the_rater_stylesheet_that_exists(clip, admin_client):
    html = admin_client.get(f"/clips/{clip.uid}/view").content.decode()
    assert "/static/raters/rater.css" in html and "frontend/rater.css" not in html
    assert "Pre-rendered video: not requested." in html
