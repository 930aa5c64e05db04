"""The README's run command, for real: scripts/run.sh brings up Redis, both Celery workers and gunicorn,
seeds the example study, and a rater can open it."""
import os
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

from tests.services import free_port

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]


def _get(url: str) -> tuple[int, str]:
    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


def test_run_script_serves_seeded_study(tmp_path, redis_url):
    port = free_port()
    # A Redis database of its own: the suite's session workers share the server and must neither answer for
    # make run's workers nor take the example study's preview renders.
    redis_url = redis_url.rsplit("/", 1)[0] + "/7"
    env = {**os.environ, "MOTIONEVAL_VAR": str(tmp_path), "REDIS_URL": redis_url, "CELERY_RESULT_BACKEND": redis_url,
           "PORT": str(port)}
    env.pop("DATABASE_URL", None)
    with open(tmp_path / "run.log", "w") as log:
        proc = subprocess.Popen(["scripts/run.sh"], cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        deadline = time.time() + 240
        status = None
        while time.time() < deadline and proc.poll() is None:
            try:
                status, body = _get(f"http://127.0.0.1:{port}/r/demo-captions/")
                break
            except OSError:
                time.sleep(1)
        assert status == 200, (tmp_path / "run.log").read_text()[-3000:]
        assert "MOST to the LEAST" in body or "consent" in body.lower()
        # The README quotes the full rater link that make run prints.
        assert f"raters of the example study: http://127.0.0.1:{port}/r/demo-captions/" in (tmp_path / "run.log").read_text()
        login_status, _ = _get(f"http://127.0.0.1:{port}/accounts/login/")
        assert login_status == 200
        output = (tmp_path / "run.log").read_text()
        assert "Researcher login: researcher /" in output
        # Both Celery workers (models queue and web queue) answer on the platform's Redis.
        from celery import Celery

        from worker import celery_config

        probe = Celery()
        probe.conf.update({**celery_config.settings("models"), "broker_url": redis_url, "result_backend": redis_url})
        names: set[str] = set()
        deadline = time.monotonic() + 180  # the model worker imports torch first; a loaded CI box takes a while
        while time.monotonic() < deadline and not {"models", "web"} <= names:
            # Worker names carry the installation (models-motioneval@host), like its keys and exchanges.
            names |= {name.split("@")[0].split("-")[0] for reply in probe.control.ping(timeout=1.0) for name in reply}
        assert {"models", "web"} <= names, (tmp_path / "run.log").read_text()[-6000:]
        # The model worker reports its checkpoints (a broadcast: a task could wait behind the example study's
        # preview renders), and make run registered the built-in systems from that report.
        replies = {}
        for _ in range(120):
            replies = {w: a for r in probe.control.broadcast("motioneval_checkpoints", reply=True, timeout=1.0)
                       for w, a in r.items() if "checkpoints" in a}
            if replies:
                break
        assert replies and all(isinstance(a["checkpoints"], list) for a in replies.values()), \
            (tmp_path / "run.log").read_text()[-6000:]
        for _ in range(120):
            if "Built-in systems:" in (tmp_path / "run.log").read_text():
                break
            time.sleep(1)
        assert "Built-in systems:" in (tmp_path / "run.log").read_text()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
