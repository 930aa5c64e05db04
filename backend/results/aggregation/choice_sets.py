"""Plackett–Luce through its choice sets: sufficient statistics and a batched Newton solver.

A ranking best-first is a sequence of choices: the winner is chosen from every system listed, the second from
the rest, and so on. Its PL log-likelihood is Σ_stages [θ_chosen − log Σ_{s ∈ A} e^{θ_s}], A the stage's
*choice set*. Summed over weighted rankings that is

    ℓ(θ) = Σ_s a_s θ_s − Σ_A C_A log Σ_{s ∈ A} e^{θ_s}

with a_s the (weighted) number of times system s was chosen and C_A the (weighted) number of times the set A
was offered. Both are linear in the ranking weights, so a whole block of bootstrap resamples reduces to two
matrix products, and each resample's fit is a problem over the distinct choice sets only (at most 2^k − k − 1
of them for k systems, 1013 for ten; 57 for six) instead of over every ranking. Newton's method on it
converges quadratically from the full-data fit: 3–5 steps where the I-LSR of `plackett_luce.ilsr_batched`
takes 10–20 passes over every ranking.

The fixed point is the one of choix's I-LSR, regularisation included: I-LSR adds α to every rate of its
Markov chain; at its fixed point (weights w = k·softmax θ, Σw = k) the balance equations read
∇ℓ(θ) − αk(w − 1) = 0, the gradient of the concave Φ(θ) = ℓ(θ) − αk(k·logsumexp θ − Σθ). We maximise Φ
with a damped Newton step (backtracking on Φ), so the solver needs no connected comparison graph when α > 0.
Tests check it against `choix.ilsr_rankings` and `ilsr_batched`, with and without α, ties and partial lists.

Ties use the same orderings and 1/|O| weights as `plackett_luce.lsr_design` (docs/results.md, "Merged
candidates"): the statistics of a pattern are the weighted sums over its orderings.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from . import plackett_luce as pl
from .counts import Patterns

MAX_SET_WORK = 4_000_000  # distinct choice sets × k²: above it, `solver_design` keeps the I-LSR design


@dataclass(frozen=True)
class ChoiceDesign:
    """Sufficient statistics of each distinct ranking pattern over k fitted systems.

    chosen  (U, k) sparse: how often each system is chosen from a choice set of two or more
    sets    (U, S) sparse: how often each distinct choice set is offered
    member  (S, k) float: 1 where system j belongs to choice set A
    upper   (S, k(k-1)/2) float: 1 where both i < j belong to A (the Hessian's outer products)
    Products with these go through sparse copies: a multi-threaded BLAS call on a (B, 10) matrix
    costs more than the arithmetic on a busy machine.
    """

    k: int
    chosen: sparse.csr_matrix
    sets: sparse.csr_matrix
    member: np.ndarray
    upper: np.ndarray
    _sp: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_sets(self) -> int:
        return int(self.member.shape[0])

    def set_totals(self, w: np.ndarray) -> np.ndarray:
        """(B, k) -> (B, S): Σ_{s ∈ A} w_s for every choice set A."""
        if "m" not in self._sp:
            self._sp["m"] = sparse.csr_matrix(self.member)
            self._sp["mT"] = sparse.csr_matrix(self.member.T)
        return np.asarray(self._sp["m"] @ w.T).T

    def pair_sums(self, r: np.ndarray) -> np.ndarray:
        """(B, S) -> (B, k(k-1)/2): Σ_{A ∋ i, j} r_A for every pair i < j."""
        if "uT" not in self._sp:
            self._sp["uT"] = sparse.csr_matrix(self.upper.T)
        return np.asarray(self._sp["uT"] @ r.T).T

    def per_system(self, r: np.ndarray) -> np.ndarray:
        """(B, S) -> (B, k): Σ_{A ∋ s} r_A for every system s."""
        if "mT" not in self._sp:
            self.set_totals(np.zeros((1, self.k)))
        return np.asarray(self._sp["mT"] @ r.T).T


def _orderings(p: Patterns, systems: np.ndarray):
    """Rows in compact indices (left-justified, -1 padded) and the pattern -> row expansion (ties)."""
    lookup = -np.ones(p.n, dtype=np.int64)
    lookup[systems] = np.arange(len(systems))
    rows, expand = p.rows, None
    ties = getattr(p, "ties", None)
    if ties is not None and np.any(ties):
        rows, src, wt = pl.tie_orderings(p.rows, ties)
        expand = sparse.csr_matrix((wt, (src, np.arange(len(src)))), shape=(p.U, len(src)))
    cols = np.where(rows >= 0, lookup[np.maximum(rows, 0)], -1)
    order = np.argsort(cols < 0, axis=1, kind="stable")
    return np.take_along_axis(cols, order, axis=1), expand


def choice_design(p: Patterns, systems: np.ndarray) -> ChoiceDesign:
    """The design of the patterns over `systems` (cached on the patterns: the fit and the bootstrap share it)."""
    systems = np.asarray(systems)
    key = ("choice_design", systems.tobytes())
    if key not in p._sp:
        p._sp[key] = _choice_design(p, systems)
    return p._sp[key]


def _choice_design(p: Patterns, systems: np.ndarray) -> ChoiceDesign:
    k = len(systems)
    cols, expand = _orderings(p, systems)
    V, L = cols.shape
    valid = cols >= 0
    length = valid.sum(axis=1)
    onehot = np.zeros((V, L, k), dtype=bool)
    r, c = np.nonzero(valid)
    onehot[r, c, cols[r, c]] = True
    suffix = np.flip(np.logical_or.accumulate(np.flip(onehot, axis=1), axis=1), axis=1)  # (V, L, k)
    stage = np.arange(L)[None, :] <= (length[:, None] - 2)                                # sets of >= 2
    sr, sc = np.nonzero(stage)
    if len(sr) and k <= 62:  # a set as a bit mask
        keys = suffix[sr, sc].astype(np.int64) @ (np.int64(1) << np.arange(k, dtype=np.int64))
        uniq, inv = np.unique(keys, return_inverse=True)
        inv = inv.reshape(-1)
        member = ((uniq[:, None] >> np.arange(k, dtype=np.int64)[None, :]) & 1).astype(float)
    elif len(sr):
        uniq, inv = np.unique(np.packbits(suffix[sr, sc], axis=1), axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        member = np.unpackbits(uniq, axis=1, count=k).astype(float)
    else:
        inv = np.zeros(0, dtype=np.int64)
        member = np.zeros((0, k))
    S = member.shape[0]
    sets = sparse.csr_matrix((np.ones(len(sr)), (sr, inv)), shape=(V, S))
    chosen = sparse.csr_matrix((np.ones(len(sr)), (sr, cols[sr, sc])), shape=(V, k))
    if expand is not None:
        sets, chosen = sparse.csr_matrix(expand @ sets), sparse.csr_matrix(expand @ chosen)
    iu, ju = np.triu_indices(k, 1)
    upper = member[:, iu] * member[:, ju]
    return ChoiceDesign(k=k, chosen=chosen, sets=sets, member=member, upper=upper)


def solver_design(p: Patterns, systems: np.ndarray):
    """The design the bootstrap refits with: choice sets when they are few enough (always for ≤ 12 systems),
    else the I-LSR design."""
    d = choice_design(p, systems)
    if d.n_sets * d.k * d.k <= MAX_SET_WORK:
        return d
    return pl.lsr_design(p, systems)


def statistics(design: ChoiceDesign, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(a (B, k), C (B, S)) for pattern weights (B, U)."""
    w = np.atleast_2d(np.asarray(weights, dtype=float))
    a = np.asarray(design.chosen.T @ w.T).T
    C = np.asarray(design.sets.T @ w.T).T
    return a, C


def _objective(design, theta, a, C, alpha):
    k = design.k
    m = theta.max(axis=1, keepdims=True)
    e = np.exp(theta - m)
    logT = np.log(np.maximum(design.set_totals(e), 1e-300)) + m
    ll = (a * theta).sum(axis=1) - (C * logT).sum(axis=1)
    lse = m[:, 0] + np.log(e.sum(axis=1))
    return ll - alpha * k * (k * lse - theta.sum(axis=1))


def newton(design: ChoiceDesign, weights: np.ndarray | None = None, initial: np.ndarray | None = None,
           alpha: np.ndarray | float = 0.0, max_iter: int = 100, tol: float = 1e-8,
           stats: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Batched PL fit: weights (B, U) pattern weights (or stats=(a, C) directly); initial (k,) or (B, k);
    alpha scalar or (B,). Returns (theta (B, k) centred, converged (B,) bool): the fixed point of choix's
    I-LSR with the same alpha, converged when the centred step's L1 norm is at most tol·k."""
    a, C = statistics(design, weights) if stats is None else stats
    B = a.shape[0]
    k = design.k
    theta = np.zeros((B, k)) if initial is None else np.broadcast_to(np.asarray(initial, float), (B, k)).copy()
    theta -= theta.mean(axis=1, keepdims=True)
    alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (B,)).copy()
    converged = np.zeros(B, dtype=bool)
    active = np.arange(B)
    eye = np.eye(k)
    ones = np.ones((k, k)) / k
    iu, ju = np.triu_indices(k, 1)
    f_prev, prev_active = None, None  # the objective of the last step, and which fits it covered
    for _ in range(max_iter):
        th, aa, CC, al = theta[active], a[active], C[active], alpha[active]
        e = np.exp(th - th.max(axis=1, keepdims=True))
        w = k * e / e.sum(axis=1, keepdims=True)                      # choix's weights: Σw = k
        T = np.maximum(design.set_totals(w), 1e-300)
        R = CC / T
        R2 = R / T
        wD = w * design.per_system(R)
        grad = aa - wD - (al * k)[:, None] * (w - 1)
        Q = np.zeros((len(active), k, k))
        Q[:, iu, ju] = design.pair_sums(R2)
        Q += np.swapaxes(Q, 1, 2)
        Q[:, np.arange(k), np.arange(k)] = design.per_system(R2)
        ww = w[:, :, None] * w[:, None, :]
        H = ww * Q - eye[None] * wD[:, :, None]
        H -= (al * k)[:, None, None] * (eye[None] * w[:, :, None] - ww / k)
        A = H - ones[None] - 1e-10 * eye[None]     # the ridge only matters for data sets of (almost) no weight
        try:
            step = np.linalg.solve(A, -grad[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step = np.einsum("bij,bj->bi", np.linalg.pinv(A), -grad)
        step -= step.mean(axis=1, keepdims=True)
        # Damping: halve the step until Φ does not decrease (a full step almost always passes).
        f0 = _objective(design, th, aa, CC, al) if f_prev is None else f_prev[np.isin(prev_active, active)]
        t = np.ones(len(active))
        new = th + step
        f1 = _objective(design, new, aa, CC, al)
        for _ls in range(40):
            bad = ~(f1 >= f0 - 1e-12 * np.abs(f0))
            if not bad.any():
                break
            t[bad] *= 0.5
            new[bad] = th[bad] + t[bad, None] * step[bad]
            f1[bad] = _objective(design, new[bad], aa[bad], CC[bad], al[bad])
        new -= new.mean(axis=1, keepdims=True)
        done = np.abs(new - th).sum(axis=1) <= tol * k
        theta[active] = new
        converged[active[done]] = True
        f_prev, prev_active = f1, active
        active = active[~done]
        if len(active) == 0:
            break
    return theta, converged


def solve(design, weights: np.ndarray, initial: np.ndarray | None = None, alpha: np.ndarray | float = 0.0,
          max_iter: int = 500, tol: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """Refit a block of weighted data sets with whichever design `solver_design` chose."""
    if isinstance(design, ChoiceDesign):
        return newton(design, weights, initial=initial, alpha=alpha, max_iter=min(max_iter, 100), tol=tol)
    return pl.ilsr_batched(design, weights, initial=initial, alpha=alpha, max_iter=max_iter, tol=tol)
