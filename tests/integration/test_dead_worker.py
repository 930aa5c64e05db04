"""A dead worker or an unreachable broker is a clear message on the preview endpoints, not a progress bar
that never moves (and nothing is recorded as queued when nothing was)."""
import io

import numpy as np
import pytest
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage

from backend.celery import app as backend_app
from backend.studies import previews
from backend.studies.models import MotionClip
from tests.fixtures.services import point_app_at

pytestmark = [pytest.mark.integration, pytest.mark.django_db]


@pytest.fixture
def clip(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path
    buf = io.BytesIO()
    np.save(buf, np.zeros((10, 22, 3), np.float32))
    c = MotionClip(skeleton="humanml3d", fps=20, n_frames=10, n_joints=22, sha256="0" * 64)
    c.joints.save("clip.npy", ContentFile(buf.getvalue()), save=False)
    c.save()
    return c


@pytest.fixture
def broker():
    """Point the backend's Celery app at a given broker for one test."""
    old = backend_app.conf.broker_url, backend_app.conf.result_backend
    yield lambda url: point_app_at(backend_app, url)
    point_app_at(backend_app, *old)


def test_unreachable_broker_gives_503_and_queues_nothing(clip, broker, admin_client):
    broker("redis://127.0.0.1:1/0")
    r = admin_client.post(f"/clips/{clip.uid}/preview/render")
    assert r.status_code == 503
    assert "not reachable" in r.json()["error"]
    assert not default_storage.exists(f"previews/{clip.uid}.task.json")


def test_no_worker_on_the_queue_is_reported(clip, broker, redis_url, monkeypatch, client):
    broker(redis_url)  # Redis is up, but no worker consumes `render` in this test
    previews.request_preview(clip)
    monkeypatch.setattr(previews, "STALL_SECONDS", 0)
    status = client.get(f"/clips/{clip.uid}/preview").json()
    assert status["state"] == "PENDING"
    assert "No render worker is running" in status["error"] and "-Q render" in status["error"]
