"""The compose file's processes without Docker: gunicorn under the production profile, the web-queue worker
and a model worker on PostgreSQL and Redis (tests/fixtures/stack.py's Stack, loopback only). The site serves
with DEBUG off, its static files by whitenoise, the CSP header, the 500/404 pages of its own, and /health.json
sees both queues' workers."""
import json
import time

import pytest

from tests.fixtures.stack import Stack

pytestmark = [pytest.mark.integration, pytest.mark.postgres, pytest.mark.slow]


@pytest.fixture(scope="module")
def stack(tmp_path_factory, postgres_server):
    s = Stack(tmp_path_factory.mktemp("prod"), workers=2, threads=2, models_worker=True).start()
    s.seed("prod-smoke", items=4, k=1, per=2)
    yield s
    s.stop()


def fetch(stack, path, headers=None):
    import http.client

    conn = http.client.HTTPConnection("127.0.0.1", stack.port, timeout=20)
    conn.request("GET", path, headers=headers or {})
    r = conn.getresponse()
    body = r.read()
    conn.close()
    return r.status, {k.lower(): v for k, v in r.getheaders()}, body


def test_health_sees_the_database_redis_and_both_workers(stack):
    deadline, report = time.time() + 120, {}
    while time.time() < deadline:
        status, _, body = fetch(stack, "/health.json")
        report = json.loads(body)
        queues = report.get("workers", {}).get("queues", {})
        if status == 200 and queues.get("web") and queues.get("batch") and queues.get("interactive"):
            break
        time.sleep(2)
    assert report["status"] == "ok" and report["database"]["vendor"] == "postgresql", report
    assert all(report["workers"]["queues"][q] for q in ("web", "interactive", "batch", "render")), report


def test_rater_page_under_the_production_profile(stack):
    status, headers, _ = fetch(stack, "/r/prod-smoke/?PROLIFIC_PID=smoke1")
    assert status == 200
    csp = headers["content-security-policy"]
    assert "script-src 'self' 'nonce-" in csp and "frame-ancestors 'none'" in csp and "unsafe-eval" not in csp
    assert headers["x-frame-options"] == "DENY" and headers["x-content-type-options"] == "nosniff"
    assert "sessionid=" in headers.get("set-cookie", "") and "HttpOnly" in headers["set-cookie"]


def test_static_files_by_whitenoise_and_no_debug_pages(stack):
    status, headers, body = fetch(stack, "/static/frontend/rater.js", {"Accept-Encoding": "gzip"})
    assert status == 200 and headers.get("content-encoding") == "gzip" and "max-age" in headers.get("cache-control", "")
    status, _, body = fetch(stack, "/no/such/page/")
    assert status == 404 and b"Traceback" not in body and b"DEBUG = True" not in body
    status, _, _ = fetch(stack, "/health.json", {"Host": "evil.example.org"})
    assert status == 400  # ALLOWED_HOSTS is enforced
