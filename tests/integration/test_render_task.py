"""The backend's preview request path against a real worker process: task by name on the `render` queue,
PROGRESS updates, files written where the backend will look for them."""
import time

import numpy as np
import pytest

from worker.render.synthetic import walking_figure

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_render_preview_through_a_real_worker(models_worker, tmp_path):
    joints_path = tmp_path / "clip.npy"
    # Long enough that its PROGRESS state lasts while the test polls (a frame takes a few milliseconds now).
    np.save(joints_path, walking_figure("humanml3d", 400, speed=0.5))
    result = models_worker.send_task("worker.render_preview",
                                     args=[str(joints_path), "humanml3d", str(tmp_path / "previews" / "clip")],
                                     kwargs={"formats": ["mp4", "png"], "size": 128}, queue="render")
    states, progress = set(), []
    deadline = time.time() + 180
    while not result.ready() and time.time() < deadline:
        states.add(result.state)
        if result.state == "PROGRESS":
            progress.append(result.info)
        time.sleep(0.05)
    paths = result.get(timeout=10)
    assert paths == [str(tmp_path / "previews" / "clip.mp4"), str(tmp_path / "previews" / "clip.png")]
    for p in paths:
        assert (tmp_path / "previews" / p.rsplit("/", 1)[1]).stat().st_size > 1000
    assert "PROGRESS" in states, states
    assert all(p["total"] == 400 and 0 < p["done"] <= 400 for p in progress)


def test_bad_clip_is_a_clear_failure(models_worker, tmp_path):
    bad = tmp_path / "nan.npy"
    joints = walking_figure("kit", 4)
    joints[1, 1, 1] = np.nan
    np.save(bad, joints)
    result = models_worker.send_task("worker.render_preview", args=[str(bad), "kit", str(tmp_path / "x")],
                                     queue="render")
    with pytest.raises(ValueError, match="NaN"):
        result.get(timeout=60)


def test_a_clip_missing_from_media_storage_is_a_clear_failure(models_worker, tmp_path):
    """A stale message (its clip deleted, or sent by another installation on the same Redis) fails in words."""
    result = models_worker.send_task("worker.render_preview", args=["clips/gone.npy", "humanml3d", "previews/gone"],
                                     queue="render")
    with pytest.raises(FileNotFoundError, match="not in this worker's media storage"):
        result.get(timeout=60)


@pytest.mark.django_db(transaction=True)
def test_backend_request_preview_by_task_name(models_worker, redis_url, settings):
    """backend.studies.previews sends the task by name, on the render queue, with media-storage names; the
    worker resolves them against the same media folder, and the clip's video URL then serves the MP4."""
    import hashlib
    import io

    from django.core.files.base import ContentFile
    from django.test import Client
    from django.urls import reverse

    from backend.celery import app as backend_app
    from backend.studies import previews
    from backend.studies.models import MotionClip
    from worker.render.preview import media_root

    assert media_root().resolve() == settings.MEDIA_ROOT.resolve()  # both sides agree by default
    from tests.fixtures.services import point_app_at

    old = backend_app.conf.broker_url, backend_app.conf.result_backend
    point_app_at(backend_app, redis_url)
    buf = io.BytesIO()
    np.save(buf, walking_figure("kit", 10))
    clip = MotionClip(skeleton="kit", fps=12.5, n_frames=10, n_joints=21,
                      sha256=hashlib.sha256(buf.getvalue()).hexdigest())
    clip.joints.save("render-task-test.npy", ContentFile(buf.getvalue()), save=False)
    clip.save()
    try:
        result = previews.request_preview(clip, formats=("mp4", "png"), size=96)
        assert result.get(timeout=120) == [f"previews/{clip.uid}.mp4", f"previews/{clip.uid}.png"]
        assert previews.has_preview(clip, "mp4") and previews.preview_status(clip)["state"] == "SUCCESS"
        r = Client().get(reverse("clips:video", args=[clip.uid]))
        assert r.status_code == 200 and b"ftyp" in b"".join(r.streaming_content)[:16]
    finally:
        point_app_at(backend_app, *old)
        clip.joints.delete(save=False)
        for ext in ("mp4", "png", "task.json"):
            (settings.MEDIA_ROOT / f"previews/{clip.uid}.{ext}").unlink(missing_ok=True)
        try:
            (settings.MEDIA_ROOT / "previews").rmdir()  # only when nothing else is in it
        except OSError:
            pass
