"""backend/dbretry.py's retry rule on the middleware alone: a request whose database connection keeps being cut
runs again until settings.DB_DROPPED_RETRY_SECONDS after it arrived, however many runs that takes (a loaded box
makes runs long and cuts frequent); a database that stays away gets the 500 page once that budget is spent; a
view that wrote is run twice only when it is @idempotent. (The rater views on a real connection:
tests/backend/raters/test_dropped_connection.py; the real fault: tests/integration/test_submission_faults.py.)"""
import pytest
from django.contrib.auth import get_user_model
from django.core.handlers.exception import convert_exception_to_response
from django.db import OperationalError
from django.http import HttpResponse
from django.test import RequestFactory
from django.urls import ResolverMatch

from backend import dbretry


class Clock:
    """The middleware's time: each run of the request takes `run_seconds`, each pause what it asked for."""

    def __init__(self, run_seconds: float):
        self.t, self.run_seconds, self.slept = 0.0, run_seconds, []

    def monotonic(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.t += seconds


def _serve(monkeypatch, view, cuts: float, run_seconds: float = 0.4, budget: float = 15):
    """GET through the middleware (and Django's exception-to-500 wrapper, which tells it of the error) with a
    view whose connection is cut in its first `cuts` runs. Returns (status, runs, clock)."""
    clock = Clock(run_seconds)
    monkeypatch.setattr(dbretry, "time", clock)
    monkeypatch.setattr(dbretry.settings, "DB_DROPPED_RETRY_SECONDS", budget, raising=False)
    runs = []

    def handler(request):
        runs.append(clock.t)
        clock.t += clock.run_seconds
        response = view(request)
        if len(runs) <= cuts:
            raise OperationalError("server closed the connection unexpectedly")  # no SQLSTATE: the socket is gone
        return response

    request = RequestFactory().get("/r/s1/next/")
    request.resolver_match = ResolverMatch(view, (), {})
    response = dbretry.RetryDroppedConnectionMiddleware(convert_exception_to_response(handler))(request)
    return response.status_code, len(runs), clock


def reads(request):
    return HttpResponse("ok")


def writes(request):
    get_user_model().objects.create(username=f"u{get_user_model().objects.count()}")
    return HttpResponse("ok")


def test_a_request_cut_more_often_than_three_retries_still_gets_its_page(monkeypatch):
    # Each run 0.4 s and cut six times over (a drop every 0.4 s, a loaded box): the seventh run answers, 4.2 s
    # after the request arrived, well inside the budget. Three retries answered 500 here.
    status, runs, clock = _serve(monkeypatch, reads, cuts=6)
    assert (status, runs) == (200, 7)
    assert clock.slept == [0.05, 0.1, 0.2, 0.4, 0.8, 1.0]  # doubling, at most a second apart


def test_a_database_that_stays_away_gets_the_500_page_once_the_budget_is_spent(monkeypatch):
    status, runs, clock = _serve(monkeypatch, reads, cuts=float("inf"), run_seconds=0.01, budget=5)
    assert status == 500
    # It kept trying until less than one pause (at most 1 s) was left, and never started a run past the budget.
    assert 5 - 1.0 <= clock.t <= 5 + clock.run_seconds
    assert runs == len(clock.slept) + 1 and runs >= 6


@pytest.mark.django_db
def test_a_view_that_wrote_runs_again_only_when_idempotent(monkeypatch):
    status, runs, _ = _serve(monkeypatch, writes, cuts=1)
    assert (status, runs) == (500, 1)  # its INSERT went through: a second run could do it twice

    def idempotent_writes(request):
        return writes(request)

    status, runs, _ = _serve(monkeypatch, dbretry.idempotent(idempotent_writes), cuts=1)
    assert (status, runs) == (200, 2)

