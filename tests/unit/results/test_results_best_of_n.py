"""Best of N as Plackett–Luce top-1: choix agreement, a hand-solved case, all good / all bad shares, merges."""
import choix
import numpy as np
import pytest

from backend.results.aggregation import best_of_n as bn


def _data(tasks, n):
    """tasks: (shown groups, verdict name, pick index or -1)."""
    return bn.BestOfNData(shown=[t[0] for t in tasks], verdict=[bn.VERDICTS[t[1]] for t in tasks],
                          pick=[t[2] for t in tasks], raters=[k % 4 for k in range(len(tasks))],
                          items=[k % 6 for k in range(len(tasks))], n_systems=n)


def test_agrees_with_choix_top1():
    rng = np.random.default_rng(1)
    n, theta = 5, rng.normal(size=5)
    tasks, top1 = [], []
    for _ in range(300):
        S = rng.choice(n, rng.integers(2, 5), replace=False)
        p = np.exp(theta[S]) / np.exp(theta[S]).sum()
        c = int(rng.choice(len(S), p=p))
        tasks.append(([[int(s)] for s in S], "pick", c))
        top1.append((int(S[c]), [int(s) for k, s in enumerate(S) if k != c]))
    f = bn.fit(_data(tasks, n))
    ref = choix.ilsr_top1(n, top1, tol=1e-12)
    np.testing.assert_allclose(f.theta, ref - ref.mean(), atol=1e-7)


def test_two_shown_is_bradley_terry_closed_form():
    # Best of 2 with a picked 3 times and b once: P(a) = 3/4, θ_a − θ_b = log 3.
    tasks = [([[0], [1]], "pick", 0)] * 3 + [([[1], [0]], "pick", 0)]
    f = bn.fit(_data(tasks, 2))
    assert f.theta[0] - f.theta[1] == pytest.approx(np.log(3), abs=1e-9)


def test_three_shown_exact_frequencies():
    # Always all three shown; picks 4:2:1 match w ∝ (4, 2, 1) exactly, which is then the MLE.
    tasks = [([[0], [1], [2]], "pick", 0)] * 4 + [([[0], [1], [2]], "pick", 1)] * 2 + [([[2], [0], [1]], "pick", 0)]
    f = bn.fit(_data(tasks, 3))
    np.testing.assert_allclose(f.share, [4 / 7, 2 / 7, 1 / 7], atol=1e-9)


def test_all_good_and_all_bad_shares_per_system():
    tasks = ([([[0], [1], [2]], "pick", 0)] * 2 + [([[0], [1], [2]], "all_good", -1)] +
             [([[1], [2], [3]], "all_bad", -1)] * 2 + [([[3], [0]], "pick", 1)] + [([[1], [3]], "pick", 0)])
    s = bn.summarise(_data(tasks, 4), n_boot=40)
    by = {r["system"]: r for r in s["systems"]}
    assert by[0]["n_shown"] == 4 and by[0]["all_good_share"] == pytest.approx(1 / 4) and by[0]["all_bad_share"] == 0
    assert by[1]["n_shown"] == 6 and by[1]["all_bad_share"] == pytest.approx(2 / 6)
    assert by[3]["all_bad_share"] == pytest.approx(2 / 4) and by[3]["all_good_share"] == 0
    assert by[0]["pick_share"] == pytest.approx(3 / 4)
    assert s["verdicts"] == {"pick": 4, "all_good": 1, "all_bad": 2}
    assert not any(np.isnan(v) for v in by[0]["all_bad_share_ci"])


def test_all_good_and_all_bad_stay_out_of_the_fit():
    tasks = [([[0], [1]], "pick", 0)] * 3 + [([[0], [1]], "pick", 1)]
    noisy = tasks + [([[0], [1]], "all_good", -1)] * 5 + [([[1], [0]], "all_bad", -1)] * 5
    np.testing.assert_allclose(bn.fit(_data(noisy, 2)).theta, bn.fit(_data(tasks, 2)).theta, atol=1e-12)


def test_a_picked_merged_candidate_splits_between_its_systems():
    # Candidate {1, 2} (identical outputs) picked over 0: each of 1 and 2 is chosen over 0 with weight 1/2.
    merged = [([[0], [1, 2]], "pick", 1)] * 2 + [([[0], [1, 2]], "pick", 0)]
    d = _data(merged, 3)
    _task, chosen, offered, weight = d.choices()
    assert sorted(zip(chosen.tolist(), offered, weight.tolist())) == [
        (0, (0, 1, 2), 1.0), (1, (0, 1), 0.5), (1, (0, 1), 0.5), (2, (0, 2), 0.5), (2, (0, 2), 0.5)]
    f = bn.fit(d)
    assert f.theta[1] == pytest.approx(f.theta[2])
    assert d.incidence[0].tolist() == [1, 1, 1] and d.picked[0].tolist() == [0, 1, 1]


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="at least 2"):
        _data([([[0]], "pick", 0)], 2)
    with pytest.raises(ValueError, match="only a PICK"):
        _data([([[0], [1]], "all_good", 1)], 2)
    with pytest.raises(ValueError, match="distinct systems"):
        _data([([[0], [0]], "pick", 0)], 2)


def test_no_picks_is_no_fit_but_still_shares():
    assert bn.summarise(_data([], 3), n_boot=10)["fitted"] is False
    s = bn.summarise(_data([([[0], [1]], "all_bad", -1)] * 3, 2), n_boot=10)
    assert s["fitted"] is False and s["systems"][0]["all_bad_share"] == 1.0


def test_position_bias_by_display_position():
    tasks = [([[0], [1], [2]], "pick", 0)] * 6 + [([[2], [0], [1]], "pick", 1)] * 3 + [([[0], [1]], "pick", 1)]
    pb = bn.position_bias(_data(tasks, 3))
    assert pb["n_shown"] == 3 and pb["n_picks"] == 9
    np.testing.assert_allclose(pb["first_share"], [6 / 9, 3 / 9, 0])
    assert pb["p_value"] < 0.05


def test_rater_agreement_with_the_others_picks():
    tasks, raters = [], []
    for r in range(4):
        for _ in range(10):
            tasks.append(([[0], [1], [2]], "pick", 2 if r == 3 else 0))
            raters.append(r)
    tasks.append(([[0], [1], [2]], "pick", 1))
    raters.append(0)
    d = bn.BestOfNData(shown=[t[0] for t in tasks], verdict=[0] * len(tasks), pick=[t[2] for t in tasks],
                       raters=raters, items=[0] * len(tasks), n_systems=3)
    ra = bn.rater_agreement(d, bn.fit(d))
    assert ra["tau"][3] == pytest.approx(-1.0) and all(ra["tau"][:3] > 0.5)
    assert ra["n"][1] == 20   # 10 picks, each over 2 others
