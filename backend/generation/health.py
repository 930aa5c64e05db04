"""/health/ (HTML) and /health.json: Redis, the database, and each queue's workers with the checkpoints the
model workers hold. 200 when Redis and the database answer, 503 otherwise (for load balancers and people)."""
import time

import redis
from django.db import connection
from django.shortcuts import render

from backend import celery_settings
from backend.celery import app
from backend.generation import systems

QUEUES = ("models", "web")


def _timed(fn):
    t0 = time.perf_counter()
    try:
        out = fn()
    except Exception as exc:  # noqa: BLE001 - every failure is a finding here, never a 500
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "ms": round(1000 * (time.perf_counter() - t0), 1)}
    return {"ok": True, **(out or {}), "ms": round(1000 * (time.perf_counter() - t0), 1)}


def _redis() -> dict:
    client = redis.Redis.from_url(app.conf.broker_url, socket_timeout=2, socket_connect_timeout=2)
    info = client.info("server")
    prefix = celery_settings.INSTALLATION + ":"
    return {"version": info.get("redis_version"), "installation": celery_settings.INSTALLATION,
            "waiting": {q: client.llen(prefix + q) for q in QUEUES}}


def _database() -> dict:
    connection.ensure_connection()
    with connection.cursor() as cur:
        cur.execute("SELECT 1")
        cur.fetchone()
    return {"vendor": connection.vendor}


def _workers() -> dict:
    queues = app.control.inspect(timeout=1.0).active_queues() or {}
    inventories = systems.worker_checkpoints(timeout=1.0, fresh=True)
    by_queue = {q: [] for q in QUEUES}
    for name, qs in sorted(queues.items()):
        for q in qs:
            entry = {"name": name}
            if q.get("name") == "models":
                inv = inventories.get(name, {})
                entry["checkpoints"] = inv.get("checkpoints", [])
                entry["root"] = inv.get("root", "")
            by_queue.setdefault(q.get("name"), []).append(entry)
    return {"queues": by_queue}


def report() -> dict:
    r = _timed(_redis)
    db = _timed(_database)
    workers = _timed(_workers) if r["ok"] else {"ok": False, "error": "Redis is not reachable", "queues": {}}
    ok = r["ok"] and db["ok"]
    return {"status": "ok" if ok else "unavailable", "redis": r, "database": db, "workers": workers,
            "message": "" if r["ok"] else "generation service unavailable: Redis does not answer"}


def health(request, fmt=None):
    body = report()
    if not (request.user.is_authenticated and request.user.is_staff):  # file paths are for researchers only
        for workers in body["workers"].get("queues", {}).values():
            for w in workers:
                w.pop("root", None)
    code = 200 if body["status"] == "ok" else 503
    wants_json = fmt == "json" or request.GET.get("format") == "json" or \
        request.headers.get("accept", "").startswith("application/json")
    if wants_json:
        from django.http import JsonResponse

        return JsonResponse(body, status=code)
    return render(request, "generation/health.html", {"h": body}, status=code)
