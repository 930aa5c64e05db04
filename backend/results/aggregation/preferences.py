"""Preference pairs for training (DPO, reward models): the (chosen, rejected) pairs each answer implies.

Every protocol's answer is read as pairs of shown candidates, in display positions:

- ranking (derivation "ranking"): a ranking of n candidates, best first, says that every candidate is preferred
  to every one ranked below it: n(n−1)/2 pairs, each labelled "preferred". (These are the pairwise
  comparisons a Plackett–Luce ranking implies; the pairs of one ranking are not independent, which is why the
  statistics never resample them one by one.)
- pairwise ("pairwise"): a pick gives one "preferred" pair; "about the same" one pair labelled "tie" and
  "both bad" one labelled "both_bad" (in display order: chosen = A, rejected = B carry no preference there).
- best of N ("best_of_n"): a pick is preferred to each other shown candidate: N−1 "preferred" pairs; "all good"
  and "all bad" give every pair of the shown candidates (in display order) labelled "all_good" / "all_bad".

Identical candidates merged into one (Candidate.merged_into) are one candidate here, credited to all of its
systems by the caller; a pair between two candidates that are the same output (same merge root) is never
emitted, whatever the answer.
"""
from __future__ import annotations

from itertools import combinations

RANKING, PAIRWISE, BEST_OF_N = "ranking", "pairwise", "best_of_n"
LABELS = ("preferred", "tie", "both_bad", "all_good", "all_bad")


class PreferenceError(ValueError):
    pass


def implied_pairs(protocol: str, shown: list, answer) -> list[tuple[object, object, str]]:
    """(chosen, rejected, label) for one criterion's answer of a task that showed `shown` (display order).
    Raises PreferenceError when the answer does not fit the protocol or the shown candidates."""
    n = len(shown)
    if protocol == RANKING:
        if not isinstance(answer, list) or sorted(answer) != sorted(set(answer)) or \
                any(not isinstance(k, int) or not 0 <= k < n for k in answer):
            raise PreferenceError(f"a ranking answer lists distinct display indices 0..{n - 1}; got {answer!r}")
        ranked = [shown[k] for k in answer]
        return [(a, b, "preferred") for a, b in combinations(ranked, 2)]
    if protocol not in (PAIRWISE, BEST_OF_N):
        raise PreferenceError(f"unknown protocol {protocol!r}")
    if not isinstance(answer, dict) or "verdict" not in answer:
        raise PreferenceError(f"a {protocol} answer is {{'verdict', 'pick'}}; got {answer!r}")
    verdict, pick = answer["verdict"], answer.get("pick")
    allowed = {"pick", "same", "all_bad"} if protocol == PAIRWISE else {"pick", "all_good", "all_bad"}
    if verdict not in allowed:
        raise PreferenceError(f"verdict {verdict!r} is not one of {sorted(allowed)} for {protocol}")
    if protocol == PAIRWISE and n != 2:
        raise PreferenceError(f"a pairwise task shows 2 candidates, not {n}")
    if verdict == "pick":
        if not isinstance(pick, int) or not 0 <= pick < n:
            raise PreferenceError(f"pick must be a display index 0..{n - 1}; got {pick!r}")
        return [(shown[pick], shown[k], "preferred") for k in range(n) if k != pick]
    label = {"same": "tie", "all_bad": "both_bad" if protocol == PAIRWISE else "all_bad", "all_good": "all_good"}[verdict]
    return [(a, b, label) for a, b in combinations(shown, 2)]


def distinct_outputs(pairs, root: dict) -> list:
    """The pairs whose two candidates are different outputs: `root` maps a candidate to the candidate it was
    merged into (itself when it was not merged)."""
    return [p for p in pairs if root.get(p[0], p[0]) != root.get(p[1], p[1])]
