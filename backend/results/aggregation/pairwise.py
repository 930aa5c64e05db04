"""Pairwise comparisons with ties: the Bradley–Terry model extended by Davidson (1970).

For systems i and j with worths π = e^θ and tie parameter ν ≥ 0,

    P(i ≻ j) = π_i / D,  P(j ≻ i) = π_j / D,  P(tie) = ν √(π_i π_j) / D,  D = π_i + π_j + ν √(π_i π_j).

With ν = 0 (no tie in the data) it is Bradley & Terry (1952), and the fit equals choix's pairwise MLE
(`choix.ilsr_pairwise`, `choix.opt_pairwise` with the same α; tests check both). Summed over weighted
comparisons the log-likelihood is

    ℓ(θ, λ) = Σ_i s_i θ_i + T λ − Σ_{i<j} N_ij log D_ij,   λ = log ν,

s_i = wins of i + ½ its ties, T the number of ties, N_ij every decided-or-tied comparison of i and j. We
maximise ℓ − α Σθ² (α = 0 unless the comparison graph is not strongly connected, when no finite MLE exists;
the penalty is choix's) by damped Newton steps over (θ, λ), batched over bootstrap resamples. Identification:
log-worths are centred (Σθ = 0). The worth share softmax(θ) is what the page plots.

"Both bad" answers (the rater rejected both candidates) carry no preference between them. Rule (default
`both_bad="exclude"`): they are left out of the worth fit and reported separately, as the share of each
pair's and each system's comparisons answered "both bad"; `both_bad="tie"` counts them as ties instead.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import plackett_luce as pl
from . import resampling

LEFT, RIGHT, TIE, BOTH_BAD = 0, 1, 2, 3
OUTCOMES = {"left": LEFT, "right": RIGHT, "tie": TIE, "both_bad": BOTH_BAD}
BOTH_BAD_RULES = ("exclude", "tie")


@dataclass(frozen=True)
class PairwiseData:
    """m comparisons of two systems each.

    left, right (m,) system indices (left = shown first); outcome (m,) LEFT / RIGHT (that one preferred), TIE
    ("about the same") or BOTH_BAD; weight (m,) (1, or a share of a task that stood for several system pairs);
    raters, items (m,) the resampling clusters.
    """

    left: np.ndarray
    right: np.ndarray
    outcome: np.ndarray
    raters: np.ndarray
    items: np.ndarray
    n_systems: int
    weight: np.ndarray | None = None

    def __post_init__(self):
        arrays = {k: np.asarray(getattr(self, k), dtype=np.int64).reshape(-1)
                  for k in ("left", "right", "outcome", "raters", "items")}
        m = len(arrays["left"])
        for k, v in arrays.items():
            if len(v) != m:
                raise ValueError(f"{k} needs one entry per comparison ({m}); got {len(v)}")
            object.__setattr__(self, k, v)
        if self.n_systems < 1:
            raise ValueError("n_systems must be at least 1")
        for k in ("left", "right"):
            v = arrays[k]
            if m and (v.min() < 0 or v.max() >= self.n_systems):
                raise ValueError(f"{k} entries must be system indices 0..{self.n_systems - 1}")
        if m and np.any(arrays["left"] == arrays["right"]):
            raise ValueError("a comparison needs two different systems")
        if m and (arrays["outcome"].min() < 0 or arrays["outcome"].max() > BOTH_BAD):
            raise ValueError("outcome must be LEFT (0), RIGHT (1), TIE (2) or BOTH_BAD (3)")
        w = np.ones(m) if self.weight is None else np.asarray(self.weight, dtype=float).reshape(-1)
        if len(w) != m or (m and (not np.isfinite(w).all() or w.min() < 0)):
            raise ValueError("weight needs one finite, non-negative entry per comparison")
        object.__setattr__(self, "weight", w)

    @property
    def m(self) -> int:
        return len(self.left)

    @classmethod
    def from_records(cls, records, n_systems: int) -> PairwiseData:
        """records: (left, right, outcome name, rater, item[, weight]) tuples."""
        rows = [tuple(r) + (1.0,) * (6 - len(r)) for r in records]
        for r in rows:
            if r[2] not in OUTCOMES:
                raise ValueError(f"unknown outcome {r[2]!r}; use one of {sorted(OUTCOMES)}")
        col = list(zip(*rows)) if rows else [[]] * 6
        return cls(left=col[0], right=col[1], outcome=[OUTCOMES[o] for o in col[2]], raters=col[3], items=col[4],
                   n_systems=n_systems, weight=col[5])


def counts(data: PairwiseData, weights: np.ndarray | None = None) -> dict:
    """Weighted outcome matrices for weights (B, m) of the rows (default: the rows' own weights, B = 1):
    wins (B, n, n) [i, j] = i preferred over j; ties, both_bad (B, n, n) symmetric; n (B, n, n) all four."""
    n = data.n_systems
    w = data.weight[None] if weights is None else np.atleast_2d(weights) * data.weight[None]
    B = w.shape[0]
    out = {}
    for name, sel, sym in (("wins_l", LEFT, False), ("wins_r", RIGHT, False), ("ties", TIE, True),
                           ("both_bad", BOTH_BAD, True)):
        mask = data.outcome == sel
        a, b = (data.right, data.left) if name == "wins_r" else (data.left, data.right)
        flat = np.zeros((B, n * n))
        idx = a[mask] * n + b[mask]
        for k in range(B):  # bincount per resample: B is a chunk, m the comparisons
            flat[k] = np.bincount(idx, weights=w[k, mask], minlength=n * n)
        mat = flat.reshape(B, n, n)
        out[name] = mat + np.swapaxes(mat, 1, 2) if sym else mat
    wins = out.pop("wins_l") + out.pop("wins_r")
    return {"wins": wins, "ties": out["ties"], "both_bad": out["both_bad"],
            "n": wins + np.swapaxes(wins, 1, 2) + out["ties"] + out["both_bad"]}


def _objective(theta, lam, s, T, N, iu, ju, alpha, use_ties):
    e_i, e_j = theta[:, iu], theta[:, ju]
    tie = np.where(use_ties[:, None], lam[:, None] + (e_i + e_j) / 2, -np.inf)
    logD = np.logaddexp(np.logaddexp(e_i, e_j), tie)
    ll = (s * theta).sum(axis=1) + np.where(use_ties, T * lam, 0.0) - (N * logD).sum(axis=1)
    return ll - alpha * (theta ** 2).sum(axis=1)


def fit_counts(wins: np.ndarray, ties: np.ndarray, alpha: np.ndarray | float = 0.0, initial=None,
               max_iter: int = 100, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Davidson fit of B count sets at once: wins (B, k, k), ties (B, k, k) symmetric.

    Returns (theta (B, k) centred, nu (B,) — 0 where a set has no tie, converged (B,) bool)."""
    wins = np.asarray(wins, dtype=float)
    wins = wins[None] if wins.ndim == 2 else wins
    ties = np.asarray(ties, float).reshape(wins.shape)
    B, k, _ = wins.shape
    iu, ju = np.triu_indices(k, 1)
    N = (wins + np.swapaxes(wins, 1, 2) + ties)[:, iu, ju]            # (B, P)
    s = wins.sum(axis=2) + ties.sum(axis=2) / 2                       # (B, k)
    T = ties[:, iu, ju].sum(axis=1)                                   # (B,)
    use_ties = T > 0
    alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (B,)).copy()
    theta = np.zeros((B, k)) if initial is None else np.broadcast_to(np.asarray(initial, float), (B, k)).copy()
    theta -= theta.mean(axis=1, keepdims=True)
    decided = N.sum(axis=1) - T
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(use_ties, np.log(np.maximum(T, 1e-300) / np.maximum(decided, 1e-300)), 0.0)
    Ii = np.eye(k)[iu]
    Ij = np.eye(k)[ju]
    converged = np.zeros(B, dtype=bool)
    active = np.flatnonzero(N.sum(axis=1) > 0)
    ones = np.ones((k, k)) / k
    for _ in range(max_iter):
        if len(active) == 0:
            break
        th, lm, ss, TT, NN, al, ut = theta[active], lam[active], s[active], T[active], N[active], alpha[active], use_ties[active]
        a, b = th[:, iu], th[:, ju]
        m = np.maximum(a, b)
        ea, eb = np.exp(a - m), np.exp(b - m)
        et = np.where(ut[:, None], np.exp(lm[:, None] + (a + b) / 2 - m), 0.0)
        D = ea + eb + et
        p, q, r = ea / D, eb / D, et / D
        mi, mj = p + r / 2, q + r / 2
        g_th = ss - (NN * mi) @ Ii - (NN * mj) @ Ij - 2 * al[:, None] * th
        g_lm = np.where(ut, TT - (NN * r).sum(axis=1), 0.0)
        c_ii, c_jj = p + r / 4 - mi ** 2, q + r / 4 - mj ** 2
        c_ij = r / 4 - mi * mj
        c_il, c_jl, c_ll = r / 2 - mi * r, r / 2 - mj * r, r - r ** 2
        H = np.zeros((len(active), k + 1, k + 1))
        H[:, :k, :k] = -(np.einsum("bp,pk,pl->bkl", NN * c_ii, Ii, Ii) + np.einsum("bp,pk,pl->bkl", NN * c_jj, Ij, Ij)
                         + np.einsum("bp,pk,pl->bkl", NN * c_ij, Ii, Ij) + np.einsum("bp,pk,pl->bkl", NN * c_ij, Ij, Ii))
        H[:, :k, :k] -= 2 * al[:, None, None] * np.eye(k)[None] + ones[None]   # the ones: Σθ = 0 identifies θ
        h_l = -((NN * c_il) @ Ii + (NN * c_jl) @ Ij)
        H[:, :k, k] = np.where(ut[:, None], h_l, 0.0)
        H[:, k, :k] = H[:, :k, k]
        H[:, k, k] = np.where(ut, -(NN * c_ll).sum(axis=1), -1.0)
        H -= 1e-12 * np.eye(k + 1)[None]
        g = np.concatenate([g_th, g_lm[:, None]], axis=1)
        try:
            step = np.linalg.solve(H, -g[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.einsum("bij,bj->bi", np.linalg.pinv(H), -g)
        step[:, :k] -= step[:, :k].mean(axis=1, keepdims=True)
        f0 = _objective(th, lm, ss, TT, NN, iu, ju, al, ut)
        t = np.ones(len(active))
        for _ls in range(40):  # halve the step until the objective does not decrease
            new_th, new_lm = th + t[:, None] * step[:, :k], lm + t * step[:, k]
            f1 = _objective(new_th, new_lm, ss, TT, NN, iu, ju, al, ut)
            bad = ~(f1 >= f0 - 1e-12 * np.abs(f0))
            if not bad.any():
                break
            t[bad] *= 0.5
        new_th -= new_th.mean(axis=1, keepdims=True)
        done = (np.abs(new_th - th).sum(axis=1) + np.abs(new_lm - lm)) <= tol * (k + 1)
        theta[active], lam[active] = new_th, new_lm
        converged[active[done]] = True
        active = active[~done]
    nu = np.where(use_ties, np.exp(lam), 0.0)
    return theta, nu, converged


@dataclass
class DavidsonFit:
    systems: np.ndarray   # the systems compared at least once (indices into the study's systems)
    theta: np.ndarray     # centred log-worth per fitted system
    nu: float             # tie parameter (0: no tie in the data)
    alpha: float          # penalty used (0 = plain MLE)
    connected: bool       # the graph of "i beat or tied j" was strongly connected

    @property
    def share(self) -> np.ndarray:
        e = np.exp(self.theta - self.theta.max())
        return e / e.sum()


def _fit_matrices(c: dict, both_bad: str):
    if both_bad not in BOTH_BAD_RULES:
        raise ValueError(f"both_bad must be one of {BOTH_BAD_RULES}, not {both_bad!r}")
    ties = c["ties"] + (c["both_bad"] if both_bad == "tie" else 0.0)
    return c["wins"], ties


def fit(data: PairwiseData, both_bad: str = "exclude", alpha: float | None = None,
        sparse_alpha: float = pl.DEFAULT_SPARSE_ALPHA) -> DavidsonFit | None:
    """Davidson fit over the systems in at least one comparison that enters the fit; None when fewer than two
    systems are, or no comparison was decided either way. alpha=None: the plain MLE when the graph of
    "beat or tied" is strongly connected, else `sparse_alpha`."""
    wins, ties = _fit_matrices(counts(data), both_bad)
    wins, ties = wins[0], ties[0]
    n_pair = wins + wins.T + ties
    systems = np.flatnonzero(n_pair.sum(axis=1) > 0)
    if len(systems) < 2 or wins.sum() <= 0:
        return None
    sub = np.ix_(systems, systems)
    connected = bool(pl.strongly_connected(wins[sub] + ties[sub] / 2))
    if alpha is None:
        alpha = 0.0 if connected else sparse_alpha
    theta, nu, ok = fit_counts(wins[sub][None], ties[sub][None], alpha=alpha)
    if not ok[0] and alpha == 0.0:
        # Ties count half a win for connectivity, but a connected graph does not always have a finite Davidson
        # MLE (one win and one tie between the same two systems: the likelihood grows along d → ∞, ν → ∞). Then,
        # as for a graph that is not connected, the small penalty gives the finite estimate.
        alpha, connected = sparse_alpha, False
        theta, nu, ok = fit_counts(wins[sub][None], ties[sub][None], alpha=alpha)
    if not ok[0]:
        raise RuntimeError("the Davidson fit did not converge")
    return DavidsonFit(systems=systems, theta=theta[0], nu=float(nu[0]), alpha=float(alpha), connected=connected)


def _shares(c: dict) -> dict:
    """Per-pair and per-system shares of each outcome among all comparisons (NaN where none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        n = c["n"]
        per_sys = n.sum(axis=2)
        return {"win_share": c["wins"] / n, "tie_share": c["ties"] / n, "both_bad_share": c["both_bad"] / n,
                "system_both_bad": c["both_bad"].sum(axis=2) / per_sys, "system_tie": c["ties"].sum(axis=2) / per_sys,
                "system_win": c["wins"].sum(axis=2) / per_sys}


def point_and_statistic(data: PairwiseData, f: DavidsonFit | None, both_bad: str = "exclude"):
    """(point estimates, statistic for resampling.replicates): log-worths, worth shares, ν and the shares."""
    n = data.n_systems

    def stat(w: np.ndarray) -> dict:
        c = counts(data, w)
        out = _shares(c)
        B = w.shape[0]
        theta = np.full((B, n), np.nan)
        share = np.full((B, n), np.nan)
        nu = np.full(B, np.nan)
        if f is not None:
            wins, ties = _fit_matrices(c, both_bad)
            sub = np.ix_(np.arange(B), f.systems, f.systems)
            ws, ts = wins[sub], ties[sub]
            alpha = np.where(pl.strongly_connected(ws + ts / 2), f.alpha, max(f.alpha, pl.DEFAULT_SPARSE_ALPHA))
            th, nu_b, ok = fit_counts(ws, ts, alpha=alpha, initial=f.theta)
            absent = (ws + np.swapaxes(ws, 1, 2) + ts).sum(axis=2) <= 0
            th = np.where(absent | ~ok[:, None], np.nan, th)
            with np.errstate(invalid="ignore"):
                e = np.exp(th - np.max(np.where(np.isfinite(th), th, -np.inf), axis=1, keepdims=True))
                sh = e / np.nansum(e, axis=1, keepdims=True)
            theta[:, f.systems], share[:, f.systems] = th, sh
            nu = np.where(ok, nu_b, np.nan)
        out.update(theta=theta, share=share, nu=nu)
        return out

    point = {k: v[0] for k, v in stat(np.ones((1, data.m))).items()}
    return point, stat


def position_bias(data: PairwiseData) -> dict:
    """Share of the decided answers that preferred the candidate shown first (A), with a two-sided binomial
    test against ½; counterbalanced A/B positions make a bias cost precision, not validity."""
    from scipy import stats

    decided = (data.outcome == LEFT) | (data.outcome == RIGHT)
    # a task split over several system pairs (merged candidates) counts once: weights sum to 1 per task
    n = float(data.weight[decided].sum())
    left = float(data.weight[data.outcome == LEFT].sum())
    k, m = round(left), round(n)
    p = float(stats.binomtest(k, m, 0.5).pvalue) if m else float("nan")
    return {"n_decided": n, "first_share": left / n if n else float("nan"), "p_value": p}


def rater_agreement(data: PairwiseData, f: DavidsonFit | None, both_bad: str = "exclude") -> dict:
    """Each rater against the others: the worths are refitted without the rater, and each of the rater's
    decided answers scores +1 when it prefers the system with the higher leave-one-out worth, −1 when the
    lower. The weighted mean is the rater's Kendall τ with that consensus over the pairs they judged.
    Returns {"tau": (n_raters,), "n": (n_raters,)} (NaN where a rater decided nothing)."""
    R = int(data.raters.max() + 1) if data.m else 0
    tau, n_dec = np.full(R, np.nan), np.zeros(R)
    if f is None or R == 0:
        return {"tau": tau, "n": n_dec}
    w = (data.raters[None, :] != np.arange(R)[:, None]).astype(float)
    wins, ties = _fit_matrices(counts(data, w), both_bad)
    sub = np.ix_(np.arange(R), f.systems, f.systems)
    alpha = np.where(pl.strongly_connected(wins[sub] + ties[sub] / 2), f.alpha, max(f.alpha, pl.DEFAULT_SPARSE_ALPHA))
    th, _, ok = fit_counts(wins[sub], ties[sub], alpha=alpha, initial=f.theta)
    theta = np.full((R, data.n_systems), np.nan)
    theta[:, f.systems] = np.where(ok[:, None], th, np.nan)
    decided = np.flatnonzero((data.outcome == LEFT) | (data.outcome == RIGHT))
    r = data.raters[decided]
    pref = np.where(data.outcome[decided] == LEFT, data.left[decided], data.right[decided])
    other = np.where(data.outcome[decided] == LEFT, data.right[decided], data.left[decided])
    score = np.sign(theta[r, pref] - theta[r, other])
    ok_rows = np.isfinite(score)
    wt = data.weight[decided] * ok_rows
    n_dec = np.bincount(r, weights=wt, minlength=R)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.bincount(r, weights=np.where(ok_rows, score, 0.0) * wt, minlength=R) / n_dec
    return {"tau": np.where(n_dec > 0, tau, np.nan), "n": n_dec}


def summarise(data: PairwiseData, labels=None, n_boot: int = 1000, scheme: str = "raters+items", seed: int = 0,
              level: float = 0.95, both_bad: str = "exclude") -> dict:
    """Everything the page and the exports show for a pairwise study (plain Python, NaN as float nan)."""
    n = data.n_systems
    labels = list(labels) if labels is not None else [f"system {j + 1}" for j in range(n)]
    f = fit(data, both_bad=both_bad)
    point, stat = point_and_statistic(data, f, both_bad)
    u = resampling.units(data.raters, data.items)
    reps = resampling.replicates(u, stat, point, n_boot=n_boot, scheme=scheme, seed=seed) if f is not None else {}
    ci = {k: resampling.interval(reps.get(k), level) for k in ("theta", "share", "nu", "system_both_bad")}
    c = {k: v[0] for k, v in counts(data).items()}
    systems = []
    for j in range(n):
        systems.append({
            "system": j, "label": labels[j], "n_comparisons": float(c["n"][j].sum()),
            "wins": float(c["wins"][j].sum()), "losses": float(c["wins"][:, j].sum()),
            "ties": float(c["ties"][j].sum()), "both_bad": float(c["both_bad"][j].sum()),
            "theta": point["theta"][j], "theta_ci": _ci(ci["theta"], j),
            "share": point["share"][j], "share_ci": _ci(ci["share"], j),
            "both_bad_share": point["system_both_bad"][j], "both_bad_share_ci": _ci(ci["system_both_bad"], j),
            "tie_share": point["system_tie"][j]})
    return {"protocol": "pairwise", "model": "davidson", "labels": labels, "n_comparisons": data.m,
            "n_answers": float(data.weight.sum()),
            "both_bad_rule": both_bad, "fitted": f is not None, "systems": systems,
            "fitted_systems": [] if f is None else f.systems.tolist(),
            "nu": point["nu"], "nu_ci": [ci["nu"][0], ci["nu"][1]] if f is not None else [None, None],
            "alpha": None if f is None else f.alpha, "connected": None if f is None else f.connected,
            "matrix": {"wins": c["wins"], "ties": c["ties"], "both_bad": c["both_bad"], "n": c["n"],
                       "win_share": point["win_share"], "tie_share": point["tie_share"],
                       "both_bad_share": point["both_bad_share"]},
            "position": position_bias(data), "raters": _rater_rows(rater_agreement(data, f, both_bad)),
            "bootstrap": {"n_boot": n_boot if f is not None else 0, "scheme": scheme, "level": level, "seed": seed}}


def _rater_rows(ra: dict) -> list:
    return [{"rater": r, "tau": ra["tau"][r], "n": float(ra["n"][r])} for r in range(len(ra["tau"]))]


def _ci(ci, j):
    lo, hi = ci
    if lo is None:
        return [None, None]
    return [lo[j], hi[j]]
