"""The preference pairs each protocol's answer implies."""
from math import comb

import pytest

from backend.results.aggregation.preferences import PreferenceError, distinct_outputs, implied_pairs


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_a_ranking_of_n_gives_every_higher_over_every_lower(n):
    shown = [f"c{k}" for k in range(n)]
    answer = list(reversed(range(n)))
    pairs = implied_pairs("ranking", shown, answer)
    assert len(pairs) == comb(n, 2)
    rank = {shown[k]: pos for pos, k in enumerate(answer)}
    assert all(rank[a] < rank[b] and label == "preferred" for a, b, label in pairs)


def test_pairwise_answers():
    assert implied_pairs("pairwise", ["a", "b"], {"verdict": "pick", "pick": 1}) == [("b", "a", "preferred")]
    assert implied_pairs("pairwise", ["a", "b"], {"verdict": "same", "pick": None}) == [("a", "b", "tie")]
    assert implied_pairs("pairwise", ["a", "b"], {"verdict": "all_bad", "pick": None}) == [("a", "b", "both_bad")]


def test_best_of_n_answers():
    shown = ["a", "b", "c", "d"]
    assert implied_pairs("best_of_n", shown, {"verdict": "pick", "pick": 2}) == [
        ("c", "a", "preferred"), ("c", "b", "preferred"), ("c", "d", "preferred")]
    good = implied_pairs("best_of_n", shown, {"verdict": "all_good", "pick": None})
    assert len(good) == 6 and {p[2] for p in good} == {"all_good"}
    assert {p[2] for p in implied_pairs("best_of_n", shown[:3], {"verdict": "all_bad", "pick": None})} == {"all_bad"}


def test_pairs_between_identical_outputs_are_dropped():
    pairs = implied_pairs("ranking", [1, 2, 3], [0, 1, 2])
    assert distinct_outputs(pairs, {3: 1}) == [(1, 2, "preferred"), (2, 3, "preferred")]


@pytest.mark.parametrize("protocol, shown, answer, match", [
    ("ranking", ["a", "b"], [0, 0], "distinct display indices"),
    ("ranking", ["a", "b"], [0, 2], "distinct display indices"),
    ("pairwise", ["a", "b"], {"verdict": "all_good", "pick": None}, "not one of"),
    ("pairwise", ["a", "b", "c"], {"verdict": "pick", "pick": 0}, "shows 2"),
    ("best_of_n", ["a", "b"], {"verdict": "pick", "pick": 5}, "display index"),
    ("best_of_n", ["a", "b"], [0, 1], "verdict"),
    ("likert", ["a"], 3, "unknown protocol"),
])
def test_answers_that_do_not_fit_are_refused(protocol, shown, answer, match):
    with pytest.raises(PreferenceError, match=match):
        implied_pairs(protocol, shown, answer)
