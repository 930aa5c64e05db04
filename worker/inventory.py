"""The worker inventory: every worker process writes what it serves into Redis every few seconds, so pages
read it with one non-blocking lookup instead of a broadcast that waits on every worker.

Key ``<installation>:workers:<hostname>`` holds JSON ``{"worker", "queues", "checkpoints", "root", "pid", "at"}``
and expires after ``TTL`` seconds, so a killed worker drops out by itself. The backend reads these keys
(backend/broker.py) and writes the same record for its web workers; docs/generation.md has the contract.
"""
from __future__ import annotations

import json
import logging
import os
import threading
import time

import redis

from worker import celery_config

INTERVAL = float(os.environ.get("MOTIONEVAL_HEARTBEAT_SECONDS", "3"))
TTL = max(3 * INTERVAL, 5)
log = logging.getLogger(__name__)


def key(hostname: str) -> str:
    return f"{celery_config.INSTALLATION}:workers:{hostname}"


def record(hostname: str, queues: list[str], holds_models: bool) -> dict:
    """This worker's entry; model-serving workers add the checkpoints they can run."""
    entry = {"worker": hostname, "queues": sorted(queues), "checkpoints": [], "root": "", "pid": os.getpid(),
             "at": time.time()}
    if holds_models:
        from worker import model_batches

        inv = model_batches.inventory(hostname)
        entry.update(checkpoints=inv["checkpoints"], root=inv["root"])
    return entry


class Heartbeat:
    """A daemon thread in the worker's main process that keeps its entry fresh until stopped."""

    def __init__(self, broker_url: str, hostname: str, queues: list[str]):
        self.client = redis.Redis.from_url(broker_url, socket_timeout=5, socket_connect_timeout=3)
        self.hostname, self.queues = hostname, list(queues)
        self.holds_models = bool({celery_config.INTERACTIVE, celery_config.BATCH} & set(queues))
        self._stop = threading.Event()
        self._entry: dict | None = None
        self._listed_at = 0.0

    def beat(self) -> None:
        now = time.monotonic()
        if self._entry is None or now - self._listed_at > 30:  # the checkpoint folder is re-read twice a minute
            self._entry, self._listed_at = record(self.hostname, self.queues, self.holds_models), now
        self._write(self._entry)

    def _write(self, entry: dict) -> None:
        entry["at"] = time.time()
        self.client.set(key(self.hostname), json.dumps(entry), ex=int(TTL + 0.999))

    def _run(self) -> None:
        try:  # alive at once; the checkpoints (None: not listed yet) follow once torch has been imported
            self._write({**record(self.hostname, self.queues, False), "checkpoints": None})
        except Exception as exc:  # noqa: BLE001
            log.warning("inventory heartbeat failed: %s", exc)
        while not self._stop.is_set():
            try:
                self.beat()
            except Exception as exc:  # noqa: BLE001 - Redis briefly away: the next beat tries again
                log.warning("inventory heartbeat failed: %s", exc)
            self._stop.wait(INTERVAL)

    def start(self) -> Heartbeat:
        threading.Thread(target=self._run, name="motioneval-heartbeat", daemon=True).start()
        return self

    def stop(self) -> None:
        self._stop.set()
        try:
            self.client.delete(key(self.hostname))
        except Exception:  # noqa: BLE001, S110 - the entry expires by itself
            pass
