"""Real services for integration tests: a private redis-server and a real Celery worker process for the
`models` queue (see tests/fixtures/services.py), and the PostgreSQL check of the tests that run tests/fixtures/stack.py's
Stack."""
import pytest
from django.db import connection

from tests.fixtures import accounts
from tests.fixtures.services import (
    MODEL_QUEUES,
    database_url,
    point_app_at,
    start_models_worker,
    start_redis,
    start_web_worker,
    start_worker,
    stop,
)


@pytest.fixture(scope="session")
def redis_url(tmp_path_factory):
    """URL of a fresh redis-server on a free TCP port, stopped at the end of the session."""
    proc, url = start_redis(tmp_path_factory.mktemp("redis"))
    yield url
    stop(proc, timeout=10)


@pytest.fixture(scope="session")
def session_models_worker(redis_url, tmp_path_factory):
    """A real `celery -A worker.celery_app worker -Q interactive,batch,render` process for the session."""
    from worker.celery_app import app

    logfile = tmp_path_factory.mktemp("celery") / "worker.log"
    proc = start_worker(app, "worker.celery_app", MODEL_QUEUES, redis_url, logfile, env={"PYOPENGL_PLATFORM": "egl"},
                        ready=lambda a: a.send_task("worker.ping").get(timeout=2) == "pong")
    yield app
    stop(proc)


@pytest.fixture
def models_worker(session_models_worker, redis_url):
    """The session's model worker and the worker's Celery app pointed at its Redis again for this test (other
    tests' fixtures point the same app at Redis servers of their own, which are gone by now), so tests call
    tasks exactly as the backend does (by name)."""
    point_app_at(session_models_worker, redis_url)
    return session_models_worker


@pytest.fixture(scope="session")
def postgres_server():
    """Skip unless the PostgreSQL server that tests/fixtures/stack.py's Stack creates its databases on answers."""
    import psycopg

    from tests.fixtures.stack import PG_ADMIN

    try:
        psycopg.connect(PG_ADMIN, connect_timeout=2).close()
    except psycopg.OperationalError:
        pytest.skip(f"PostgreSQL not reachable at {PG_ADMIN}")


def _default_checkpoints():
    from worker.tm2t import registry

    found = registry.discover()
    return [n for n in (registry.default_name("motion2text"), registry.default_name("text2motion")) if n in found]


@pytest.fixture
def starter_service(tmp_path, settings, monkeypatch, django_user_model, client):
    """The real generation service on the registry's default checkpoints (the shipped starter models): a private
    Redis, a model worker and a web worker on the test database; yields the researcher, logged in on ``client``."""
    monkeypatch.delenv("MOTIONEVAL_CHECKPOINTS", raising=False)
    if len(_default_checkpoints()) < 2:
        pytest.skip("the registry's default (starter) checkpoints are not installed in this checkout")
    settings.MEDIA_ROOT = tmp_path / "media"
    rproc, url = start_redis(tmp_path)
    models = start_models_worker(url, None, tmp_path / "media", tmp_path / "models.log")
    web = start_web_worker(url, database_url(connection), tmp_path / "media", tmp_path / "web.log")
    user = accounts.researcher("ada")
    client.force_login(user)
    yield user
    stop(web)
    stop(models)
    stop(rproc, timeout=10)
