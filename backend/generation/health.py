"""/health/ (HTML) and /health.json: Redis, the database, and each work class's workers (with the checkpoints
the model workers hold) and queue length. 200 when Redis and the database answer, 503 otherwise (for load
balancers and people). Everything comes from the worker inventory in Redis: no broadcast, no waiting."""
import time

from django.db import connection
from django.shortcuts import render

from backend import broker
from backend.studies import access
from worker import celery_config as celery_settings


def _timed(fn):
    t0 = time.perf_counter()
    try:
        out = fn()
    except Exception as exc:  # noqa: BLE001 - every failure is a finding here, never a 500
        return {"ok": False, "error": f"{type(exc).__name__}: {exc}", "ms": round(1000 * (time.perf_counter() - t0), 1)}
    return {"ok": True, **(out or {}), "ms": round(1000 * (time.perf_counter() - t0), 1)}


def _redis() -> dict:
    info = broker._redis().info("server")
    return {"version": info.get("redis_version"), "installation": celery_settings.INSTALLATION,
            "waiting": broker.queue_lengths()}


def _database() -> dict:
    connection.ensure_connection()
    with connection.cursor() as cur:
        cur.execute("SELECT 1")
        cur.fetchone()
    return {"vendor": connection.vendor}


def _workers() -> dict:
    """{queue: [{name, checkpoints, root, seen_s}]} for every work class, from the inventory."""
    now = time.time()
    by_queue = {q: [] for q in broker.QUEUES}
    for name, e in sorted(broker.inventory().items()):
        for q in e.get("queues", ()):
            entry = {"name": name, "seen_s": round(max(0.0, now - float(e.get("at") or now)), 1)}
            if q in (broker.INTERACTIVE, broker.BATCH):
                entry["checkpoints"] = e.get("checkpoints") or []
                entry["root"] = e.get("root", "")
            by_queue.setdefault(q, []).append(entry)
    return {"queues": by_queue}


CLASSES = {broker.INTERACTIVE: "the visitor demo", broker.BATCH: "study generation", broker.RENDER: "previews",
           broker.WEB: "storing results, aggregation"}


def report() -> dict:
    r = _timed(_redis)
    db = _timed(_database)
    found = _timed(_workers) if r["ok"] else {"ok": False, "error": "Redis is not reachable", "queues": {}}
    ok = r["ok"] and db["ok"]
    waiting = r.get("waiting") or {}
    classes = [{"queue": q, "serves": CLASSES.get(q, ""), "workers": ws, "waiting": waiting.get(q)}
               for q, ws in found.get("queues", {}).items()]
    return {"status": "ok" if ok else "unavailable", "redis": r, "database": db, "workers": found,
            "classes": classes, "message": "" if r["ok"] else "generation service unavailable: Redis does not answer"}


def health(request, fmt=None):
    body = report()
    if not access.is_researcher(request.user):  # file paths are for researchers only
        for found in body["workers"].get("queues", {}).values():
            for w in found:
                w.pop("root", None)
    code = 200 if body["status"] == "ok" else 503
    wants_json = fmt == "json" or request.GET.get("format") == "json" or \
        request.headers.get("accept", "").startswith("application/json")
    if wants_json:
        from django.http import JsonResponse

        return JsonResponse(body, status=code)
    return render(request, "generation/health.html", {"h": body}, status=code)
