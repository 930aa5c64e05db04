"""Faults on the rater-submission side, against the real stack (tests/fixtures/stack.py: gunicorn under the
production profile, PostgreSQL, Redis, the web-queue worker): while simulated raters work through a study,
database connections are dropped, gunicorn workers are killed mid-request, Redis restarts. Each time every
rater finishes with the completion page, every ranking the server acknowledged is stored, nothing is stored
twice, and no item gets more than its ratings. The raters retry a failed request as a person would (reload).
The generation side (model worker killed mid-batch) is tests/integration/test_generation_faults.py."""
import json
import os
import random
import re
import signal
import time

import pytest

from tests.fixtures.stack import Stack, ledger, run_raters

pytestmark = [pytest.mark.integration, pytest.mark.postgres, pytest.mark.slow]
RATERS, TASKS, K = 16, 3, 2


@pytest.fixture(scope="module")
def stack(tmp_path_factory, postgres_server):
    s = Stack(tmp_path_factory.mktemp("stack"), workers=2, threads=4).start()
    yield s
    s.stop()


def play(stack, slug, during):
    # Two items more than the raters need: with exactly as many slots as ratings, the last rater can meet a
    # pool whose only open slot is on an item they already rated and finish one task short (distinct raters
    # per item; docs/platform.md), which is allocation, not a fault.
    stack.seed(slug, items=RATERS * TASKS // K + 2, k=K, per=TASKS)
    raters = run_raters(stack.port, slug, RATERS, hold=1.05, max_seconds=240, during=during)
    book = ledger(stack, slug, raters, K)
    assert book["completed"] == RATERS, book
    assert book["lost"] == 0 and book["unacknowledged"] == 0, book
    assert book["stored"] == RATERS * TASKS, book  # every rater's every task stored once
    assert book["over_filled_items"] == 0 and book["duplicate_rows"] == 0 and book["same_rater_twice"] == 0, book
    return raters, book


def while_running(raters, every: float, action, times: int, enough=None):
    """Call `action` every `every` seconds, `times` times (or until `enough()` holds), while raters work."""
    done = 0
    while done < times and any(not r.completion_code for r in raters) and not (enough and enough()):
        time.sleep(every)
        action()
        done += 1


def test_database_connections_dropped_while_raters_submit(stack):
    dropped = []
    raters, _ = play(stack, "fault-db", lambda rs: while_running(
        rs, 0.4, lambda: dropped.append(stack.terminate_db_connections()), times=12))
    assert sum(dropped) > 0  # connections really were cut
    # No rater saw an error page: a request whose connection was cut ran once more on a fresh one
    # (backend/dbretry.py). (A reset TCP connection is the rater's to retry; gunicorn is not at fault.)
    server_errors = [e for r in raters for e in r.errors if re.search(r": 5\d\d$", e)]
    assert server_errors == [], (server_errors, [p[:300] for r in raters for p in r.error_pages][:3])


def busy_worker(pids, seconds: float = 1.0) -> int | None:
    """A gunicorn worker with a thread the kernel shows running (state R: on a request, not waiting for one; the
    gthread workers serve requests on threads beside the main one), polled for up to `seconds`; None when none
    was."""
    deadline = time.time() + seconds
    while time.time() < deadline:
        for pid in pids:
            try:
                threads = os.listdir(f"/proc/{pid}/task")
            except OSError:
                continue
            for tid in threads:
                try:
                    with open(f"/proc/{pid}/task/{tid}/stat") as f:
                        if f.read().rsplit(")", 1)[1].split()[0] == "R":
                            return pid
                except OSError:
                    continue
        time.sleep(0.001)
    return None


def test_gunicorn_worker_killed_mid_request(stack):
    killed = []

    def kill_one():
        pids = stack.gunicorn_workers()
        if pids:
            victim = busy_worker(pids) or random.choice(pids)
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    # A task's two requests take milliseconds, so a kill at a random moment mostly finds both workers idle (with
    # faster requests, 16 such kills missed every request in one CI run). Each kill waits, up to a second, for a
    # worker that is running (handling a request) and kills that one; at least 4 times, until some rater has had
    # a request reset, at most 16 times.
    raters, _ = play(stack, "fault-gunicorn", lambda rs: while_running(
        rs, 0.5, kill_one, times=16, enough=lambda: len(killed) >= 4 and sum(r.retries for r in rs) > 0))
    assert len(killed) >= 4
    assert sum(r.retries for r in raters) > 0  # some in-flight requests were reset and retried
    deadline = time.time() + 30
    while time.time() < deadline and len(set(stack.gunicorn_workers()) - set(killed)) < 2:
        time.sleep(0.5)
    assert len(set(stack.gunicorn_workers()) - set(killed)) == 2  # the master replaced them


def test_redis_restarted_while_raters_submit(stack):
    restarted = []
    play(stack, "fault-redis", lambda rs: while_running(rs, 1.5, lambda: restarted.append(stack.restart_redis()), times=1))
    assert restarted
    # The web-queue worker reconnects to the restarted Redis: /health.json lists it again.
    deadline, web = time.time() + 60, []
    while time.time() < deadline and not web:
        status, body = stack.get("/health.json")
        web = json.loads(body).get("workers", {}).get("queues", {}).get("web", []) if status == 200 else []
        time.sleep(1)
    assert web, body[:500]
