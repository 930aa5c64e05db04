"""Fixtures for the demo's integration and e2e tests: a private Redis, a real model worker process (every model
queue) loaded with tiny random-weight demo checkpoints (or the shipped demo models), a real web-queue worker on
the test database (it stores the results, as in make run), and the backend pointed at them (shared media)."""
import gc
from contextlib import contextmanager

import pytest

from tests.demo.models import build_demo_root, shipped_demo_models
from tests.gen_services import database_url, start_web_worker
from tests.services import MODEL_QUEUES, live_workers, point_app_at, start_redis, start_worker, stop


@pytest.fixture(scope="session")
def demo_media(tmp_path_factory):
    return tmp_path_factory.mktemp("demo-media")


@contextmanager
def demo_worker(tmp_path_factory, media, checkpoints_root):
    """(redis_url, worker app) with a model worker whose MOTIONEVAL_CHECKPOINTS is ``checkpoints_root`` and a web
    worker on the test database (the caller's fixtures have set that database up)."""
    from django.db import connection

    from worker.celery_app import app

    proc_redis, url = start_redis(tmp_path_factory.mktemp("demo-redis"))
    log = tmp_path_factory.mktemp("demo-celery") / "worker.log"
    env = {"MOTIONEVAL_CHECKPOINTS": str(checkpoints_root), "MEDIA_ROOT": str(media), "OMP_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "PYOPENGL_PLATFORM": "egl"}
    worker = start_worker(app, "worker.celery_app", MODEL_QUEUES, url, log, env=env,
                          ready=lambda a: any(e.get("checkpoints") for e in live_workers(url).values()))
    web = start_web_worker(url, database_url(connection), media, log.with_name("web.log"))
    point_app_at(app, url)
    try:
        yield url, app
    finally:
        gc.collect()  # results' pending unsubscribes go out while Redis still answers
        stop(web)
        stop(worker)
        stop(proc_redis, timeout=10)


@pytest.fixture(scope="session")
def demo_services(tmp_path_factory, demo_media, django_db_setup, django_db_blocker):
    """Tiny random-weight checkpoints named demo/t2m, demo/m2t, demo/tokenizer (they take precedence over the
    shipped ones), so assertions about words and codebook size hold whatever is shipped."""
    with demo_worker(tmp_path_factory, demo_media, build_demo_root(tmp_path_factory.mktemp("demo-ckpt"))) as s:
        yield s


@pytest.fixture(scope="session")
def demo_services_shipped(tmp_path_factory, demo_media, django_db_setup, django_db_blocker):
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
