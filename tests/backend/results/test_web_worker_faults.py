"""The web-queue worker killed mid-job: an aggregation running in a real `celery -A backend.celery worker -Q
web` process loses its pool process to SIGKILL halfway through the bootstrap. Late acknowledgement with
reject-on-worker-lost puts the job back; the next pool process runs it to the end, and the study has one
finished result with all of its rankings, never two.

On PostgreSQL only (the worker process must see the test database)."""
import os
import signal
import subprocess
import time

import pytest

from backend.results.models import AggregateResult
from backend.results.simulated import build_simulated_study

pytestmark = [pytest.mark.integration, pytest.mark.postgres, pytest.mark.slow]


def pool_children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True, check=False)
    return [int(p) for p in out.stdout.split()]


def test_aggregation_survives_its_worker_process_killed_mid_job(web_worker, rc, researcher, settings):
    settings.RESULTS_INLINE_MAX_RANKINGS = 10
    settings.RESULTS_BOOTSTRAP = 3000
    study = build_simulated_study(researcher, slug="killed", n_items=30, raters_per_item=3, seed=7)
    rc.get("/results/killed/")  # queues the aggregation on the web queue
    row = AggregateResult.objects.get(study=study)
    deadline, killed = time.time() + 120, None
    while time.time() < deadline and killed is None:
        row.refresh_from_db()
        if row.done > 0 and row.status != AggregateResult.Status.DONE:
            killed = pool_children(web_worker.pid)
            for pid in killed:
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)
    assert killed, f"the aggregation never started: {row.status} {row.done}/{row.total}"
    deadline = time.time() + 240
    while time.time() < deadline:
        p = rc.get(f"/results/killed/progress/?result={row.pk}").json()
        if p["ready"] or p.get("failed"):
            break
        time.sleep(0.5)
    assert p["ready"], p
    rows = AggregateResult.objects.filter(study=study)
    assert rows.count() == 1  # the job ran again into the same row, never a second result
    done = rows.get()
    assert done.status == AggregateResult.Status.DONE and done.done == done.total and done.n_rankings == 90
    assert web_worker.poll() is None  # the worker itself lives on with a new pool process
