"""Adaptive allocation, the results side (issue 20, point 3; per-study option `Study.adaptive_allocation`).

After an aggregation of a study that allocates adaptively, each system's overlap score (how much its worth
interval overlaps the other systems', `aggregation.adaptive.overlap_scores`) is written to
`Study.allocation_scores` as {"systems": {system id: score}, "n_rankings": n}. The rater pool
(backend/raters/adaptive.py, a lower layer that may not import this app) reads those scores, hands out first the
items whose systems overlap most, and sends `backend.results.refresh_allocation` by name on the web queue when
enough new ratings arrived for a refit.

Until the first refit (or with no finite intervals) the scores are empty and allocation stays uniform.
docs/results.md gives the rule, what it gains and what it risks.
"""
from __future__ import annotations

import numpy as np

from backend.studies.models import Study

from .aggregation.adaptive import overlap_scores


def worth_rows(payload: dict) -> list[dict]:
    """The per-system rows ({"system": index, "theta_ci": [lo, hi]}) of the study's own worth fit: the ranking's
    Plackett–Luce summary, or for pairwise and best of N their first question's fit (backend/results/protocols.py)."""
    proto = payload.get("protocol_results") or {}
    if proto.get("choice"):
        first = (proto.get("criteria") or [{}])[0].get("key")
        return ((proto.get("by_criterion") or {}).get(first) or {}).get("systems") or []
    return payload.get("summary") or []


def system_intervals(payload: dict) -> dict[int, tuple[float, float]]:
    """{system id: (lo, hi)} of the fitted log-worths in a stored aggregation payload (systems without a
    finite interval are left out)."""
    meta = payload.get("systems_meta") or []
    out = {}
    for row in worth_rows(payload):
        j = row.get("system")
        lo, hi = (row.get("theta_ci") or [None, None])[:2]
        if j is None or j >= len(meta) or lo is None or hi is None:
            continue
        if np.isfinite(lo) and np.isfinite(hi):
            out[int(meta[j]["id"])] = (float(lo), float(hi))
    return out


def scores_from_payload(payload: dict) -> dict[str, float]:
    """{system id (str, as JSON keys are): overlap score}; empty when fewer than two systems have intervals."""
    iv = system_intervals(payload)
    if len(iv) < 2:
        return {}
    ids = sorted(iv)
    lo = np.array([iv[i][0] for i in ids])
    hi = np.array([iv[i][1] for i in ids])
    return {str(i): round(float(s), 6) for i, s in zip(ids, overlap_scores(lo, hi))}


def store_scores(study: Study, payload: dict, n_rankings: int) -> dict[str, float]:
    """Write the study's allocation scores from an aggregation payload (only for adaptive studies)."""
    scores = scores_from_payload(payload) if study.adaptive_allocation else {}
    Study.objects.filter(pk=study.pk).update(allocation_scores={"systems": scores, "n_rankings": int(n_rankings)})
    return scores
