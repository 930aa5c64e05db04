"""Fixtures for the demo's integration and e2e tests: a private Redis, a real `models` worker process loaded
with tiny random-weight demo checkpoints (or the shipped demo models), and the backend pointed at both
(shared media folder)."""
import gc
from contextlib import contextmanager

import pytest

from tests.demo.models import build_demo_root, shipped_demo_models
from tests.services import point_app_at, start_redis, start_worker, stop


@pytest.fixture(scope="session")
def demo_media(tmp_path_factory):
    return tmp_path_factory.mktemp("demo-media")


@contextmanager
def demo_worker(tmp_path_factory, media, checkpoints_root):
    """(redis_url, worker app) with `models` worker whose MOTIONEVAL_CHECKPOINTS is ``checkpoints_root``."""
    from worker.celery_app import app

    proc_redis, url = start_redis(tmp_path_factory.mktemp("demo-redis"))
    log = tmp_path_factory.mktemp("demo-celery") / "worker.log"
    env = {"MOTIONEVAL_CHECKPOINTS": str(checkpoints_root), "MEDIA_ROOT": str(media), "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "PYOPENGL_PLATFORM": "egl"}
    worker = start_worker(app, "worker.celery_app", "models", url, log, env=env,
                          ready=lambda a: a.send_task("worker.ping").get(timeout=2) == "pong")
    try:
        yield url, app
    finally:
        gc.collect()  # results' pending unsubscribes go out while Redis still answers
        stop(worker)
        stop(proc_redis, timeout=10)


@pytest.fixture(scope="session")
def demo_services(tmp_path_factory, demo_media):
    """Tiny random-weight checkpoints named demo/t2m, demo/m2t, demo/tokenizer (they take precedence over the
    shipped ones), so assertions about words and codebook size hold whatever is shipped."""
    with demo_worker(tmp_path_factory, demo_media, build_demo_root(tmp_path_factory.mktemp("demo-ckpt"))) as s:
        yield s


@pytest.fixture(scope="session")
def demo_services_shipped(tmp_path_factory, demo_media):
    """The shipped demo models when the repository has them (an empty checkpoints root, so only demo/… is
    found), else the tiny ones."""
    if shipped_demo_models():
        root = tmp_path_factory.mktemp("empty-ckpt")
    else:
        root = build_demo_root(tmp_path_factory.mktemp("demo-ckpt"))
    with demo_worker(tmp_path_factory, demo_media, root) as s:
        yield s


@pytest.fixture
def demo_backend(demo_services, demo_media, settings):
    """The backend's Celery app on the demo Redis, media shared with the worker, a clean cache."""
    from django.core.cache import cache

    from backend.celery import app as backend_app

    url, _ = demo_services
    point_app_at(backend_app, url)
    settings.MEDIA_ROOT = demo_media
    cache.clear()
    yield url
    cache.clear()
