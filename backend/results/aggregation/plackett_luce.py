"""Plackett–Luce worths.

The point estimate is the fixed point of `choix.ilsr_rankings` (I-LSR maximum likelihood), computed by
Newton's method over the distinct choice sets (`choice_sets.newton`, checked against choix in the tests;
choix itself if Newton does not converge). Bootstrap refits use the same Newton solver, or `ilsr_batched`, the same I-LSR iteration (same Markov chain, same alpha regularisation, same convergence
test) written for *weighted distinct* rankings and vectorised over a block of resamples, warm-started
from the full-data fit. Tests check that both give the same answer.

Identification: log-worths θ are centred (Σθ = 0 over the fitted systems); the worth share
softmax(θ) is P(system ranked first) under the model.

Ties (systems sharing one merged candidate's place): a tied ranking contributes the *average* of the
log-likelihoods of the orderings that break its ties, ℓ = (1/|O|) Σ_{o ∈ O} log P_PL(o), O every ordering
of each tie group (2 for a pair). This is the likelihood of the data in which each such ranking is replaced
by all of its orderings with weight 1/|O|, so the weighted I-LSR below fits it exactly (choix has no weights),
and a pair's tie counts as half a win each way for the existence of the MLE. Groups with more than
MAX_TIE_ORDERINGS orderings are averaged over that many seeded random orderings instead.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import choix
import numpy as np
from scipy import sparse

from .counts import Patterns, patterns
from .data import RankingData, tie_groups

DEFAULT_SPARSE_ALPHA = 0.01
MAX_TIE_ORDERINGS = 720  # 6!: every ordering of ties among up to six systems


def tie_orderings(rows: np.ndarray, ties: np.ndarray | None, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every ranking row with its ties broken every possible way.

    Returns (orderings (V, L) -1 padded, source (V,) index of the row each came from, weight (V,) 1/|O| of its
    row). Rows without ties come back as they are, with weight 1."""
    rows = np.asarray(rows)
    if ties is None or not np.any(ties):
        return rows, np.arange(len(rows)), np.ones(len(rows))
    rng = np.random.default_rng(seed)
    out, src, wt = [], [], []
    L = rows.shape[1]
    for u, row in enumerate(rows):
        groups = tie_groups(row, ties[u])
        sizes = [len(g) for g in groups]
        total = 1
        for g in sizes:
            total *= math.factorial(g)
        if total <= MAX_TIE_ORDERINGS:
            orders = [list(itertools.chain.from_iterable(p)) for p in
                      itertools.product(*(itertools.permutations(g) for g in groups))]
        else:
            orders = [list(itertools.chain.from_iterable(rng.permutation(g).tolist() for g in groups))
                      for _ in range(MAX_TIE_ORDERINGS)]
        for o in orders:
            padded = np.full(L, -1, dtype=np.int64)
            padded[: len(o)] = o
            out.append(padded)
            src.append(u)
            wt.append(1.0 / len(orders))
    return np.asarray(out, dtype=np.int64).reshape(-1, L), np.asarray(src), np.asarray(wt)


def strongly_connected(wins: np.ndarray) -> np.ndarray:
    """wins (..., n, n) counts of a above b. True where the directed 'beats' graph is strongly connected,
    i.e. every system beat, and lost to, the others through some chain — the condition for the PL MLE
    to exist and be finite."""
    wins = np.asarray(wins)
    n = wins.shape[-1]
    if n <= 1:
        return np.ones(wins.shape[:-2], dtype=bool)
    reach = ((wins > 0) | np.eye(n, dtype=bool)).astype(float)
    for _ in range(int(np.ceil(np.log2(n))) + 1):
        reach = np.minimum(reach @ reach, 1.0)
    return (reach > 0).all(axis=(-1, -2))


@dataclass
class PLFit:
    systems: np.ndarray      # indices (into the study's systems) that were fitted
    theta: np.ndarray        # centred log-worth, one per fitted system
    alpha: float             # regularisation used (0 = plain MLE)
    connected: bool          # the comparison graph was strongly connected
    never_lost: list         # fitted systems that were never ranked below another
    never_won: list          # fitted systems that were never ranked above another

    @property
    def p_first(self) -> np.ndarray:
        e = np.exp(self.theta - self.theta.max())
        return e / e.sum()


def _compact(data: RankingData, systems: np.ndarray) -> list[list[int]]:
    """Rankings as lists of compact indices 0..k-1 (systems outside `systems` dropped), length >= 2."""
    lookup = -np.ones(data.n_systems + 1, dtype=np.int64)   # last slot maps the -1 padding to -1
    lookup[systems] = np.arange(len(systems))
    r = lookup[data.rankings]
    if r.size and (r >= 0).all():
        return r.tolist()
    out = []
    for row in r:
        row = row[row >= 0]
        if len(row) >= 2:
            out.append(row.tolist())
    return out


def fit(data: RankingData, alpha: float | None = None, sparse_alpha: float = DEFAULT_SPARSE_ALPHA,
        max_iter: int = 500, tol: float = 1e-8) -> PLFit | None:
    """PL fit over the systems that appear in rankings of length >= 2. None when fewer than two do.
    alpha=None: plain MLE when the comparison graph is strongly connected, else `sparse_alpha`."""
    systems = data.ranked_systems
    if len(systems) < 2:
        return None
    p = patterns(data)
    wins = (p.counts @ p.wins).reshape(data.n_systems, data.n_systems)[np.ix_(systems, systems)]
    connected = bool(strongly_connected(wins))
    if alpha is None:
        alpha = 0.0 if connected else sparse_alpha
    if data.has_ties:  # the tie-averaged likelihood: weighted I-LSR over the orderings of each tie
        theta, ok = ilsr_batched(lsr_design(p, systems), p.counts[None], alpha=alpha, max_iter=max_iter, tol=tol)
        if not ok[0]:
            raise RuntimeError(f"Did not converge after {max_iter} iterations")
        theta = theta[0]
    else:  # choix's I-LSR fixed point, by Newton over the distinct choice sets (choice_sets.py); choix if it fails
        from . import choice_sets

        theta, ok = choice_sets.newton(choice_sets.choice_design(p, systems), p.counts[None], alpha=alpha, tol=tol)
        theta = theta[0]
        if not ok[0]:
            lists = _compact(data, systems)
            theta = np.asarray(choix.ilsr_rankings(len(systems), lists, alpha=alpha, max_iter=max_iter, tol=tol))
    theta = theta - theta.mean()
    never_lost = [int(systems[j]) for j in range(len(systems)) if wins[:, j].sum() == 0]
    never_won = [int(systems[j]) for j in range(len(systems)) if wins[j, :].sum() == 0]
    return PLFit(systems=systems, theta=theta, alpha=float(alpha), connected=connected,
                 never_lost=never_lost, never_won=never_won)


@dataclass(frozen=True)
class LSRDesign:
    """The fixed structure of the LSR chain for a set of distinct rankings over k fitted systems.

    cols   (U, L) compact system index at each position, -1 padded
    valid  (U, L) bool
    E      (U*(L-1), k*k) indicator: entry (u, i) adds to chain[loser, winner] for winner at position i
    expand (U_patterns, U) sparse or None: with ties, the rows here are the patterns' orderings, and a weight
           vector over patterns becomes one over orderings as `weights @ expand` (see tie_orderings)
    """

    k: int
    cols: np.ndarray
    valid: np.ndarray
    E: np.ndarray
    winner_ok: np.ndarray  # (U, L-1) positions that contribute (a winner with at least one loser after it)
    E_T: object = None     # sparse transpose of E (k*k, U*(L-1)); products with it never start BLAS threads
    expand: object = None


def lsr_design(p: Patterns, systems: np.ndarray) -> LSRDesign:
    lookup = -np.ones(p.n, dtype=np.int64)
    lookup[systems] = np.arange(len(systems))
    rows, expand = p.rows, None
    if p.ties is not None:
        rows, src, wt = tie_orderings(p.rows, p.ties)
        expand = sparse.csr_matrix((wt, (src, np.arange(len(src)))), shape=(p.U, len(src)))
    cols = np.where(rows >= 0, lookup[np.maximum(rows, 0)], -1)
    # Drop systems outside the fitted set, keeping order (left-justify).
    order = np.argsort(cols < 0, axis=1, kind="stable")
    cols = np.take_along_axis(cols, order, axis=1)
    valid = cols >= 0
    U, L = cols.shape
    k = len(systems)
    Lm = max(L - 1, 1)
    E = np.zeros((U, Lm, k, k))
    winner_ok = np.zeros((U, Lm), dtype=bool)
    for i in range(L - 1):
        w = cols[:, i]
        for j in range(i + 1, L):
            ok = valid[:, i] & valid[:, j]
            u = np.flatnonzero(ok)
            E[u, i, cols[u, j], w[u]] += 1.0
            winner_ok[u, i] = True
    E = E.reshape(U * Lm, k * k)
    return LSRDesign(k=k, cols=cols, valid=valid, E=E, winner_ok=winner_ok, E_T=sparse.csr_matrix(E.T),
                     expand=expand)


def _exp_transform(theta):
    w = np.exp(theta - theta.mean(axis=-1, keepdims=True))
    return w * (theta.shape[-1] / w.sum(axis=-1, keepdims=True))


def _statdist(gen: np.ndarray) -> np.ndarray:
    """Stationary distributions of a batch of generators (B, k, k): solve π G = 0, Σπ = k."""
    B, k, _ = gen.shape
    A = np.swapaxes(gen, 1, 2).copy()
    A[:, -1, :] = 1.0
    rhs = np.zeros((B, k))
    rhs[:, -1] = k
    return np.linalg.solve(A, rhs[..., None])[..., 0]


def ilsr_batched(design: LSRDesign, weights: np.ndarray, initial: np.ndarray | None = None,
                 alpha: np.ndarray | float = 0.0, max_iter: int = 500, tol: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """I-LSR for B weighted data sets at once.

    weights (B, U) weight of each distinct ranking in each data set (with ties: of each pattern, spread over
    its orderings by design.expand); initial (k,) or (B, k) warm start; alpha scalar or (B,).
    Returns (theta (B, k) centred, converged (B,) bool).
    Identical to choix.ilsr_rankings on the data set expanded by its (integer) weights.
    """
    weights = np.atleast_2d(np.asarray(weights, dtype=float))
    if design.expand is not None:
        weights = np.asarray((design.expand.T @ weights.T).T)
    B, U = weights.shape
    k = design.k
    theta = np.zeros((B, k)) if initial is None else np.broadcast_to(np.asarray(initial, float), (B, k)).copy()
    alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (B,))
    cols = np.maximum(design.cols, 0)
    validf = design.valid.astype(float)
    L = cols.shape[1]
    Lm = design.winner_ok.shape[1]
    okf = design.winner_ok.astype(float)
    converged = np.zeros(B, dtype=bool)
    prev = theta - theta.mean(axis=1, keepdims=True)
    active = np.arange(B)
    for _ in range(max_iter):
        w = _exp_transform(theta[active])                       # (b, k)
        wa = weights[active]
        val = np.empty((len(active), U, Lm))
        tail = np.zeros((len(active), U))
        for i in range(L - 1, -1, -1):                          # tail_i = Σ_{l >= i} w, built backwards
            tail += w[:, cols[:, i]] * validf[:, i]
            if i < Lm:
                with np.errstate(divide="ignore", invalid="ignore"):
                    val[:, :, i] = np.where(okf[:, i] > 0, wa / tail, 0.0)
        chain = np.asarray(design.E_T @ val.reshape(len(active), -1).T).T.reshape(len(active), k, k)
        chain += alpha[active][:, None, None]
        chain -= np.eye(k)[None] * chain.sum(axis=2)[:, :, None]
        dist = _statdist(chain)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.log(dist)
        new -= new.mean(axis=1, keepdims=True)
        theta[active] = new
        done = np.abs(new - prev[active]).sum(axis=1) <= tol * k
        prev[active] = new
        converged[active[done]] = True
        active = active[~done]
        if len(active) == 0:
            break
    return theta, converged
