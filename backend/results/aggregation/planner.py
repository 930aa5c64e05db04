"""Study planner: how many raters a study needs, by simulation.

Given assumed log-worths θ (or a pilot's fitted ones), the items, the candidates shown per item and the items
each rater ranks, `plan` simulates whole studies (`simulate.simulate_study`: a crossed design of raters and
items, PL rankings with optional item-level variation of the worths) for a grid of raters per item, fits PL to
each (`plackett_luce.fit`) and takes the spread of the fitted log-worths over the simulated studies as the
sampling error: the predicted 95 % interval half-width of each system's worth is 1.96 × that standard
deviation, and the power to separate two named systems is the share of simulated studies whose difference
θ_a − θ_b lies more than 1.96 standard deviations from 0 on the right side. Tests check the predicted width
against the cluster-bootstrap intervals of fresh simulated studies of the recommended size (within 15 %).

The choice protocols (`shown` set): each simulated task shows `shown` systems and the rater picks one (PL top-1,
`simulate.simulate_choices`), fitted as the results page fits best of N (`best_of_n.fit`). A pair is best of 2:
Davidson's model without ties is Bradley–Terry, the same likelihood. "About the same", "all good" and "all bad"
answers carry no preference and are not simulated, so the prediction holds for the decided answers: plan for
that many, and divide by the pilot's share of decided answers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import best_of_n as bn
from . import plackett_luce as pl
from .simulate import simulate_choices, simulate_study

Z = 1.959963984540054


@dataclass
class PlanPoint:
    raters_per_item: int
    n_raters: int
    n_rankings: int
    half_width: np.ndarray      # (n,) predicted 95 % half-width of each system's centred log-worth
    power: float | None         # for the named pair


@dataclass
class Plan:
    theta: np.ndarray
    n_items: int
    items_per_rater: int
    item_sd: float
    n_sims: int
    points: list = field(default_factory=list)
    pair: tuple | None = None

    def first_meeting(self, target_half_width: float | None = None, target_power: float | None = None):
        """The smallest design on the grid meeting the target (every system's half-width ≤ target, or power ≥
        target); None when none does."""
        for pt in self.points:
            if target_half_width is not None and np.nanmax(pt.half_width) <= target_half_width:
                return pt
            if target_power is not None and pt.power is not None and pt.power >= target_power:
                return pt
        return None


def n_raters_for(n_items: int, raters_per_item: int, items_per_rater: int) -> int:
    return max(math.ceil(n_items * raters_per_item / items_per_rater), raters_per_item)


def _simulated_fit(theta, n_items: int, r: int, items_per_rater: int, rng, item_sd: float, shown: int | None):
    """The fitted centred log-worths of one simulated study, or None when it left a system unfitted."""
    if shown is None:
        d = simulate_study(theta, n_items=n_items, raters_per_item=r, items_per_rater=items_per_rater, rng=rng,
                           item_sd=item_sd, shown_random=False)
        f = pl.fit(d)
    else:
        c = simulate_choices(theta, n_items, r, items_per_rater, shown, rng, item_sd=item_sd)
        m = len(c["items"])
        f = bn.fit(bn.BestOfNData(shown=tuple(tuple((int(s),) for s in row) for row in c["shown"]),
                                  verdict=np.full(m, bn.PICK), pick=c["pick"], raters=c["raters"], items=c["items"],
                                  n_systems=len(theta)))
    return f.theta if f is not None and len(f.systems) == len(theta) else None


def plan(theta, n_items: int, items_per_rater: int, raters_per_item=(1, 2, 3, 4, 6, 8, 12, 16), n_sims: int = 40,
         item_sd: float = 0.0, pair: tuple | None = None, seed: int = 0, shown: int | None = None) -> Plan:
    """`shown`: None for rankings of every system; k for choice tasks showing k systems (pairwise: 2)."""
    theta = np.asarray(theta, dtype=float)
    theta = theta - theta.mean()
    items_per_rater = max(1, min(items_per_rater, n_items))
    out = Plan(theta=theta, n_items=n_items, items_per_rater=items_per_rater, item_sd=item_sd, n_sims=n_sims,
               pair=pair)
    rng = np.random.default_rng(seed)
    for r in raters_per_item:
        fits = [f for f in (_simulated_fit(theta, n_items, r, items_per_rater, rng, item_sd, shown)
                            for _ in range(n_sims)) if f is not None]
        fits = np.asarray(fits)
        sd = fits.std(axis=0, ddof=1) if len(fits) > 2 else np.full(len(theta), np.nan)
        power = None
        if pair is not None and len(fits) > 2:
            a, b = pair
            diff = fits[:, a] - fits[:, b]
            sign = np.sign(theta[a] - theta[b]) or 1.0
            power = float(np.mean(sign * diff > Z * diff.std(ddof=1)))
        out.points.append(PlanPoint(raters_per_item=r, n_raters=n_raters_for(n_items, r, items_per_rater),
                                    n_rankings=n_items * r, half_width=Z * sd, power=power))
    return out


def worths_from_gaps(gaps) -> np.ndarray:
    """Assumed log-worth gaps between consecutive systems (best first) -> centred log-worths."""
    theta = -np.concatenate([[0.0], np.cumsum(np.asarray(gaps, dtype=float))])
    return theta - theta.mean()


def after_pilot(theta, n_items: int, items_per_rater: int, current_raters: int, target_half_width: float,
                n_sims: int = 40, item_sd: float = 0.0, seed: int = 0, max_raters_per_item: int = 32) -> dict:
    """From a pilot's fitted worths: how many more raters reach ±target on every system's log-worth."""
    grid = sorted({1, 2, 3, 4, 6, 8, 12, 16, 24, 32} | set(range(1, 5)))
    grid = [g for g in grid if g <= max_raters_per_item]
    p = plan(theta, n_items, items_per_rater, raters_per_item=grid, n_sims=n_sims, item_sd=item_sd, seed=seed)
    pt = p.first_meeting(target_half_width=target_half_width)
    if pt is None:
        return {"reached": False, "plan": p, "more_raters": None, "point": None}
    return {"reached": True, "plan": p, "point": pt, "more_raters": max(0, pt.n_raters - current_raters)}
