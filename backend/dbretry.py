"""A request whose database connection was dropped (a PostgreSQL restart, a failover, `pg_terminate_backend`)
is answered by running it again on a fresh connection, instead of the 500 page.

`CONN_HEALTH_CHECKS` already replaces a connection that died between requests; this covers one cut in the
middle of a request. It is safe when the request wrote nothing before the cut (its transaction, if any, died
with the connection), and for views marked `@idempotent`: running them twice has the effect of running them
once (the rater pages: a submission is counted once per task, a task is handed out once per rater; see
backend/raters/views.py). Anything else that had written is left to fail as before.

`RetryDroppedConnectionMiddleware` goes right after the rate limit in settings.MIDDLEWARE, so the retry runs
the session, CSRF, auth and messages middleware again too (a session save can be what met the cut), and the
rate limit counts the request once. It runs the request again, after 50, 100, 200, ... ms (at most 1 s apart),
for as long as settings.DB_DROPPED_RETRY_SECONDS (15) after the request arrived allows: a budget of time, not a
count of runs. A run that takes longer (a loaded box) is more likely to be cut again, so a fixed count ran out
while the database was still being cut (3 more runs: 3 × 500 at load 13, each run ~0.4 s and cut by a drop
every 0.4 s); what a rater can wait is what bounds it. 15 s outlasts a PostgreSQL restart and the fault test's
storm (12 cuts 0.4 s apart, 5–8 s under load) and stays under gunicorn's and a browser's timeouts; a database
that stays away still gets the 500 page, once the budget is spent.

With this retry in place, Django's health check (CONN_HEALTH_CHECKS: a `SELECT 1` before a request's first
query on a persistent connection) is skipped for the requests that pass through here: a connection that died
between requests fails the request's first statement, before anything was written, and the request runs again
on a fresh connection, as for a cut in its middle. That is one round trip less on every request (three a rater
task cycle). With DB_DROPPED_RETRY_SECONDS = 0 (no retry) the health check stays.
"""
import contextlib
import logging
import sys
import threading
import time

from django.conf import settings
from django.core.signals import got_request_exception
from django.db import DatabaseError, Error, InterfaceError, OperationalError, connections

log = logging.getLogger(__name__)
WRITES = ("INSERT", "UPDATE", "DELETE")
_state = threading.local()  # the request being handled in this thread: did it write, was its connection cut


def idempotent(view):
    """Mark a view as safe to run twice even after it wrote (RetryDroppedConnectionMiddleware)."""
    view.retry_after_write = True
    return view


def _broken(conn) -> bool:
    """The connection is gone: closed by Django after a failed rollback, or marked closed or broken by the driver."""
    raw = conn.connection
    return raw is None or bool(getattr(raw, "closed", False)) or bool(getattr(raw, "broken", False))


def _lost_connection(exc: BaseException) -> bool:
    """The driver's error says the connection itself went away: no SQLSTATE (the client lost the socket: "server
    closed the connection unexpectedly"), class 08 (connection exception) or 57P01–57P03 (the server terminated
    it: pg_terminate_backend, shutdown, not accepting connections). A deadlock or lock timeout is not one."""
    cause = exc.__cause__ or exc
    state = getattr(cause, "sqlstate", None)
    return state is None or state.startswith("08") or state in {"57P01", "57P02", "57P03"}


def dropped(exc: BaseException | None) -> bool:
    """Was `exc` a database connection that died under the request?"""
    if isinstance(exc, InterfaceError):  # "connection already closed"
        return True
    if not isinstance(exc, OperationalError):
        return False
    return _lost_connection(exc) or any(_broken(c) for c in connections.all(initialized_only=True))


def _on_exception(sender, request=None, **kwargs):
    if getattr(_state, "active", False) and dropped(sys.exc_info()[1]):
        _state.dropped = True


got_request_exception.connect(_on_exception, dispatch_uid="backend.dbretry")


def _track_writes(execute, sql, params, many, context):
    result = execute(sql, params, many, context)  # counted only when the statement went through
    if sql.lstrip()[:6].upper() in WRITES:
        _state.wrote = True
    return result


class RetryDroppedConnectionMiddleware:
    def __init__(self, get_response):
        self.get_response = get_response

    def _run(self, request, retries: bool):
        _state.active, _state.dropped, _state.wrote = True, False, False
        if retries:
            for conn in connections.all(initialized_only=True):
                conn.health_check_done = True  # the retry below replaces a dead connection (module docstring)
        wrappers = [c.execute_wrapper(_track_writes) for c in connections.all()]
        try:
            with contextlib.ExitStack() as stack:
                for w in wrappers:
                    stack.enter_context(w)
                return self.get_response(request)
        finally:
            _state.active = False

    def __call__(self, request):
        start = time.monotonic()
        budget = float(getattr(settings, "DB_DROPPED_RETRY_SECONDS", 15))
        deadline = start + budget
        response, runs = self._run(request, budget > 0), 1
        while _state.dropped and response.status_code >= 500:
            match = getattr(request, "resolver_match", None)
            if _state.wrote and not getattr(getattr(match, "func", None), "retry_after_write", False):
                return response  # it wrote and running it twice is not known to be safe: the 500 page
            pause = min(1.0, 0.05 * 2 ** (runs - 1))  # a restart or a storm of cuts: give it a moment
            if time.monotonic() + pause >= deadline:
                log.error("database connection dropped during %s %s %d times in %.1f s: giving up", request.method,
                          request.path, runs, time.monotonic() - start)
                return response
            log.warning("database connection dropped during %s %s: running it again (%d)", request.method,
                        request.path, runs)
            for conn in connections.all(initialized_only=True):
                if conn.in_atomic_block and not _broken(conn):
                    continue  # a transaction around the request (tests): the connection is fine, keep it
                with contextlib.suppress(Error, DatabaseError):
                    conn.close()  # the next query opens a fresh one
            request.db_retried = True  # a view can tell a later run (backend/raters/views.py)
            time.sleep(pause)
            response, runs = self._run(request, True), runs + 1
        return response
