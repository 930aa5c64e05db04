"""Plackett–Luce worths.

The point estimate is `choix.ilsr_rankings` (I-LSR maximum likelihood). Bootstrap refits use
`ilsr_batched`, the same I-LSR iteration (same Markov chain, same alpha regularisation, same convergence
test) written for *weighted distinct* rankings and vectorised over a block of resamples, warm-started
from the full-data fit. Tests check that both give the same answer.

Identification: log-worths θ are centred (Σθ = 0 over the fitted systems); the worth share
softmax(θ) is P(system ranked first) under the model.
"""
from __future__ import annotations

from dataclasses import dataclass

import choix
import numpy as np

from .counts import Patterns, patterns
from .data import RankingData

DEFAULT_SPARSE_ALPHA = 0.01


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
    """

    k: int
    cols: np.ndarray
    valid: np.ndarray
    E: np.ndarray
    winner_ok: np.ndarray  # (U, L-1) positions that contribute (a winner with at least one loser after it)
    E_T: object = None     # sparse transpose of E (k*k, U*(L-1)); products with it never start BLAS threads


def lsr_design(p: Patterns, systems: np.ndarray) -> LSRDesign:
    lookup = -np.ones(p.n, dtype=np.int64)
    lookup[systems] = np.arange(len(systems))
    rows = p.rows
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
    from scipy import sparse

    E = E.reshape(U * Lm, k * k)
    return LSRDesign(k=k, cols=cols, valid=valid, E=E, winner_ok=winner_ok, E_T=sparse.csr_matrix(E.T))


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

    weights (B, U) weight of each distinct ranking in each data set; initial (k,) or (B, k) warm start;
    alpha scalar or (B,). Returns (theta (B, k) centred, converged (B,) bool).
    Identical to choix.ilsr_rankings on the data set expanded by its (integer) weights.
    """
    weights = np.atleast_2d(np.asarray(weights, dtype=float))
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
