"""backend/dbretry.py: a rater request whose database connection drops is run once more instead of answering
500; an error that is not a lost connection is not retried. (The real fault, pg_terminate_backend against
gunicorn and PostgreSQL, is tests/integration/test_submission_faults.py.)"""
import re

import pytest
from django.db import OperationalError
from django.test import Client

from backend import dbretry
from backend.raters import clock, views
from backend.raters.models import Task
from tests.fixtures.studies import live_study

from .helpers import gt_first, join

pytestmark = [pytest.mark.django_db]


class _Cause(Exception):
    def __init__(self, sqlstate):
        super().__init__("boom")
        self.sqlstate = sqlstate


def _fail_once(monkeypatch, target, name, sqlstate=None):
    """`target.name` raises a driver error the first time it is called (sqlstate None: the socket was lost)."""
    real, calls = getattr(target, name), []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            raise OperationalError("server closed the connection unexpectedly") from _Cause(sqlstate)
        return real(*args, **kwargs)

    monkeypatch.setattr(target, name, flaky)
    return calls


@pytest.fixture
def rater():
    client = Client(raise_request_exception=False)
    join(client, live_study(items_per_assignment=2, min_seconds=1))
    return client


def test_next_is_answered_after_a_dropped_connection(rater, monkeypatch):
    calls = _fail_once(monkeypatch, views.assignments, "current_task")
    response = rater.get("/r/s1/next/")
    assert response.status_code == 302 and re.fullmatch(r"/r/s1/task/\d+/", response["Location"])
    assert len(calls) == 2


def test_a_submission_stored_before_the_drop_is_told_as_counted(rater, monkeypatch):
    url = rater.get("/r/s1/next/")["Location"]
    rater.get(url)
    task = Task.objects.get(pk=int(url.split("/")[-2]))
    clock.advance(5)
    # The UPDATE went through, then the connection dropped while the next task was chosen: the second run
    # finds the task answered and says what the first run stored.
    _fail_once(monkeypatch, views, "_next_url")
    response = rater.post(url, {"ranking": gt_first(task)})
    assert response.status_code == 302 and response["X-Submission-Outcome"] == "accepted"
    task.refresh_from_db()
    assert task.status == Task.Status.ACCEPTED
    assert Task.objects.filter(assignment=task.assignment).count() == 2  # the next one, handed out once


def test_other_database_errors_are_not_retried(rater, monkeypatch):
    calls = _fail_once(monkeypatch, views.assignments, "current_task", sqlstate="40P01")  # a deadlock
    assert rater.get("/r/s1/next/").status_code == 500 and len(calls) == 1


def test_what_counts_as_a_lost_connection():
    lost = OperationalError("x")
    lost.__cause__ = _Cause("57P01")  # pg_terminate_backend
    kept = OperationalError("x")
    kept.__cause__ = _Cause("55P03")  # lock not available
    assert dbretry._lost_connection(lost) and not dbretry._lost_connection(kept)


@pytest.mark.postgres
@pytest.mark.django_db(transaction=True)
def test_a_connection_dropped_between_requests_is_replaced_without_a_health_check(monkeypatch, settings):
    """No SELECT 1 before a request's first query (CONN_HEALTH_CHECKS): a connection the server dropped between
    requests fails the first statement, and the request runs again on a fresh one. Without the retry
    (DB_DROPPED_RETRY_SECONDS = 0) the health check stays."""
    import psycopg
    from django.db import close_old_connections, connection, connections

    if connection.vendor != "postgresql":
        pytest.skip("pg_terminate_backend is PostgreSQL's")
    assert connection.settings_dict["CONN_HEALTH_CHECKS"] and connection.settings_dict["CONN_MAX_AGE"]
    checks = []
    wrapper = type(connections["default"])
    real = wrapper.is_usable
    monkeypatch.setattr(wrapper, "is_usable", lambda self: checks.append(1) or real(self))
    rater = Client(raise_request_exception=False)
    join(rater, live_study(items_per_assignment=2, min_seconds=1))
    url = rater.get("/r/s1/next/")["Location"]

    def get(client, path):  # what the real handler does at request_started (the test client leaves it out)
        close_old_connections()
        return client.get(path)

    pid = connection.connection.info.backend_pid
    params = {k: v for k, v in connection.get_connection_params().items() if k in {"dbname", "user", "host", "port",
                                                                                "password"}}
    with psycopg.connect(**params, autocommit=True) as other:
        other.execute("SELECT pg_terminate_backend(%s)", [pid])
    response = get(rater, url)
    assert response.status_code == 200 and connection.connection.info.backend_pid != pid
    assert get(rater, url).status_code == 200 and not checks

    settings.DB_DROPPED_RETRY_SECONDS = 0
    plain = Client(raise_request_exception=False)
    plain.cookies = rater.cookies
    assert get(plain, url).status_code == 200 and checks  # a new handler: its middleware reads the setting
