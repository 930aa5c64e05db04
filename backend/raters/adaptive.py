"""Adaptive allocation, the pool side (per-study option `Study.adaptive_allocation`, off by default).

The results app writes each system's overlap score (how much its worth interval overlaps the others') to
`Study.allocation_scores` after a refit (backend/results/allocation.py). Here those scores order the work:
- `item_priorities`: an item's priority is the summed score of the systems its candidates show (a merged
  candidate counts for every system that produced it); the pool hands out the open items with the highest
  first (each still takes at most ratings_per_item distinct raters). When every item shows the same systems
  (a ranking study with complete items) the priorities are equal and the order stays uniform.
- `candidate_scores`: in the pairwise and best-of-N protocols, among an item's least-used counterbalanced
  windows the pool picks the one whose shown candidates score highest, so the close systems meet more often.
- `refit_if_due`: after an accepted rating, ask the web worker (by task name: this app may not import the
  results app) for a refit once enough new ratings arrived (`results.allocation.refresh_due`), at most one
  request per REQUEST_COOLDOWN seconds.
With no scores yet (the first ratings, or the option off) every priority is 0 and allocation is uniform.
"""
from __future__ import annotations

import logging
from datetime import timedelta

from django.core.cache import cache
from django.db.models import Q

from backend.raters import clock
from backend.raters.models import Task
from backend.studies.models import Candidate, Study

log = logging.getLogger(__name__)

REFIT_TASK = "backend.results.refresh_allocation"
REQUEST_COOLDOWN = timedelta(seconds=20)
# The first refit waits for MIN_RATINGS accepted ratings; each later one for REFIT_GROWTH × the last refit's
# count more, at most REFIT_STEP.
MIN_RATINGS, REFIT_STEP, REFIT_GROWTH = 10, 25, 0.2


def system_scores(study: Study) -> dict[int, float]:
    if not study.adaptive_allocation:
        return {}
    raw = (study.allocation_scores or {}).get("systems") or {}
    return {int(k): float(v) for k, v in raw.items()}


def item_priorities(study: Study, item_ids) -> dict[int, float]:
    """{item id: priority} for the given items (0 for all when the study has no scores)."""
    scores = system_scores(study)
    out = dict.fromkeys(item_ids, 0.0)
    if not scores or not out:
        return out
    for item_id, system_id in Candidate.objects.filter(item_id__in=list(out)).values_list("item_id", "system_id"):
        out[item_id] += scores.get(system_id, 0.0)
    return out


def candidate_scores(study: Study, candidate_ids) -> dict[int, float]:
    """{candidate id: summed score of its system and of the systems merged into it}; empty without scores."""
    scores = system_scores(study)
    if not scores:
        return {}
    out = dict.fromkeys(candidate_ids, 0.0)
    rows = Candidate.objects.filter(Q(id__in=list(out)) | Q(merged_into_id__in=list(out)))
    for cid, merged_into, system_id in rows.values_list("id", "merged_into_id", "system_id"):
        key = cid if cid in out else merged_into
        out[key] += scores.get(system_id, 0.0)
    return out


def refit_due(n_accepted: int, n_last: int) -> bool:
    """Is a refit due at n_accepted accepted ratings, when the last one used n_last?"""
    if n_accepted < MIN_RATINGS:
        return False
    if n_last <= 0:
        return True
    return n_accepted - n_last >= min(REFIT_STEP, max(1, int(REFIT_GROWTH * n_last)))


def refit_if_due(study: Study) -> bool:
    """Send the refit task when due (True if sent). Never raises: a broker outage only delays the refit."""
    if not study.adaptive_allocation:
        return False
    n_last = int((study.allocation_scores or {}).get("n_rankings") or 0)
    n = Task.objects.filter(assignment__study=study, purpose=Task.Purpose.RATING, status=Task.Status.ACCEPTED,
                            item__check_kind="").count()
    if not refit_due(n, n_last):
        return False
    # One request per study per cooldown across every web process (the cache is Redis under make run).
    if not cache.add(f"allocation-refit:{study.pk}", clock.now().isoformat(), REQUEST_COOLDOWN.total_seconds()):
        return False
    try:
        from backend.celery import app
        from worker.celery_config import WEB

        app.send_task(REFIT_TASK, args=[study.pk], queue=WEB, retry=False)
        return True
    except Exception as exc:  # noqa: BLE001 — the rater's submission must not fail on the broker
        log.warning("could not request an allocation refit for %s: %s", study.slug, exc)
        cache.delete(f"allocation-refit:{study.pk}")
        return False
