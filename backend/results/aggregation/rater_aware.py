"""Rater-aware Plackett–Luce: each rater is informative with probability η_r and answers at random otherwise.

The model (Crowd-BT's idea, Chen et al. 2013, carried from pairs to lists): a ranking π by rater r is drawn

    with probability η_r   from PL(θ) over the systems it lists (the informative component), and
    with probability 1−η_r from the random component: uniform over the orderings of the candidates shown,
                           or, with `position_bias`, PL(γ) over their *display positions* (a rater who
                           clicks through tends to keep, say, the first-shown candidate first).

θ (centred log-worths of the systems), η (one per rater) and γ (centred log-worths of the display positions)
are fitted by EM: the E-step gives each ranking its posterior probability z of being informative, the M-step
refits θ by PL on the rankings weighted by z, γ by PL over display positions weighted by 1 − z (both one
damped Newton step over the distinct choice sets, `choice_sets.newton`, so each EM step raises the
likelihood), and η_r = (Σ z + a − 1) / (n_r + a + b − 2), the posterior mode under a Beta(a, b) prior,
kept within [0.001, 0.999]. The prior has strength a + b = 4 (four pseudo-rankings) and, by default (eb=True,
empirical Bayes), the raters' mean reliability μ as its mean (a = max(1, 4μ), b = max(1, 4(1 − μ)): neither
below 1, which would push every mode to η = 1 and keep a random rater there), re-estimated every step: with few rankings per
rater a fixed Beta(2, 2) drags the reliable raters' η towards ½, and the fit then makes up for the "random"
share of good rankings by stretching θ (on clean simulated data its error tripled); following the crowd's
mean removes that. Every rater starts at η = 0.8.

The random component is itself a mixture: uniform with probability 1 − β, display-position PL(γ) with β (one
β for the study), so raters who shuffle at random and raters who keep the display order are both "random".
When the display order is (almost) the same for every task, a position preference cannot be told from worth
and the positional part is left out (`position_confounded`).
Ties (merged candidates) use the tie-averaged PL likelihood of `plackett_luce`.

`bootstrap` runs the same EM on every cluster-bootstrap resample (raters and items, as in `bootstrap.py`),
vectorised over a block of resamples and warm-started from the full-data fit; a rater drawn twice counts twice
with the same η, a rater not drawn has no η in that resample (its interval is over the resamples that hold it).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.special import expit, gammaln

from . import choice_sets as cs
from . import plackett_luce as pl
from .bootstrap import percentile_ci, resample_weights
from .counts import patterns
from .data import RankingData, tie_groups

PRIOR = (2.0, 2.0)   # Beta prior strength a + b = 4; with eb=True its mean follows the raters
ETA_MIN = 1e-3       # η stays in [0.001, 0.999]
GAMMA_ALPHA = 0.01   # choix-style regularisation of the display-position worths (a position may never lose)


@dataclass
class Problem:
    """Everything about one data set the EM needs, computed once."""

    data: RankingData
    systems: np.ndarray           # fitted systems (indices into the study's systems)
    alpha: float                  # θ regularisation (as the unweighted fit)
    design: cs.ChoiceDesign       # over systems, per pattern
    inverse: np.ndarray           # (m,) pattern of each ranking
    pattern_sum: sparse.csr_matrix  # (U, m): ranking weights -> pattern weights
    log_uniform: np.ndarray       # (m,) log 1/c! for the c candidates the ranking orders
    has_pos: np.ndarray           # (m,) the display order is known for the ranking
    n_positions: int
    pos_design: cs.ChoiceDesign | None
    pos_inverse: np.ndarray | None
    pos_sum: sparse.csr_matrix | None
    rater_sum: sparse.csr_matrix  # (m, R) indicator
    informative: np.ndarray       # (m,) rankings that order at least two candidates
    position_association: float = float("nan")  # Cramér's V between system and display position
    position_confounded: bool = False


CONFOUNDED_V = 0.5   # above it, systems sit at fixed display positions too often to tell bias from worth


def position_association(data: RankingData, has_pos: np.ndarray) -> float:
    """Cramér's V of the (system × display position) table of the shown candidates (0: balanced orders)."""
    if data.shown is None or not has_pos.any():
        return float("nan")
    sh = data.shown[has_pos]
    r, c = np.nonzero(sh >= 0)
    table = np.zeros((data.n_systems, sh.shape[1]))
    np.add.at(table, (sh[r, c], c), 1.0)
    table = table[table.sum(axis=1) > 0][:, table.sum(axis=0) > 0]
    if min(table.shape) < 2:
        return float("nan")
    N = table.sum()
    exp = table.sum(axis=1, keepdims=True) * table.sum(axis=0, keepdims=True) / N
    chi2 = float(((table - exp) ** 2 / exp).sum())
    return float(np.sqrt(chi2 / (N * (min(table.shape) - 1))))


def _display_positions(data: RankingData):
    """(m, G) display position of each candidate the ranking orders, best first (-1 padded), and whether the
    ranking's display order is known. A merged candidate is one position (its first system is the one shown)."""
    m = data.m
    groups = [tie_groups(data.rankings[k], None if data.ties is None else data.ties[k]) for k in range(m)]
    width = max([len(g) for g in groups] + [1])
    out = np.full((m, width), -1, dtype=np.int64)
    ok = np.zeros(m, dtype=bool)
    n_cand = np.array([len(g) for g in groups], dtype=np.int64)
    if data.shown is None:
        return out, ok, n_cand, 0
    for k in range(m):
        where = {int(s): j for j, s in enumerate(data.shown[k]) if s >= 0}
        pos = [where.get(g[0], -1) for g in groups[k]]
        if pos and min(pos) >= 0 and len(set(pos)) == len(pos):
            out[k, : len(pos)] = pos
            ok[k] = True
    P = int(out.max() + 1) if ok.any() else 0
    return out, ok, n_cand, P


def problem(data: RankingData, sparse_alpha: float = pl.DEFAULT_SPARSE_ALPHA, fit: pl.PLFit | None = None) -> Problem | None:
    fit = fit if fit is not None else pl.fit(data, sparse_alpha=sparse_alpha)
    if fit is None:
        return None
    p = patterns(data)
    design = cs.choice_design(p, fit.systems)
    m = data.m
    pattern_sum = sparse.csr_matrix((np.ones(m), (p.inverse, np.arange(m))), shape=(p.U, m))
    pos_rows, has_pos, n_cand, P = _display_positions(data)
    log_uniform = -gammaln(n_cand + 1.0)
    pos_design = pos_inverse = pos_sum = None
    v = position_association(data, has_pos)
    confounded = bool(np.isfinite(v) and v > CONFOUNDED_V)
    if P >= 2 and has_pos.any() and not confounded:
        pdata = RankingData(rankings=np.where(has_pos[:, None], pos_rows, -1), raters=data.raters, items=data.items,
                            n_systems=P)
        pp = patterns(pdata)
        pos_design = cs.choice_design(pp, np.arange(P))
        pos_inverse = pp.inverse
        pos_sum = sparse.csr_matrix((np.ones(m), (pp.inverse, np.arange(m))), shape=(pp.U, m))
    R = max(data.n_raters, 1)
    rater_sum = sparse.csr_matrix((np.ones(m), (np.arange(m), data.raters)), shape=(m, R))
    return Problem(data=data, systems=fit.systems, alpha=fit.alpha, design=design, inverse=p.inverse,
                   pattern_sum=pattern_sum, log_uniform=log_uniform, has_pos=has_pos, n_positions=P,
                   pos_design=pos_design, pos_inverse=pos_inverse, pos_sum=pos_sum, rater_sum=rater_sum,
                   informative=n_cand >= 2, position_association=v, position_confounded=confounded)


def pattern_loglik(design: cs.ChoiceDesign, theta: np.ndarray) -> np.ndarray:
    """(B, U) PL log-likelihood of every pattern under each row of theta (B, k); tie-averaged with ties."""
    theta = np.atleast_2d(theta)
    mx = theta.max(axis=1, keepdims=True)
    logT = np.log(np.maximum(design.set_totals(np.exp(theta - mx)), 1e-300)) + mx
    return np.asarray(design.chosen @ theta.T).T - np.asarray(design.sets @ logT.T).T


@dataclass
class State:
    theta: np.ndarray                 # (B, k)
    eta: np.ndarray                   # (B, R) informative share of each rater
    gamma: np.ndarray | None          # (B, P)
    rho: np.ndarray | None = None     # (B, R) positional share of each rater (the rest, 1 − η − ρ, uniform)
    z: np.ndarray = field(default=None)        # (B, m) P(informative | ranking)
    zp: np.ndarray = field(default=None)       # (B, m) P(positional | ranking)
    loglik: np.ndarray = field(default=None)   # (B,)
    n_iter: int = 0
    converged: np.ndarray = field(default=None)


def _class_logliks(prob: Problem, theta, gamma):
    """(ll1, llp, llu): each ranking's log-likelihood as informative (PL(θ) over systems), positional (PL(γ)
    over display positions; −inf where unknown) and uniform."""
    ll1 = pattern_loglik(prob.design, theta)[:, prob.inverse]
    llu = np.broadcast_to(prob.log_uniform, ll1.shape)
    llp = None
    if gamma is not None and prob.pos_design is not None:
        llp = np.where(prob.has_pos[None], pattern_loglik(prob.pos_design, gamma)[:, prob.pos_inverse], -np.inf)
    return ll1, llp, llu


def _posteriors(prob, theta, gamma, eta, rho):
    """(z, zp, per-ranking log-likelihood) under the three-class mixture."""
    raters = prob.data.raters
    ll1, llp, llu = _class_logliks(prob, theta, gamma)
    if llp is None:
        l1 = np.log(eta)[:, raters] + ll1
        lu = np.log1p(-eta)[:, raters] + llu
        mx = np.maximum(l1, lu)
        e1, eu = np.exp(l1 - mx), np.exp(lu - mx)
        tot = e1 + eu
        return e1 / tot, None, mx + np.log(tot)
    u = np.maximum(1 - eta - rho, 1e-300)
    l1 = np.log(eta)[:, raters] + ll1
    lp = np.log(rho)[:, raters] + llp            # −inf where the display order is unknown
    lu = np.log(u)[:, raters] + llu
    mx = np.maximum(np.maximum(l1, lp), lu)
    e1, ep, eu = np.exp(l1 - mx), np.exp(lp - mx), np.exp(lu - mx)
    tot = e1 + ep + eu
    return e1 / tot, ep / tot, mx + np.log(tot)


def _step(prob, W, n_r, has, th, et, rh, ga, eb, strength):
    """One EM step for the rows given; returns the new (θ, η, ρ, γ) and the log-likelihood at the old ones."""
    use_pos = ga is not None
    n_cls = 3 if use_pos else 2
    z, zp, tot = _posteriors(prob, th, ga, et, rh)
    ll = (W * np.where(W > 0, tot, 0.0)).sum(axis=1)
    wz = W * z
    sums = [np.asarray(prob.rater_sum.T @ wz.T).T]
    shares = [et]
    if use_pos:
        sums.append(np.asarray(prob.rater_sum.T @ (W * zp).T).T)
        shares.append(rh)
    B = len(th)
    if eb:   # the prior's mean: the raters' mean shares; no Dirichlet parameter below 1
        mus = [np.nanmean(np.where(has, sh, np.nan), axis=1, keepdims=True) for sh in shares]
        alphas = [np.maximum(strength * mu_, 1.0) for mu_ in mus]
        alphas.append(np.maximum(strength * (1 - sum(mus)), 1.0))
    else:
        alphas = ([np.full((B, 1), strength / 2)] + ([np.ones((B, 1))] if use_pos else [])
                  + [np.full((B, 1), strength / 2)])
    den = n_r + sum(alphas) - n_cls
    new = [np.clip((S + al - 1) / den, ETA_MIN, 1 - ETA_MIN) for S, al in zip(sums, alphas)]
    if use_pos:   # keep η + ρ below 1
        over = new[0] + new[1] > 1 - ETA_MIN
        scale = np.where(over, (1 - ETA_MIN) / (new[0] + new[1]), 1.0)
        new = [new[0] * scale, new[1] * scale]
    new_et = np.where(has, new[0], et)
    new_th, _ = cs.newton(prob.design, (prob.pattern_sum @ wz.T).T, initial=th, alpha=prob.alpha, max_iter=1)
    new_rh = new_ga = None
    if use_pos:
        new_rh = np.where(has, new[1], rh)
        new_ga, _ = cs.newton(prob.pos_design, (prob.pos_sum @ (W * zp).T).T, initial=ga, alpha=GAMMA_ALPHA,
                              max_iter=1)
    return new_th, new_et, new_rh, new_ga, ll


def _pack(th, et, rh, ga):
    """Parameters as one unconstrained vector per row: θ, γ and the (multinomial) logits of η and ρ."""
    if rh is None:
        return np.concatenate([th, np.log(et) - np.log1p(-et)], axis=1)
    u = np.maximum(1 - et - rh, ETA_MIN * ETA_MIN)
    return np.concatenate([th, ga, np.log(et) - np.log(u), np.log(rh) - np.log(u)], axis=1)


def _unpack(x, k, R, P):
    th = x[:, :k] - x[:, :k].mean(axis=1, keepdims=True)
    if P is None:
        et = np.clip(expit(x[:, k:k + R]), ETA_MIN, 1 - ETA_MIN)
        return th, et, None, None
    ga = x[:, k:k + P] - x[:, k:k + P].mean(axis=1, keepdims=True)
    a, c = x[:, k + P:k + P + R], x[:, k + P + R:]
    mx = np.maximum(np.maximum(a, c), 0.0)
    ea, ec, eu = np.exp(a - mx), np.exp(c - mx), np.exp(-mx)
    tot = ea + ec + eu
    et = np.clip(ea / tot, ETA_MIN, 1 - ETA_MIN)
    rh = np.clip(ec / tot, ETA_MIN, 1 - ETA_MIN)
    return th, et, rh, ga


def em(prob: Problem, weights: np.ndarray | None = None, start: State | None = None, position_bias: bool = True,
       prior=PRIOR, max_iter: int = 1000, tol: float = 1e-7, eb: bool = True) -> State:
    """EM for B weighted data sets at once: weights (B, m) per-ranking weights (default: one data set, all 1).
    Each rater has class shares (η informative, ρ positional, 1 − η − ρ uniform) under a Dirichlet prior of
    strength a + b whose mean, with eb, is the raters' mean shares (no parameter below 1). Accelerated by
    SQUAREM (Varadhan & Roland 2008): two EM steps give a secant extrapolation, kept only when the
    likelihood after it has not fallen below the one after the plain steps. Converged when no worth moves
    more than tol in one (accelerated) step and no share more than 100 tol; max_iter counts EM steps."""
    m = prob.data.m
    W = np.ones((1, m)) if weights is None else np.atleast_2d(np.asarray(weights, dtype=float))
    W = W * prob.informative[None]
    B = W.shape[0]
    k = prob.design.k
    R = prob.rater_sum.shape[1]
    use_pos = position_bias and prob.pos_design is not None
    P = prob.n_positions if use_pos else None
    if start is None:
        fit0, _ = cs.newton(prob.design, (prob.pattern_sum @ W.T).T, alpha=prob.alpha)
        start = State(theta=fit0, eta=np.full((B, R), 0.8), gamma=np.zeros((B, prob.n_positions)) if use_pos else None,
                      rho=np.full((B, R), 0.1) if use_pos else None)
    theta = np.broadcast_to(start.theta, (B, k)).copy()
    eta = np.broadcast_to(start.eta, (B, R)).copy()
    gamma = rho = None
    if use_pos:
        gamma = (np.zeros((B, prob.n_positions)) if start.gamma is None
                 else np.broadcast_to(start.gamma, (B, prob.n_positions)).copy())
        rho = np.broadcast_to(np.full((1, R), 0.1) if start.rho is None else start.rho, (B, R)).copy()
        rho = np.minimum(rho, 1 - eta - ETA_MIN)
    strength = float(sum(prior))
    n_r = np.asarray(prob.rater_sum.T @ W.T).T                     # (B, R) weighted rankings per rater
    has = n_r > 0
    x = _pack(theta, eta, rho, gamma)
    converged = np.zeros(B, dtype=bool)
    active = np.arange(B)
    n_steps = 0

    def F(rows, xr):
        th, et, rh, ga = _unpack(xr, k, R, P)
        out = _step(prob, W[rows], n_r[rows], has[rows], th, et, rh, ga, eb, strength)
        return _pack(*out[:3], out[3]), out[4]

    while len(active) and n_steps < max_iter:
        x0 = x[active]
        x1, _ = F(active, x0)
        x2, ll1 = F(active, x1)
        n_steps += 2
        r, v = x1 - x0, x2 - 2 * x1 + x0
        with np.errstate(divide="ignore", invalid="ignore"):
            step = -np.sqrt((r * r).sum(axis=1)) / np.sqrt((v * v).sum(axis=1))
        step = np.where(np.isfinite(step), np.minimum(step, -1.0), -1.0)[:, None]
        xs = x0 - 2 * step * r + step * step * v
        x3, ll_s = F(active, xs)
        n_steps += 1
        ok = np.isfinite(ll_s) & (ll_s >= ll1 - 1e-9 * np.abs(ll1))
        new = np.where(ok[:, None], x3, x2)
        th0, et0, rh0, ga0 = _unpack(x0, k, R, P)
        th1, et1, rh1, ga1 = _unpack(new, k, R, P)
        # Worths and position worths to tol; shares (which crawl towards their bounds) to 100 tol.
        delta = np.maximum(np.abs(th1 - th0).max(axis=1), np.abs(et1 - et0).max(axis=1) / 100)
        if use_pos:
            delta = np.maximum(delta, np.maximum(np.abs(rh1 - rh0).max(axis=1) / 100, np.abs(ga1 - ga0).max(axis=1)))
        x[active] = new
        done = delta <= tol
        converged[active[done]] = True
        active = active[~done]
    theta, eta, rho, gamma = _unpack(x, k, R, P)
    z, zp, tot = _posteriors(prob, theta, gamma, eta, rho)
    loglik = (W * np.where(W > 0, tot, 0.0)).sum(axis=1)
    return State(theta=theta, eta=eta, gamma=gamma, rho=rho, z=z, zp=zp, loglik=loglik, n_iter=n_steps,
                 converged=converged)


@dataclass
class RaterAwareFit:
    systems: np.ndarray        # fitted systems
    theta: np.ndarray          # (k,) centred log-worths under the rater-aware model
    eta: np.ndarray            # (n_raters,) reliability, NaN for raters without a ranking
    gamma: np.ndarray | None   # (P,) centred log-worths of the display positions in the random component
    rho: np.ndarray | None     # (n_raters,) positional share of each rater (NaN without rankings)
    z: np.ndarray              # (m,) posterior probability that each ranking is informative
    zp: np.ndarray | None      # (m,) posterior probability that it follows the display positions
    loglik: float
    loglik_unweighted: float   # the plain PL fit's log-likelihood (η = 1) on the same rankings
    n_iter: int
    converged: bool
    position_bias: bool
    n_positions: int
    prior: tuple
    eb: bool
    problem: Problem = field(repr=False)

    @property
    def p_first(self) -> np.ndarray:
        e = np.exp(self.theta - self.theta.max())
        return e / e.sum()

    @property
    def random_first_share(self) -> np.ndarray | None:
        """(P,) P(the candidate shown at each position is ranked first | positional class, all P shown)."""
        if self.gamma is None:
            return None
        e = np.exp(self.gamma - self.gamma.max())
        return e / e.sum()


def fit(data: RankingData, position_bias: bool = True, prior=PRIOR, sparse_alpha: float = pl.DEFAULT_SPARSE_ALPHA,
        base: pl.PLFit | None = None, max_iter: int = 2000, tol: float = 1e-6, eb: bool = True) -> RaterAwareFit | None:
    base = base if base is not None else pl.fit(data, sparse_alpha=sparse_alpha)
    prob = problem(data, sparse_alpha=sparse_alpha, fit=base)
    if prob is None:
        return None
    st = em(prob, position_bias=position_bias, prior=prior, max_iter=max_iter, tol=tol, eb=eb)
    n_r = np.bincount(data.raters[prob.informative], minlength=st.eta.shape[1])
    eta = np.where(n_r > 0, st.eta[0], np.nan)
    rho = None if st.rho is None else np.where(n_r > 0, st.rho[0], np.nan)
    ll_plain = float(pattern_loglik(prob.design, base.theta[None])[0, prob.inverse][prob.informative].sum())
    return RaterAwareFit(systems=prob.systems, theta=st.theta[0], eta=eta,
                         gamma=None if st.gamma is None else st.gamma[0], rho=rho, z=st.z[0],
                         zp=None if st.zp is None else st.zp[0], loglik=float(st.loglik[0]),
                         loglik_unweighted=ll_plain, n_iter=st.n_iter, converged=bool(st.converged[0]),
                         position_bias=st.gamma is not None, n_positions=prob.n_positions, prior=tuple(prior), eb=eb,
                         problem=prob)


REPLICATES = ("theta", "p_first", "eta", "rho", "gamma", "first_share")


@dataclass
class RaterAwareBootstrap:
    n_boot: int
    scheme: str
    level: float
    seed: int
    replicates: dict = field(default_factory=dict)  # theta, p_first (B, k); eta (B, R) NaN where the rater is
    scale: dict = field(default_factory=dict)       # not drawn; gamma, first_share (B, P) with position bias
    max_em_iter: int = 0

    def ci(self, name: str, min_share: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
        """Percentile interval over the resamples that define the statistic (a rater's η: those that drew it;
        NaN where fewer than `min_share` do)."""
        return percentile_ci(self.replicates[name], self.level, min_share)


def _softmax(x):
    e = np.exp(x - x.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def _run(f: RaterAwareFit, B: int, scheme: str, rng, chunk: int, steps: int, tick) -> dict:
    prob = f.problem
    start = State(theta=f.theta[None], eta=np.nan_to_num(f.eta, nan=0.5)[None],
                  gamma=None if f.gamma is None else f.gamma[None],
                  rho=None if f.rho is None else np.nan_to_num(f.rho, nan=0.1)[None])
    reps = {k: [] for k in REPLICATES}
    done = 0
    while done < B:
        b = min(chunk, B - done)
        W = resample_weights(prob.data, b, scheme, rng).T               # (b, m)
        st = em(prob, W, start=start, position_bias=f.position_bias, prior=f.prior, eb=f.eb, max_iter=steps, tol=0.0)
        present = np.asarray(prob.rater_sum.T @ (W * prob.informative[None]).T).T > 0
        empty = ~present.any(axis=1)
        reps["theta"].append(np.where(empty[:, None], np.nan, st.theta))
        reps["p_first"].append(np.where(empty[:, None], np.nan, _softmax(st.theta)))
        reps["eta"].append(np.where(present, st.eta, np.nan))
        if st.gamma is not None:
            reps["rho"].append(np.where(present, st.rho, np.nan))
            reps["gamma"].append(st.gamma)
            reps["first_share"].append(_softmax(st.gamma))
        done += b
        tick(b)
    return {k: np.concatenate(v) for k, v in reps.items() if v}


def bootstrap(f: RaterAwareFit, n_boot: int = 1000, seed: int = 0, level: float = 0.95, chunk: int = 250,
              steps: int = 6, scale: dict | None = None, progress=None) -> RaterAwareBootstrap:
    """Cluster bootstrap of the rater-aware fit over raters and items (the pigeonhole resamples of
    `bootstrap.py`). Each resample's EM starts from the full-data fit and takes `steps` EM steps (two
    SQUAREM rounds): on a sushi-size simulation the replicates' spread is then 0.99 (worths) and 0.98
    (reliabilities) of fully converged refits, at a tenth of the cost. `scale` (system -> factor), when given,
    rescales the worth replicates about the estimate as `bootstrap.cluster_bootstrap` rescales the plain
    worths (its two-way moment correction, taken from the plain fit); reliabilities keep the raw pigeonhole
    spread, which errs on the wide side."""
    rng = np.random.default_rng(seed)
    state = {"done": 0}

    def tick(b):
        state["done"] += b
        if progress is not None:
            progress(state["done"], n_boot)

    res = RaterAwareBootstrap(n_boot=n_boot, scheme="pigeonhole", level=level, seed=seed)
    res.replicates = _run(f, n_boot, "pigeonhole", rng, chunk, steps, tick)
    res.max_em_iter = steps
    if scale is not None:
        for key, centre in (("theta", f.theta), ("p_first", f.p_first)):
            sc = np.asarray(scale.get(key, np.ones_like(centre)), float)
            rep = res.replicates[key]
            res.replicates[key] = centre + sc * (rep - centre)
            res.scale[key] = sc
    return res


def _spearman(x, y):
    from scipy.stats import spearmanr

    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return None, int(ok.sum())
    return float(spearmanr(x[ok], y[ok])[0]), int(ok.sum())


def relation(eta: np.ndarray, attention: dict | None = None, quiz: dict | None = None, tau=None) -> dict:
    """How the reliabilities go with the raters' other records: attention checks (rater -> {passed, failed}),
    gold quiz scores (rater -> share correct) and the leave-one-out τ with the consensus (list per rater)."""
    out = {}
    R = len(eta)
    if attention:
        rate = np.full(R, np.nan)
        failed = np.zeros(R, dtype=bool)
        for r, v in attention.items():
            r = int(r)
            n = v.get("passed", 0) + v.get("failed", 0)
            if r < R and n:
                rate[r] = v.get("passed", 0) / n
                failed[r] = v.get("failed", 0) > 0
        has = np.isfinite(rate) & np.isfinite(eta)
        rho, n = _spearman(eta, rate)
        out["attention"] = {"n_raters": int(has.sum()), "spearman": rho,
                            "eta_failed": float(np.nanmean(eta[has & failed])) if (has & failed).any() else None,
                            "eta_passed": float(np.nanmean(eta[has & ~failed])) if (has & ~failed).any() else None,
                            "n_failed": int((has & failed).sum())}
    if quiz:
        score = np.full(R, np.nan)
        for r, v in quiz.items():
            if int(r) < R:
                score[int(r)] = v
        rho, n = _spearman(eta, score)
        out["gold"] = {"n_raters": n, "spearman": rho}
    if tau is not None:
        rho, n = _spearman(eta, np.array([np.nan if t is None else t for t in tau], float))
        out["consensus_tau"] = {"n_raters": n, "spearman": rho}
    return out


def summarise(data: RankingData, labels, n_boot: int = 1000, seed: int = 0, level: float = 0.95,
              attention: dict | None = None, quiz: dict | None = None, tau=None, position_bias: bool = True,
              base: pl.PLFit | None = None) -> dict | None:
    """The rater-aware fit, its bootstrap and its relation to the raters' other records, JSON-ready (NaN ->
    None through summary.clean by the caller)."""
    f = fit(data, position_bias=position_bias, base=base)
    if f is None:
        return None
    boot = bootstrap(f, n_boot=n_boot, seed=seed, level=level)
    n = data.n_systems
    theta = np.full(n, np.nan)
    pf = np.full(n, np.nan)
    theta[f.systems], pf[f.systems] = f.theta, f.p_first
    tlo, thi = (np.full(n, np.nan) for _ in range(2))
    plo, phi = (np.full(n, np.nan) for _ in range(2))
    a, b = boot.ci("theta", min_share=0.9)
    tlo[f.systems], thi[f.systems] = a, b
    a, b = boot.ci("p_first", min_share=0.9)
    plo[f.systems], phi[f.systems] = a, b
    elo, ehi = boot.ci("eta")
    n_r = np.bincount(data.raters, minlength=len(f.eta))
    z_mean = np.bincount(data.raters, weights=f.z, minlength=len(f.eta)) / np.maximum(n_r, 1)
    raters = [{"rater": r, "eta": f.eta[r], "eta_ci": [elo[r], ehi[r]], "n_rankings": int(n_r[r]),
               "rho": None if f.rho is None else f.rho[r], "mean_z": z_mean[r] if n_r[r] else None}
              for r in range(len(f.eta))]
    pos = None
    if f.gamma is not None:
        flo, fhi = boot.ci("first_share", min_share=0.9)
        pos = {"n_positions": f.n_positions, "gamma": f.gamma, "first_share": f.random_first_share,
               "first_share_ci": [flo, fhi], "share_positional": float(np.average(f.zp, weights=None))}
    plain_order = None if base is None else [int(base.systems[j]) for j in np.argsort(-base.theta)]
    order = [int(f.systems[j]) for j in np.argsort(-f.theta)]
    return {"theta": theta, "theta_ci": [tlo, thi], "p_first": pf, "p_first_ci": [plo, phi],
            "systems": f.systems, "order": order, "plain_order": plain_order,
            "order_differs": plain_order is not None and plain_order != order,
            "raters": raters, "position": pos, "position_confounded": f.problem.position_confounded,
            "position_association": f.problem.position_association,
            "share_informative": float(f.z.mean()) if data.m else None,
            "loglik": f.loglik, "loglik_unweighted": f.loglik_unweighted, "n_iter": f.n_iter,
            "converged": f.converged, "bootstrap": {"n_boot": n_boot, "scheme": boot.scheme, "steps": boot.max_em_iter,
                                                     "seed": seed, "level": level},
            "relation": relation(f.eta, attention, quiz, tau), "labels": list(labels)}
