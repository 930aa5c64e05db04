"""Staging between preview and confirm: the upload waits outside media storage and the database, under a
random token bound to the session, for at most STAGING_MAX_AGE_S."""
from __future__ import annotations

import re
import secrets
import time
from pathlib import Path

from django.conf import settings

from backend.studies.models import Study

STAGING_MAX_AGE_S = 3600


def staging_dir() -> Path:
    path = Path(settings.IMPORT_STAGING_DIR)
    path.mkdir(parents=True, exist_ok=True)
    return path


def clean_staging(now: float):
    """Drop parked uploads and problem lists older than STAGING_MAX_AGE_S."""
    for f in [*staging_dir().glob("*.upload"), *staging_dir().glob("*.problems.csv")]:
        try:
            if now - f.stat().st_mtime > STAGING_MAX_AGE_S:
                f.unlink()
        except OSError:
            pass


def stage_upload(session, study: Study, filename: str, data: bytes) -> str:
    now = time.time()
    clean_staging(now)
    token = secrets.token_urlsafe(18)
    (staging_dir() / f"{token}.upload").write_bytes(data)
    staged = session.get("staged_imports", {})
    staged = {k: v for k, v in staged.items() if now - v["at"] < STAGING_MAX_AGE_S}
    staged[token] = {"study": study.pk, "name": filename, "at": now}
    session["staged_imports"] = staged
    return token


def load_staged(session, study: Study, token: str) -> tuple[str, bytes] | None:
    entry = session.get("staged_imports", {}).get(token)
    if not entry or entry["study"] != study.pk or time.time() - entry["at"] > STAGING_MAX_AGE_S:
        return None
    path = staging_dir() / f"{token}.upload"
    if not re.fullmatch(r"[A-Za-z0-9_\-]+", token) or not path.exists():
        return None
    return entry["name"], path.read_bytes()


def discard_staged(session, token: str):
    staged = session.get("staged_imports", {})
    if staged.pop(token, None) is not None:
        session["staged_imports"] = staged
    if re.fullmatch(r"[A-Za-z0-9_\-]+", token or ""):
        (staging_dir() / f"{token}.upload").unlink(missing_ok=True)
