"""A real `celery -A backend.celery worker -Q web` process on a private Redis, for the results tests that
aggregate in the web worker (PostgreSQL only: the worker process must see the test database)."""
import pytest
from django.db import connection

from tests.fixtures.services import database_url, point_app_at, start_redis, start_worker, stop


@pytest.fixture
def web_worker(transactional_db, tmp_path):
    """The worker process (its pool children are what the fault test kills)."""
    if connection.vendor != "postgresql":
        pytest.skip("needs PostgreSQL: the worker process cannot see an in-memory SQLite test database")
    rproc, url = start_redis(tmp_path)
    from backend.celery import app

    old = app.conf.broker_url, app.conf.result_backend
    # RESULTS_BOOTSTRAP deliberately differs: the task must use the page's parameters, not its own settings.
    wproc = start_worker(app, "backend.celery", "web", url, tmp_path / "worker.log",
                         env={"DATABASE_URL": database_url(connection), "RESULTS_BOOTSTRAP": "999"})
    yield wproc
    stop(wproc)
    point_app_at(app, *old)
    stop(rproc, timeout=10)
