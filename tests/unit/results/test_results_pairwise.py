"""Davidson's Bradley–Terry with ties: known answers, choix where it applies, the both-bad rule, intervals."""
import choix
import numpy as np
import pytest

from backend.results.aggregation import pairwise as pw


def _records(pair_counts):
    """{(i, j): (i wins, j wins, ties, both bad)} -> comparison records, rater and item cycling."""
    out = []
    for (i, j), counts in pair_counts.items():
        for outcome, c in zip(("left", "right", "tie", "both_bad"), counts):
            out += [(i, j, outcome, len(out) % 7, len(out) % 5)] * c
    return out


def centred(x):
    x = np.asarray(x, float)
    return x - x.mean()


def test_three_systems_exact_davidson_frequencies_are_the_mle():
    # π = (4, 1, 1), ν = 1: P(a≻b) = 4/7, P(b≻a) = 1/7, P(tie) = ν√4/7 = 2/7; between b and c 1/3 each. Counts
    # equal to N·P solve the likelihood equations, and ℓ is concave, so this is the MLE.
    data = pw.PairwiseData.from_records(_records({(0, 1): (4, 1, 2, 0), (0, 2): (4, 1, 2, 0), (1, 2): (1, 1, 1, 0)}), 3)
    f = pw.fit(data)
    np.testing.assert_allclose(f.theta, centred(np.log([4, 1, 1])), atol=1e-9)
    assert f.nu == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(f.share, [4 / 6, 1 / 6, 1 / 6], atol=1e-9)


def test_two_systems_closed_form():
    # Saturated: θ_a − θ_b = log(n_a / n_b), ν = t / √(n_a n_b).
    data = pw.PairwiseData.from_records(_records({(0, 1): (9, 4, 3, 0)}), 2)
    f = pw.fit(data)
    assert f.theta[0] - f.theta[1] == pytest.approx(np.log(9 / 4), abs=1e-9)
    assert f.nu == pytest.approx(3 / 6, abs=1e-9)


def test_symmetric_cycle_has_equal_worths_and_tie_rate():
    # a≻b, b≻c, c≻a 5 times each, reversed 2 times, 3 ties each: all worths equal, P(tie) = ν/(2+ν) = 3/10.
    data = pw.PairwiseData.from_records(_records({(0, 1): (5, 2, 3, 0), (1, 2): (5, 2, 3, 0), (2, 0): (5, 2, 3, 0)}), 3)
    f = pw.fit(data)
    np.testing.assert_allclose(f.theta, 0, atol=1e-9)
    assert f.nu == pytest.approx(2 * 3 / 7, abs=1e-9)


def _simulated(n=6, m=500, seed=3):
    rng = np.random.default_rng(seed)
    params = rng.normal(size=n)
    pairs = []
    for _ in range(m):
        i, j = rng.choice(n, 2, replace=False)
        pairs.append((int(i), int(j)) if rng.random() < 1 / (1 + np.exp(params[j] - params[i])) else (int(j), int(i)))
    return pairs


def test_without_ties_equals_choix_mle():
    pairs = _simulated()
    data = pw.PairwiseData.from_records([(a, b, "left", 0, 0) for a, b in pairs], 6)
    f = pw.fit(data)
    assert f.nu == 0 and f.alpha == 0
    np.testing.assert_allclose(f.theta, centred(choix.ilsr_pairwise(6, pairs, tol=1e-12)), atol=1e-7)
    # the winner shown second is the same comparison
    flipped = pw.PairwiseData.from_records([(b, a, "right", 0, 0) for a, b in pairs], 6)
    np.testing.assert_allclose(pw.fit(flipped).theta, f.theta, atol=1e-9)


def test_penalised_fit_equals_choix_opt_pairwise():
    pairs = _simulated(n=5, m=200, seed=8)
    data = pw.PairwiseData.from_records([(a, b, "left", 0, 0) for a, b in pairs], 5)
    f = pw.fit(data, alpha=0.05)
    np.testing.assert_allclose(f.theta, choix.opt_pairwise(5, pairs, alpha=0.05, tol=1e-10), atol=1e-6)


def test_not_connected_uses_the_penalty():
    # system 0 never loses: no finite MLE.
    data = pw.PairwiseData.from_records(_records({(0, 1): (5, 0, 0, 0), (1, 2): (3, 2, 0, 0)}), 3)
    f = pw.fit(data)
    assert not f.connected and f.alpha > 0 and np.isfinite(f.theta).all() and f.theta[0] > f.theta[1] > f.theta[2]


def test_both_bad_excluded_from_fit_by_default_and_reported():
    base = {(0, 1): (6, 3, 1, 0), (1, 2): (4, 4, 2, 0), (0, 2): (5, 2, 0, 0)}
    more = {k: v[:3] + (4,) for k, v in base.items()}
    plain = pw.fit(pw.PairwiseData.from_records(_records(base), 3))
    with_bad = pw.PairwiseData.from_records(_records(more), 3)
    np.testing.assert_allclose(pw.fit(with_bad).theta, plain.theta, atol=1e-9)
    as_tie = pw.fit(with_bad, both_bad="tie")
    assert as_tie.nu > plain.nu
    s = pw.summarise(with_bad, n_boot=50)
    # system 0: 10 + 7 comparisons plus 8 both bad
    assert s["systems"][0]["both_bad"] == 8 and s["systems"][0]["both_bad_share"] == pytest.approx(8 / 25)
    assert s["matrix"]["both_bad_share"][0][1] == pytest.approx(4 / 14)
    with pytest.raises(ValueError, match="both_bad"):
        pw.fit(with_bad, both_bad="loss")


def test_intervals_cover_the_estimate_and_shrink_with_data():
    rng = np.random.default_rng(0)
    theta = np.array([1.0, 0.0, -1.0])

    def sample(m):
        recs = []
        for t in range(m):
            i, j = rng.choice(3, 2, replace=False)
            pi, pj, pt = np.exp(theta[i]), np.exp(theta[j]), 0.5 * np.exp((theta[i] + theta[j]) / 2)
            o = rng.choice(3, p=np.array([pi, pj, pt]) / (pi + pj + pt))
            recs.append((int(i), int(j), ("left", "right", "tie")[o], t % 30, t % 40))
        return pw.PairwiseData.from_records(recs, 3)

    small, big = pw.summarise(sample(150), n_boot=200), pw.summarise(sample(1500), n_boot=200)
    for s in (small, big):
        for row in s["systems"]:
            lo, hi = row["theta_ci"]
            assert lo <= row["theta"] <= hi
    assert np.ptp(big["systems"][0]["theta_ci"]) < np.ptp(small["systems"][0]["theta_ci"])
    assert big["nu_ci"][0] < 0.5 < big["nu_ci"][1]


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="two different systems"):
        pw.PairwiseData.from_records([(1, 1, "left", 0, 0)], 3)
    with pytest.raises(ValueError, match="unknown outcome"):
        pw.PairwiseData.from_records([(0, 1, "win", 0, 0)], 3)
    with pytest.raises(ValueError, match="system indices"):
        pw.PairwiseData.from_records([(0, 5, "left", 0, 0)], 3)
    assert pw.fit(pw.PairwiseData.from_records(_records({(0, 1): (0, 0, 3, 2)}), 2)) is None


def test_position_bias_counts_decided_answers_by_the_side_shown():
    recs = [(0, 1, "left", 0, 0)] * 30 + [(1, 0, "left", 0, 0)] * 30 + [(0, 1, "right", 0, 0)] * 10 + \
        [(0, 1, "tie", 0, 0)] * 5
    pb = pw.position_bias(pw.PairwiseData.from_records(recs, 2))
    assert pb["n_decided"] == 70 and pb["first_share"] == pytest.approx(60 / 70) and pb["p_value"] < 0.001
    even = pw.position_bias(pw.PairwiseData.from_records([(0, 1, "left", 0, 0), (0, 1, "right", 0, 0)], 2))
    assert even["first_share"] == 0.5 and even["p_value"] == pytest.approx(1.0)


def test_rater_agreement_flags_the_rater_who_answers_against_the_others():
    recs = []
    for rater in range(4):
        for t in range(20):
            i, j = (0, 1) if t % 2 else (1, 2)
            good = rater != 3          # rater 3 always prefers the worse system
            recs.append((i, j, "left" if good else "right", rater, t % 5))
    data = pw.PairwiseData.from_records(recs + [(2, 0, "left", 0, 0)], 3)
    ra = pw.rater_agreement(data, pw.fit(data))
    assert ra["tau"][3] == pytest.approx(-1.0) and all(ra["tau"][:3] > 0.8)
    assert ra["n"].tolist() == [21, 20, 20, 20]


def test_a_pilot_whose_maximum_likelihood_is_at_infinity_gets_the_penalised_fit():
    """One win and one tie between the same two systems: the graph is connected (a tie counts half a win each way),
    yet the Davidson likelihood grows without bound (d → ∞, ν → ∞). A three-answer pilot like this must still give
    a results page: the fit falls back to the small penalty, as for a graph that is not connected."""
    d = pw.PairwiseData(left=np.array([2, 0]), right=np.array([0, 2]), outcome=np.array([pw.LEFT, pw.TIE]),
                        raters=np.array([0, 1]), items=np.array([0, 0]), n_systems=3)
    f = pw.fit(d)
    assert f.alpha > 0 and not f.connected and np.isfinite(f.theta).all() and f.theta[1] > f.theta[0]
    out = pw.summarise(d, n_boot=50, seed=1)
    assert out["fitted"] and not out["connected"]
