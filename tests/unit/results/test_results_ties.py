"""Ties from merged candidates (issue 18, point 1): several systems produced one candidate, raters saw it once,
and its place is shared. Each statistic's stated tie rule (docs/results.md, "Merged candidates"), checked on cases
small enough to work out by hand."""
import choix
import numpy as np
import pytest

from backend.results.aggregation import RankingData, analyse, counts
from backend.results.aggregation import agreement as ag
from backend.results.aggregation import plackett_luce as pl
from backend.results.aggregation.bootstrap import cluster_bootstrap
from backend.results.aggregation.io import from_snapshot
from tests.fixtures import rank_counts

# Systems 0..3. Ranking 1: 0 first, 1 and 2 share second place (one merged candidate), 3 last. Ranking 2: reversed.
TIED = [[0, (1, 2), 3], [3, 2, 1, 0]]


def test_tie_flags_and_the_two_rank_conventions():
    d = RankingData.from_lists(TIED)
    assert d.ties.tolist() == [[False, False, True, False], [False, False, False, False]]
    assert d.tied_rankings.tolist() == [True, False]
    # Shared rank (competition, 1-2-2-4): both tied systems at the place of the merged candidate.
    assert d.shared_positions[0].tolist() == [1, 2, 2, 4]
    # Mid-rank (1-2.5-2.5-4): the mean place over the tie's two orderings.
    assert d.positions[0].tolist() == [1, 2.5, 2.5, 4]
    assert RankingData.from_lists([[(0, 1, 2)]]).shared_positions[0].tolist() == [1, 1, 1]
    assert RankingData.from_lists([[(0, 1, 2)]]).positions[0].tolist() == [2, 2, 2]


def test_bad_tie_flags_are_refused():
    r = np.array([[0, 1, -1]])
    with pytest.raises(ValueError, match="never the first column"):
        RankingData(rankings=r, raters=[0], items=[0], n_systems=3, ties=np.array([[True, False, False]]))
    with pytest.raises(ValueError, match="never the first column or padding"):
        RankingData(rankings=r, raters=[0], items=[0], n_systems=3, ties=np.array([[False, False, True]]))
    with pytest.raises(ValueError, match="shape"):
        RankingData(rankings=r, raters=[0], items=[0], n_systems=3, ties=np.array([[False, True]]))
    # All-false flags are no ties at all.
    assert RankingData(rankings=r, raters=[0], items=[0], n_systems=3, ties=np.zeros((1, 3), bool)).ties is None


def test_rank_histogram_counts_the_shared_rank():
    h = rank_counts.rank_histogram(RankingData.from_lists(TIED))
    # System 1: 2nd (shared) in ranking 1, 3rd in ranking 2. System 2: 2nd in both. Nobody is 3rd in ranking 1.
    np.testing.assert_allclose(h[1], [0, 0.5, 0.5, 0])
    np.testing.assert_allclose(h[2], [0, 1.0, 0, 0])
    np.testing.assert_allclose(h[:, 2], [0, 0.5, 0, 0])
    np.testing.assert_allclose(h.sum(axis=1), 1.0)  # each system's shares still sum to one


def test_mean_rank_borda_and_win_rates_average_over_the_tie():
    d = RankingData.from_lists(TIED)
    np.testing.assert_allclose(rank_counts.mean_rank(d), [2.5, (2.5 + 3) / 2, (2.5 + 2) / 2, 2.5])
    # Borda: systems ranked below, ½ per tied one. System 1: 1 + ½ (ranking 1) + 1 (ranking 2).
    np.testing.assert_allclose(rank_counts.borda(d), [3, 2.5, 3.5, 3])
    wins, pairs, rate = rank_counts.win_matrix(d)
    assert wins[1, 2] == 0.5 and wins[2, 1] == 1.5 and pairs[1, 2] == 2
    assert rate[1, 2] == 0.25 and rate[2, 1] == 0.75
    off = ~np.eye(4, dtype=bool)
    np.testing.assert_allclose((rate + rate.T)[off], 1.0)
    # Complete lists: Borda = Σ (n − mid-rank).
    np.testing.assert_allclose(rank_counts.borda(d), (4 - d.positions).sum(axis=0))


def test_plackett_luce_averages_the_likelihood_over_the_tie_two_systems():
    # a > b twice and one tie: ℓ = 2 log p + ½ log p + ½ log(1 − p), p = P(a > b), so p = 2.5 / 3 = 5/6
    # and θ_a − θ_b = log 5.
    fit = pl.fit(RankingData.from_lists([[0, 1], [0, 1], [(0, 1)]]))
    assert fit.theta[0] - fit.theta[1] == pytest.approx(np.log(5), abs=1e-6)
    # One win each way and a tie: equal worths.
    np.testing.assert_allclose(pl.fit(RankingData.from_lists([[0, 1], [1, 0], [(0, 1)]])).theta, [0, 0], atol=1e-9)


def test_plackett_luce_tie_average_equals_choix_on_the_orderings_with_half_weight():
    tied = [[0, (1, 2)], [2, 0, 1], [1, 2, 0], [(0, 2), 1], [0, 1, 2], [(1, 2), 0]]
    fit = pl.fit(RankingData.from_lists(tied))
    # The same likelihood with integer weights: untied rankings twice, each ordering of a tie once.
    doubled = []
    for r in tied:
        orders = [[]]
        for entry in r:
            group = list(entry) if isinstance(entry, tuple) else [entry]
            if len(group) == 1:
                orders = [o + group for o in orders]
            else:
                orders = [o + g for o in orders for g in (group, group[::-1])]
        doubled += orders * (2 if len(orders) == 1 else 1)
    ref = np.asarray(choix.ilsr_rankings(3, doubled, alpha=0.0, max_iter=500, tol=1e-10))
    np.testing.assert_allclose(fit.theta, ref - ref.mean(), atol=1e-6)
    assert fit.alpha == 0.0 and fit.connected


def test_a_tie_of_the_ground_truth_with_a_model_keeps_the_mle_finite():
    # The ground truth (0) always wins, once tied with model 1: the tie is half a loss for 0, so the graph is
    # strongly connected and no prior is needed.
    d = RankingData.from_lists([[0, 1, 2], [0, 2, 1], [(0, 1), 2], [0, 1, 2]])
    fit = pl.fit(d)
    assert fit.connected and fit.alpha == 0.0 and fit.never_lost == []
    assert np.all(np.isfinite(fit.theta)) and fit.theta[0] > fit.theta[1] > fit.theta[2]


def test_large_tie_groups_are_averaged_over_a_seeded_sample_of_orderings():
    rows = np.array([[0, 1, 2, 3, 4, 5, 6]])
    ties = np.array([[False, True, True, True, True, True, True]])  # 7! = 5040 orderings
    orders, src, wt = pl.tie_orderings(rows, ties)
    assert len(orders) == pl.MAX_TIE_ORDERINGS and wt.sum() == pytest.approx(1.0) and (src == 0).all()
    small, _, w2 = pl.tie_orderings(np.array([[0, 1, 2, 3]]), np.array([[False, True, False, True]]))
    assert sorted(map(tuple, small.tolist())) == [(0, 1, 2, 3), (0, 1, 3, 2), (1, 0, 2, 3), (1, 0, 3, 2)]
    np.testing.assert_allclose(w2, 0.25)


def test_bootstrap_refits_of_tied_data_start_from_the_same_likelihood():
    rng = np.random.default_rng(3)
    base = [list(rng.permutation(4)) for _ in range(60)]
    lists = [[r[0], (r[1], r[2]), r[3]] if k % 3 == 0 else r for k, r in enumerate(base)]
    d = RankingData.from_lists(lists, raters=np.arange(60) % 12, items=np.arange(60) // 3)
    fit = pl.fit(d)
    p = counts.patterns(d)
    theta, ok = pl.ilsr_batched(pl.lsr_design(p, fit.systems), p.counts[None], initial=np.zeros(4))
    assert ok[0]
    np.testing.assert_allclose(theta[0], fit.theta, atol=1e-7)
    boot = cluster_bootstrap(d, n_boot=50, seed=1, fit=fit)
    lo, hi = boot.ci("theta")
    assert np.all(lo <= fit.theta + 1e-9) and np.all(fit.theta <= hi + 1e-9)


def test_position_bias_counts_a_merged_candidate_once_at_its_place():
    # Four systems, three shown: display 0 shows system 0, display 1 the merged candidate of systems 1 and 2
    # (named by system 1), display 2 system 3.
    shown = [[0, 1, 3], [3, 1, 0]]
    d = RankingData.from_lists([[(1, 2), 0, 3], [3, 0, (1, 2)]], shown=shown, n_systems=4)
    pb = ag.position_bias(d)
    assert pb.n_positions == 3 and pb.n_rankings == 2
    # Ranking 1: the merged candidate (display 1) first, then display 0, then display 2.
    # Ranking 2: display 0 (system 3) first, display 2 (system 0) second, the merged one (display 1) last.
    np.testing.assert_allclose(pb.mean_rank, [(2 + 1) / 2, (1 + 3) / 2, (3 + 2) / 2])
    np.testing.assert_allclose(pb.first_share, [0.5, 0.5, 0])


def test_agreement_uses_mid_ranks_and_the_whole_analysis_reports_the_ties():
    rng = np.random.default_rng(5)
    base = [list(rng.permutation(4)) for _ in range(24)]
    lists = [[r[0], (r[1], r[2]), r[3]] if k % 4 == 0 else r for k, r in enumerate(base)]
    d = RankingData.from_lists(lists, raters=np.arange(24) % 6, items=np.arange(24) // 3)
    w = ag.agreement_w(d, d.ranked_systems)
    assert np.isfinite(w.overall) and w.n_rankings == 24
    out = analyse(d, n_boot=40)
    assert out["n_tied"] == 6
    assert any(m["key"] == "ties" and "6 of 24 rankings" in m["text"] for m in out["messages"])
    assert out["friedman"] is not None and out["pl"]["connected"]


def test_snapshot_merges_become_ties():
    snap = {"content": {
        "items": [{"id": 1, "external_id": "i1", "check_kind": ""}],
        "systems": [{"name": "gt", "kind": "ground_truth"}, {"name": "beam", "kind": "builtin"},
                    {"name": "greedy", "kind": "builtin"}],
        "candidates": [{"id": 10, "item": "i1", "system": "gt"}, {"id": 11, "item": "i1", "system": "beam"},
                       {"id": 12, "item": "i1", "system": "greedy", "merged_into": 11}],
        "assignments": [{"rater": "r0001"}],
        "tasks": [{"id": 1, "rater": "r0001", "item": "i1", "purpose": "rating", "status": "accepted",
                   "shown_order": [11, 10], "ranking": [0, 1], "ranked_candidates": [11, 10], "seconds": 30}],
    }}
    data, labels = from_snapshot(snap)
    assert labels == ["gt", "beam", "greedy"]
    assert data.rankings.tolist() == [[1, 2, 0]] and data.ties.tolist() == [[False, True, False]]
    assert data.shared_positions.tolist() == [[3, 1, 1]]
