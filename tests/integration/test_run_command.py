"""The README's run command, for real: scripts/run.sh brings up Redis, a worker process per work class, the
web worker and gunicorn, seeds the example study, registers the built-in systems, and then keeps serving; when
one of its processes dies it stops the rest and exits non-zero, naming the process and its log."""
import os
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from tests.fixtures.services import free_port, live_workers

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]
CLASSES = ("interactive", "batch", "render", "web")


def _get(url: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


def _wait_for(predicate, seconds: float, log: Path, what: str):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(1)
    raise AssertionError(f"{what} within {seconds:.0f} s; make run's log:\n{log.read_text()[-6000:]}")


@pytest.fixture
def make_run(tmp_path, redis_url):
    """scripts/run.sh on a free port, a Redis database of its own (the suite's workers share the server and
    must neither answer for make run's workers nor take its renders) and its logs under tmp_path."""
    port = free_port()
    redis_url = redis_url.rsplit("/", 1)[0] + "/7"
    env = {**os.environ, "MOTIONEVAL_VAR": str(tmp_path), "REDIS_URL": redis_url, "CELERY_RESULT_BACKEND": redis_url,
           "PORT": str(port), "MOTIONEVAL_LOG_DIR": str(tmp_path / "logs")}
    env.pop("DATABASE_URL", None)
    log = tmp_path / "run.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(["scripts/run.sh"], cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        yield proc, port, redis_url, log
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)


def _up(proc, port, redis_url, log):
    """Wait until the rater page answers, every work class has its worker and the systems are registered."""
    def serving():
        assert proc.poll() is None, f"make run exited ({proc.returncode}):\n{log.read_text()[-6000:]}"
        try:
            return _get(f"http://127.0.0.1:{port}/r/demo-captions/")[0] == 200
        except OSError:
            return False

    _wait_for(serving, 240, log, "the rater page did not answer")

    def classes():
        queues = {q for e in live_workers(redis_url).values() for q in e.get("queues", ())}
        return set(CLASSES) <= queues

    _wait_for(classes, 180, log, "not every work class had a live worker")  # the model workers import torch first
    _wait_for(lambda: "Built-in systems:" in log.read_text(), 180, log, "the built-in systems were not registered")


def test_run_script_serves_seeded_study_and_stays_up(make_run):
    proc, port, redis_url, log = make_run
    _up(proc, port, redis_url, log)
    _status, body = _get(f"http://127.0.0.1:{port}/r/demo-captions/")
    assert "MOST to the LEAST" in body or "consent" in body.lower()
    output = log.read_text()
    # The README quotes the full rater link that make run prints.
    assert f"raters of the example study: http://127.0.0.1:{port}/r/demo-captions/" in output
    assert "Researcher login: researcher /" in output
    assert _get(f"http://127.0.0.1:{port}/accounts/login/")[0] == 200
    # The model workers list their checkpoints in the inventory (what the study page and the demo read).
    models = [e for e in live_workers(redis_url).values() if {"interactive", "batch"} & set(e["queues"])]
    assert models and all(e["checkpoints"] for e in models), models
    # Registration is a one-off step: its end must not take the server down (it once did, 43 s after start).
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"make run exited ({proc.returncode}):\n{log.read_text()[-6000:]}"
        assert _get(f"http://127.0.0.1:{port}/")[0] == 200
        time.sleep(3)


def test_a_dying_worker_stops_make_run_with_its_name(make_run):
    proc, port, redis_url, log = make_run
    _up(proc, port, redis_url, log)
    (render,) = [e for e in live_workers(redis_url).values() if e["queues"] == ["render"]]
    os.kill(render["pid"], signal.SIGKILL)  # the worker's main process: its pool child follows
    proc.wait(timeout=60)
    assert proc.returncode != 0
    output = log.read_text()
    assert "the render worker (log:" in output and "exited with status" in output, output[-3000:]
    time.sleep(1)
    with pytest.raises(OSError):  # everything else was stopped too
        _get(f"http://127.0.0.1:{port}/")
