"""Best of N as a choice model: Plackett–Luce's first stage (Luce's choice axiom), with "all good" / "all bad".

A task shows N candidates (2–4); the rater picks one, or answers "all good" or "all bad". A pick is the choice
of one system from the shown set A, with probability e^{θ_pick} / Σ_{s ∈ A} e^{θ_s}: the first stage of a
Plackett–Luce ranking, i.e. a top-1 partial ranking (the pick beats every other shown candidate, nothing is
said about the others' order). The log-likelihood is that of `choice_sets` (Σ chosen θ − Σ sets log Σ e^θ),
so the fit is `choice_sets.newton` on a design with one choice per pick — choix's I-LSR fixed point,
checked against `choix.ilsr_top1` in the tests, regularised as the ranking fit when the graph of "picked over"
is not strongly connected. Log-worths are centred; softmax(θ) is P(picked) from a set of every system.

"All good" and "all bad" carry no choice and stay out of the fit. They are reported per system as the share
of the tasks showing that system that were answered all good / all bad (MotionCritic's reading of them).

Merged candidates: a shown candidate can stand for several systems (identical output). A pick of it is split
evenly between its systems: each is chosen (weight 1/g) from the shown systems without the other members of
its group (identical motions never compete with each other); a task showing it shows all of its systems.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from . import choice_sets, resampling
from . import plackett_luce as pl

PICK, ALL_GOOD, ALL_BAD = 0, 1, 2
VERDICTS = {"pick": PICK, "all_good": ALL_GOOD, "all_bad": ALL_BAD}


@dataclass(frozen=True)
class BestOfNData:
    """m tasks. shown: per task, the systems of each shown candidate in display order ([[0], [2, 3], [1]]: the
    second candidate stands for systems 2 and 3); verdict (m,) PICK / ALL_GOOD / ALL_BAD; pick (m,) index of
    the picked candidate in `shown` (-1 unless PICK); raters, items (m,)."""

    shown: tuple
    verdict: np.ndarray
    pick: np.ndarray
    raters: np.ndarray
    items: np.ndarray
    n_systems: int

    def __post_init__(self):
        shown = tuple(tuple(tuple(int(s) for s in g) for g in task) for task in self.shown)
        m = len(shown)
        verdict = np.asarray(self.verdict, dtype=np.int64).reshape(-1)
        pick = np.asarray(self.pick, dtype=np.int64).reshape(-1)
        for name, v in (("verdict", verdict), ("pick", pick), ("raters", self.raters), ("items", self.items)):
            if len(np.asarray(v).reshape(-1)) != m:
                raise ValueError(f"{name} needs one entry per task ({m})")
        for t, task in enumerate(shown):
            flat = [s for g in task for s in g]
            if len(task) < 2:
                raise ValueError(f"task {t} shows {len(task)} candidate(s); best of N needs at least 2")
            if any(not g for g in task) or len(set(flat)) != len(flat):
                raise ValueError(f"task {t}: every shown candidate needs its own, distinct systems")
            if min(flat) < 0 or max(flat) >= self.n_systems:
                raise ValueError(f"task {t}: system indices must be 0..{self.n_systems - 1}")
            if verdict[t] not in (PICK, ALL_GOOD, ALL_BAD):
                raise ValueError(f"task {t}: verdict must be PICK, ALL_GOOD or ALL_BAD")
            if (verdict[t] == PICK) != (0 <= pick[t] < len(task)):
                raise ValueError(f"task {t}: a pick names one shown candidate, and only a PICK verdict has one")
        object.__setattr__(self, "shown", shown)
        object.__setattr__(self, "verdict", verdict)
        object.__setattr__(self, "pick", pick)
        object.__setattr__(self, "raters", np.asarray(self.raters, dtype=np.int64).reshape(-1))
        object.__setattr__(self, "items", np.asarray(self.items, dtype=np.int64).reshape(-1))

    @property
    def m(self) -> int:
        return len(self.shown)

    @property
    def incidence(self) -> np.ndarray:
        """(m, n) 1 where the task showed the system."""
        out = np.zeros((self.m, self.n_systems))
        for t, task in enumerate(self.shown):
            out[t, [s for g in task for s in g]] = 1.0
        return out

    @property
    def picked(self) -> np.ndarray:
        """(m, n) 1 where the system was (one of those) picked."""
        out = np.zeros((self.m, self.n_systems))
        for t in np.flatnonzero(self.verdict == PICK):
            out[t, list(self.shown[t][self.pick[t]])] = 1.0
        return out

    def choices(self) -> tuple[np.ndarray, np.ndarray, list, np.ndarray]:
        """The fit's choice rows: (task (R,), chosen system (R,), offered systems (list of R tuples), weight (R,))."""
        task, chosen, offered, weight = [], [], [], []
        for t in np.flatnonzero(self.verdict == PICK):
            group = self.shown[t][self.pick[t]]
            others = [s for g_i, g in enumerate(self.shown[t]) if g_i != self.pick[t] for s in g]
            for s in group:
                task.append(t)
                chosen.append(s)
                offered.append(tuple(sorted([s] + others)))
                weight.append(1.0 / len(group))
        return np.asarray(task, dtype=np.int64), np.asarray(chosen, dtype=np.int64), offered, np.asarray(weight)


def design(data: BestOfNData):
    """(ChoiceDesign over the fitted systems, fitted systems, row task (R,), row weight (R,), wins (n, n))."""
    task, chosen, offered, weight = data.choices()
    n = data.n_systems
    wins = np.zeros((n, n))
    for c, off, w in zip(chosen, offered, weight):
        for s in off:
            if s != c:
                wins[c, s] += w
    systems = np.flatnonzero(np.isin(np.arange(n), [s for off in offered for s in off]))
    lookup = -np.ones(n, dtype=np.int64)
    lookup[systems] = np.arange(len(systems))
    k, R = len(systems), len(task)
    keys = sorted(set(offered))
    set_index = {key: i for i, key in enumerate(keys)}
    member = np.zeros((len(keys), k))
    for i, key in enumerate(keys):
        member[i, lookup[list(key)]] = 1.0
    rows = np.arange(R)
    chosen_m = sparse.csr_matrix((np.ones(R), (rows, lookup[chosen] if R else rows)), shape=(R, k))
    sets_m = sparse.csr_matrix((np.ones(R), (rows, [set_index[o] for o in offered])), shape=(R, len(keys)))
    iu, ju = np.triu_indices(k, 1)
    d = choice_sets.ChoiceDesign(k=k, chosen=chosen_m, sets=sets_m, member=member,
                                 upper=member[:, iu] * member[:, ju])
    return d, systems, task, weight, wins


@dataclass
class ChoiceFit:
    systems: np.ndarray
    theta: np.ndarray
    alpha: float
    connected: bool

    @property
    def share(self) -> np.ndarray:
        e = np.exp(self.theta - self.theta.max())
        return e / e.sum()


def fit(data: BestOfNData, sparse_alpha: float = pl.DEFAULT_SPARSE_ALPHA) -> ChoiceFit | None:
    """PL top-1 fit; None when fewer than two systems were ever offered in a pick."""
    d, systems, _task, weight, wins = design(data)
    if len(systems) < 2:
        return None
    connected = bool(pl.strongly_connected(wins[np.ix_(systems, systems)]))
    alpha = 0.0 if connected else sparse_alpha
    theta, ok = choice_sets.newton(d, weight[None], alpha=alpha)
    if not ok[0] and alpha == 0.0:  # a near-degenerate pilot: the small penalty, as for a graph not connected
        alpha, connected = sparse_alpha, False
        theta, ok = choice_sets.newton(d, weight[None], alpha=alpha)
    if not ok[0]:
        raise RuntimeError("the best-of-N choice fit did not converge")
    return ChoiceFit(systems=systems, theta=theta[0] - theta[0].mean(), alpha=alpha, connected=connected)


def point_and_statistic(data: BestOfNData, f: ChoiceFit | None):
    n = data.n_systems
    inc, picked = data.incidence, data.picked
    good = (data.verdict == ALL_GOOD).astype(float)
    bad = (data.verdict == ALL_BAD).astype(float)
    d, systems, task, weight, _ = design(data)
    wins_rows = np.zeros((len(task), len(systems), len(systems)))
    lookup = {int(s): i for i, s in enumerate(systems)}
    _, chosen, offered, _ = data.choices()
    for r, (c, off) in enumerate(zip(chosen, offered)):
        for s in off:
            if s != c:
                wins_rows[r, lookup[int(c)], lookup[int(s)]] = weight[r]
    wins_rows = wins_rows.reshape(len(task), len(systems) ** 2)   # each choice row's weighted "picked over" pairs

    def stat(w: np.ndarray) -> dict:
        B = w.shape[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            shown = w @ inc
            out = {"all_good_share": (w * good) @ inc / shown, "all_bad_share": (w * bad) @ inc / shown,
                   "pick_share": w @ picked / shown}
        theta = np.full((B, n), np.nan)
        share = np.full((B, n), np.nan)
        if f is not None and len(task):
            rw = w[:, task] * weight[None]
            k = len(systems)
            wins = (w[:, task] @ wins_rows).reshape(B, k, k)
            alpha = np.where(pl.strongly_connected(wins), f.alpha, max(f.alpha, pl.DEFAULT_SPARSE_ALPHA))
            th, ok = choice_sets.newton(d, rw, initial=f.theta, alpha=alpha)
            offered_w = (w @ inc)[:, systems]
            th = np.where((offered_w <= 0) | ~ok[:, None], np.nan, th)
            with np.errstate(invalid="ignore"):
                e = np.exp(th - np.max(np.where(np.isfinite(th), th, -np.inf), axis=1, keepdims=True))
                sh = e / np.nansum(e, axis=1, keepdims=True)
            theta[:, systems], share[:, systems] = th, sh
        out.update(theta=theta, share=share)
        return out

    point = {k: v[0] for k, v in stat(np.ones((1, data.m))).items()}
    return point, stat


def position_bias(data: BestOfNData) -> dict | None:
    """Share of the picks made at each display position, over the tasks that showed the most common number of
    candidates, with a χ² test against equal shares (None without picks)."""
    from scipy import stats

    sizes = [len(t) for t, v in zip(data.shown, data.verdict) if v == PICK]
    if not sizes:
        return None
    size = max(set(sizes), key=sizes.count)
    counts = np.zeros(size)
    for t, v, p in zip(data.shown, data.verdict, data.pick):
        if v == PICK and len(t) == size:
            counts[p] += 1
    n = counts.sum()
    chi2, pval = stats.chisquare(counts) if n and size > 1 else (float("nan"), float("nan"))
    return {"n_picks": int(n), "n_shown": size, "first_share": counts / n, "chi2": float(chi2),
            "p_value": float(pval)}


def rater_agreement(data: BestOfNData, f: ChoiceFit | None) -> dict:
    """As pairwise.rater_agreement: each pick is scored over the pairs it implies (the pick over each other
    shown system), +1 where the pick has the higher worth fitted without the rater, −1 where lower; the
    weighted mean is the rater's Kendall τ with the others' consensus. {"tau": (n_raters,), "n": (n_raters,)}.
    The refits use the small prior (α = 0.01) so that leaving a rater out never leaves a worth infinite."""
    R = int(data.raters.max() + 1) if data.m else 0
    tau, n_pairs = np.full(R, np.nan), np.zeros(R)
    if f is None or R == 0:
        return {"tau": tau, "n": n_pairs}
    d, systems, task, weight, _ = design(data)
    keep = (data.raters[None, task] != np.arange(R)[:, None]).astype(float) * weight[None]   # (R, rows)
    _, chosen, offered, _ = data.choices()
    th, ok = choice_sets.newton(d, keep, initial=f.theta, alpha=np.full(R, max(f.alpha, pl.DEFAULT_SPARSE_ALPHA)))
    theta = np.full((R, data.n_systems), np.nan)
    theta[:, systems] = np.where(ok[:, None], th, np.nan)
    num = np.zeros(R)
    for t, c, off, w in zip(task, chosen, offered, weight):
        r = data.raters[t]
        for s in off:
            if s != c and np.isfinite(theta[r, c] - theta[r, s]):
                num[r] += w * np.sign(theta[r, c] - theta[r, s])
                n_pairs[r] += w
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"tau": np.where(n_pairs > 0, num / n_pairs, np.nan), "n": n_pairs}


def summarise(data: BestOfNData, labels=None, n_boot: int = 1000, scheme: str = "raters+items", seed: int = 0,
              level: float = 0.95) -> dict:
    n = data.n_systems
    labels = list(labels) if labels is not None else [f"system {j + 1}" for j in range(n)]
    f = fit(data) if data.m else None
    point, stat = point_and_statistic(data, f)
    reps = resampling.replicates(resampling.units(data.raters, data.items), stat, point, n_boot=n_boot,
                                 scheme=scheme, seed=seed) if data.m else {}
    ci = {k: resampling.interval(reps.get(k), level) for k in point}
    inc, picked = data.incidence, data.picked
    rows = []
    for j in range(n):
        rows.append({"system": j, "label": labels[j], "n_shown": float(inc[:, j].sum()),
                     "n_picked": float(picked[:, j].sum()),
                     **{k: point[k][j] for k in point}, **{k + "_ci": _ci(ci[k], j) for k in point}})
    verdicts = {name: int((data.verdict == v).sum()) for name, v in VERDICTS.items()}
    return {"protocol": "best_of_n", "model": "plackett_luce_top1", "labels": labels, "n_tasks": data.m,
            "verdicts": verdicts, "fitted": f is not None, "systems": rows,
            "fitted_systems": [] if f is None else f.systems.tolist(),
            "alpha": None if f is None else f.alpha, "connected": None if f is None else f.connected,
            "shown_sizes": sorted({len(t) for t in data.shown}), "position": position_bias(data),
            "raters": [{"rater": r, "tau": t, "n": float(n)} for r, (t, n) in
                       enumerate(zip(*rater_agreement(data, f).values()))],
            "bootstrap": {"n_boot": n_boot if data.m else 0, "scheme": scheme, "level": level, "seed": seed}}


def _ci(ci, j):
    lo, hi = ci
    return [None, None] if lo is None else [lo[j], hi[j]]
