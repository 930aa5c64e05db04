"""Problems of a refused import, at any size: the preview shows the first ones and the counts per kind;
the full list is parked next to the staged uploads (bound to the session, same lifetime) and downloaded
as CSV — a 100,000-row file of bad rows answers with a small page, not one line per row."""
from __future__ import annotations

import csv
import io
import re
import secrets
import time
from collections import Counter

from backend.studies.models import Study

from .plan import Problem
from .staging import STAGING_MAX_AGE_S, clean_staging, staging_dir

SHOWN = 50  # problems listed on the page
_QUOTED = re.compile(r"“[^”]*”|\"[^\"]*\"|'[^']{2,}'")
_NUMBER = re.compile(r"\d+(?:\.\d+)?")


def problem_kind(message: str) -> str:
    """The message with its particulars (quoted values, numbers) blanked: rows with the same mistake share it."""
    return _NUMBER.sub("N", _QUOTED.sub("“…”", message))


def kinds(problems: list[Problem]) -> list[tuple[str, int]]:
    """(kind, count), most frequent first."""
    return Counter(problem_kind(p.message) for p in problems).most_common()


def problems_csv(problems: list[Problem]) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["where", "problem", "kind"])
    for p in problems:
        w.writerow([p.where, p.message, problem_kind(p.message)])
    return buf.getvalue().encode("utf-8")


def stage_problems(session, study: Study, filename: str, problems: list[Problem]) -> str:
    now = time.time()
    clean_staging(now)
    token = secrets.token_urlsafe(18)
    (staging_dir() / f"{token}.problems.csv").write_bytes(problems_csv(problems))
    parked = {k: v for k, v in session.get("import_problems", {}).items() if now - v["at"] < STAGING_MAX_AGE_S}
    parked[token] = {"study": study.pk, "name": filename, "at": now}
    session["import_problems"] = parked
    return token


def load_problems(session, study: Study, token: str) -> tuple[str, bytes] | None:
    """(file name for the download, CSV bytes), or None when the list is not this session's or expired."""
    entry = session.get("import_problems", {}).get(token)
    if not entry or entry["study"] != study.pk or time.time() - entry["at"] > STAGING_MAX_AGE_S:
        return None
    path = staging_dir() / f"{token}.problems.csv"
    if not re.fullmatch(r"[A-Za-z0-9_\-]+", token) or not path.exists():
        return None
    stem = re.sub(r"[^A-Za-z0-9_.\-]+", "_", entry["name"].rsplit(".", 1)[0])[:80] or "import"
    return f"{study.slug}-{stem}-problems.csv", path.read_bytes()
