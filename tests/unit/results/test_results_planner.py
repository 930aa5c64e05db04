"""Study planner: the simulated interval widths it predicts are the cluster-bootstrap widths a study of that size
gets (within 15 %), and its power and pilot answers behave."""
import numpy as np

from backend.results.aggregation import bootstrap as bs
from backend.results.aggregation import planner
from backend.results.aggregation.simulate import simulate_study


def test_predicted_width_matches_the_bootstrap_width_of_fresh_studies():
    theta = planner.worths_from_gaps([0.3, 0.3, 0.3, 0.3])
    p = planner.plan(theta, n_items=40, items_per_rater=8, raters_per_item=(2, 4), n_sims=80, seed=1)
    assert p.points[1].half_width.max() < p.points[0].half_width.max()       # more raters, narrower
    rng = np.random.default_rng(7)
    for pt in p.points:
        widths = []
        for _ in range(10):
            d = simulate_study(theta, n_items=40, raters_per_item=pt.raters_per_item, items_per_rater=8, rng=rng)
            lo, hi = bs.cluster_bootstrap(d, n_boot=300, seed=int(rng.integers(1 << 30))).ci("theta")
            widths.append((hi - lo) / 2)
        achieved = np.mean(widths, axis=0)
        ratio = achieved.mean() / pt.half_width.mean()
        assert abs(ratio - 1) <= 0.15, (pt.raters_per_item, ratio)


def test_power_rises_with_raters_and_the_pilot_answer():
    theta = planner.worths_from_gaps([0.4, 0.5, 0.5])
    p = planner.plan(theta, n_items=30, items_per_rater=10, raters_per_item=(1, 4, 16), n_sims=40, pair=(0, 1), seed=2)
    powers = [pt.power for pt in p.points]
    assert powers[0] < powers[-1] and powers[-1] > 0.8
    assert p.first_meeting(target_power=0.8).raters_per_item in (4, 16)
    ans = planner.after_pilot(theta, n_items=30, items_per_rater=10, current_raters=3, target_half_width=0.35,
                              n_sims=30, seed=3)
    assert ans["reached"] and ans["more_raters"] >= 0
    assert np.nanmax(ans["point"].half_width) <= 0.35
    assert planner.after_pilot(theta, 5, 5, 0, target_half_width=0.001, n_sims=10, max_raters_per_item=2)["reached"] is False


def test_pairwise_plans_predict_the_bootstrap_width_of_fresh_pairwise_studies():
    """A pairwise plan (each task shows 2 of the systems) against the cluster-bootstrap intervals the results page
    gives fresh simulated pairwise studies (Davidson's fit: without ties, Bradley–Terry), within 15 %; a pair
    carries less than a ranking of every system, so it needs more raters for the same width."""
    from backend.results.aggregation import pairwise as pw
    from backend.results.aggregation.simulate import simulate_choices

    theta = planner.worths_from_gaps([0.4, 0.4, 0.4])
    p = planner.plan(theta, n_items=60, items_per_rater=10, raters_per_item=(4, 8), n_sims=150, seed=3, shown=2)
    ranking = planner.plan(theta, n_items=60, items_per_rater=10, raters_per_item=(4, 8), n_sims=80, seed=3)
    assert all(a.half_width.mean() > 1.3 * b.half_width.mean() for a, b in zip(p.points, ranking.points))
    rng = np.random.default_rng(11)
    for pt in p.points:
        widths = []
        for _ in range(10):
            c = simulate_choices(theta, 60, pt.raters_per_item, 10, 2, rng)
            d = pw.PairwiseData(left=c["shown"][:, 0], right=c["shown"][:, 1],
                                outcome=np.where(c["pick"] == 0, pw.LEFT, pw.RIGHT), raters=c["raters"],
                                items=c["items"], n_systems=len(theta))
            out = pw.summarise(d, n_boot=300, seed=int(rng.integers(1 << 30)))
            widths.append([(r["theta_ci"][1] - r["theta_ci"][0]) / 2 for r in out["systems"]])
        ratio = np.mean(widths) / pt.half_width.mean()
        assert abs(ratio - 1) <= 0.15, (pt.raters_per_item, ratio)
