"""analyse() on bad input: zero rankings, one system, a never-ranked system, partial lists — clear
messages, no exception, no NaN anywhere in the output or the figures."""
import json
import re

import numpy as np
import pytest

from backend.results import figures
from backend.results.aggregation import RankingData, analyse
from backend.results.aggregation.simulate import simulate_study

NAN = re.compile(r"\bnan\b|\binf\b", re.IGNORECASE)


def _assert_clean(out):
    text = json.dumps(out, allow_nan=False)          # raises on NaN/inf
    assert not NAN.search(text)
    for name in figures.available(out):
        svg = figures.to_svg(figures.build(out, name), name)
        assert not NAN.search(svg), name
    return text


def _keys(out):
    return {m["key"] for m in out["messages"]}


def test_zero_rankings():
    d = RankingData(rankings=np.zeros((0, 3), int), raters=[], items=[], n_systems=3)
    out = analyse(d, labels=["A", "B", "C"], n_boot=50)
    assert "no_rankings" in _keys(out)
    assert out["n_rankings"] == 0
    assert figures.available(out) == []
    _assert_clean(out)


def test_one_system():
    d = RankingData.from_lists([[0], [0], [0]], n_systems=1)
    out = analyse(d, labels=["Only"], n_boot=50)
    assert "one_system" in _keys(out)
    assert "Only" in next(m["text"] for m in out["messages"] if m["key"] == "one_system")
    assert figures.available(out) == []
    _assert_clean(out)


def test_a_system_that_is_never_ranked():
    d = RankingData.from_lists([[0, 1], [1, 0], [0, 1], [0, 1]], raters=[0, 1, 0, 1], items=[0, 0, 1, 1], n_systems=3)
    out = analyse(d, labels=["A", "B", "Never"], n_boot=100)
    assert "never_ranked" in _keys(out)
    assert out["never_ranked"] == [2]
    row = out["summary"][2]
    assert row["mean_rank"] is None and row["n_rankings"] == 0 and row["mean_rank_ci"] == [None, None]
    assert "rank_distribution" in figures.available(out)
    _assert_clean(out)


def test_partial_lists_from_an_import():
    lists = [[0, 1, 2, 3], [2, 0], [3, 1, 0], [1, 2], [0, 3, 2], [2, 1, 3, 0], [3, 2], [0, 1, 2, 3]]
    d = RankingData.from_lists(lists, raters=[0, 1, 2, 0, 1, 2, 0, 1], items=[0, 0, 0, 1, 1, 1, 2, 2], n_systems=4)
    out = analyse(d, labels=list("ABCD"), n_boot=100)
    assert "partial" in _keys(out)
    assert out["n_partial"] == 5 and out["n_complete"] == 3
    assert out["win"]["pairs"][0][1] == 4
    _assert_clean(out)


def test_system_always_first_gets_the_prior_message():
    lists = [[0, 1, 2], [0, 2, 1]] * 6
    d = RankingData.from_lists(lists, raters=np.arange(12) % 4, items=np.arange(12) // 3, n_systems=3)
    out = analyse(d, labels=["GT", "B", "C"], n_boot=100)
    assert "pl_prior" in _keys(out)
    assert "GT" in next(m["text"] for m in out["messages"] if m["key"] == "pl_prior")
    _assert_clean(out)


def test_single_rater_single_item():
    d = RankingData.from_lists([[0, 1, 2]], n_systems=3)
    out = analyse(d, labels=list("ABC"), n_boot=50)
    assert out["friedman"] is None and "friedman" in _keys(out)
    _assert_clean(out)


def test_all_rankings_identical():
    d = RankingData.from_lists([[0, 1, 2]] * 9, raters=np.arange(9) % 3, items=np.arange(9) // 3, n_systems=3)
    out = analyse(d, labels=list("ABC"), n_boot=50)
    assert out["kendall_w"]["overall"] == pytest.approx(1.0)
    _assert_clean(out)


def test_full_simulated_study_has_every_figure():
    d = simulate_study([1, 0.5, 0, -0.2, -0.6, -1.2], n_items=20, raters_per_item=3, items_per_rater=5,
                       rng=np.random.default_rng(0))
    metrics = [{"name": "BLEU", "higher_is_better": True, "item": np.random.default_rng(1).random((20, 6))}]
    out = analyse(d, labels=[f"S{j}" for j in range(6)], n_boot=200, metrics=metrics)
    from backend.results.aggregation import clean, rater_aware

    out["rater_aware"] = clean(rater_aware.summarise(d, out["labels"], n_boot=100))   # as computing.py adds it
    assert set(figures.available(out)) == set(figures.FIGURES) - set(figures.PROTOCOL_FIGURES)
    text = _assert_clean(out)
    assert "N = 60 accepted rankings" in figures.to_svg(figures.build(out, "rank_distribution"), "rank_distribution")
    assert len(text) > 1000


def test_cd_cliques():
    order, groups = figures.cliques([1.0, 1.5, 3.0, 3.2], cd=1.0)
    assert order == [0, 1, 2, 3]
    assert groups == [(0, 1), (2, 3)]
