"""The backend's side of the broker (Redis): sending tasks by name to a work class's queue, and reading the
worker inventory the workers keep there (no torch here, no broadcasts). Not to be confused with the `worker/`
package, the processes on the other side.

Every worker process writes ``<installation>:workers:<hostname>`` every few seconds (worker/inventory.py for
the model workers, ``Heartbeat`` below for the web workers) with the queues it consumes and the checkpoints it
holds; an entry expires a few seconds after its worker stops. Reading it is one SCAN and one MGET, so the study
page, the demo and ``/health/`` ask it on every request without waiting on any worker."""
from __future__ import annotations

import json
import os
import threading
import time

import redis

from backend.celery import app
from worker import celery_config as celery_settings

INTERACTIVE, BATCH, RENDER, WEB = (celery_settings.INTERACTIVE, celery_settings.BATCH, celery_settings.RENDER,
                                   celery_settings.WEB)
QUEUES = (*celery_settings.MODEL_QUEUES, WEB)
START = {INTERACTIVE: f"celery -A worker.celery_app worker -Q {INTERACTIVE}",
         BATCH: f"celery -A worker.celery_app worker -Q {BATCH}",
         RENDER: f"celery -A worker.celery_app worker -Q {RENDER}", WEB: f"celery -A backend.celery worker -Q {WEB}"}
HEARTBEAT_SECONDS = float(os.environ.get("MOTIONEVAL_HEARTBEAT_SECONDS", "3"))
_clients: dict = {}


class QueueUnavailable(RuntimeError):
    """The broker (Redis) cannot be reached: nothing was queued."""


def start_hint(queue: str) -> str:
    return "start one with: " + START.get(queue, START[BATCH])


def send(name: str, *, args=(), kwargs=None, queue: str = BATCH, **options):
    """send_task by name (``options``: link, link_error …), turning broker failures into QueueUnavailable."""
    try:
        return app.send_task(name, args=list(args), kwargs=kwargs or {}, queue=queue, retry=False, **options)
    except Exception as exc:  # kombu and redis raise many kinds; the message says which
        raise QueueUnavailable(f"the task queue at {app.conf.broker_url} is not reachable ({exc})") from exc


def _redis() -> redis.Redis:
    url = app.conf.broker_url
    client = _clients.get(url)
    if client is None:
        client = _clients[url] = redis.Redis.from_url(url, socket_timeout=2, socket_connect_timeout=2)
    return client


def _prefix() -> str:
    return f"{celery_settings.INSTALLATION}:"


def inventory() -> dict[str, dict]:
    """{worker name: its entry} for every live worker; raises redis' error when Redis cannot be reached."""
    client = _redis()
    keys = sorted(client.scan_iter(match=f"{_prefix()}workers:*", count=500))
    out = {}
    for raw in client.mget(keys) if keys else []:
        try:
            entry = json.loads(raw) if raw else None
        except ValueError:
            continue
        if isinstance(entry, dict) and entry.get("worker"):
            out[entry["worker"]] = entry
    return out


def on_queue(queue: str, inv: dict | None = None) -> list[str]:
    """Names of the live workers consuming ``queue`` (empty when none, or when Redis is away)."""
    try:
        inv = inventory() if inv is None else inv
    except Exception:  # noqa: BLE001 - an unreachable broker means no worker either
        return []
    return sorted(name for name, e in inv.items() if queue in e.get("queues", ()))


def queue_lengths() -> dict[str, int]:
    """Messages waiting in each queue (not counting those a worker has taken)."""
    client = _redis()
    pipe = client.pipeline()
    for q in QUEUES:
        pipe.llen(_prefix() + q)
    return dict(zip(QUEUES, pipe.execute()))


class Heartbeat:
    """The web workers' inventory entry (queues only), kept fresh by a daemon thread (see the module doc)."""

    def __init__(self, hostname: str, queues: list[str]):
        self.key = f"{_prefix()}workers:{hostname}"
        self.entry = {"worker": hostname, "queues": sorted(queues), "checkpoints": [], "root": "", "pid": os.getpid()}
        self._stop = threading.Event()

    def _run(self):
        while not self._stop.is_set():
            try:
                _redis().set(self.key, json.dumps({**self.entry, "at": time.time()}),
                             ex=int(max(3 * HEARTBEAT_SECONDS, 5) + 0.999))
            except Exception:  # noqa: BLE001, S110 - Redis briefly away: the next beat tries again
                pass
            self._stop.wait(HEARTBEAT_SECONDS)

    def start(self) -> Heartbeat:
        threading.Thread(target=self._run, name="motioneval-heartbeat", daemon=True).start()
        return self

    def stop(self):
        self._stop.set()
        try:
            _redis().delete(self.key)
        except Exception:  # noqa: BLE001, S110 - the entry expires by itself
            pass
