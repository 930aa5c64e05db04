"""The paper's text→motion metrics, as pure functions of evaluator embeddings (NumPy in, floats out).

All distances are Euclidean in the evaluator's embedding space. The protocol (official ``utils/metrics.py``
and ``final_evaluations_t2m.py``):

- **R-precision top-k**: in shuffled batches of 32 pairs (the last partial batch dropped), rank the 32
  motions by distance to each text; top-k = the share of texts whose own motion is among the k closest.
- **MM-Dist** (matching score): mean distance between a text and its own motion.
- **FID**: Fréchet distance between Gaussians fitted (mean, covariance) to generated and to ground-truth
  motion embeddings.
- **Diversity**: mean distance between two random sets of 300 motions (drawn without replacement).
- **MultiModality**: for each text, 30 generations; mean distance over 10 random pairs of them (the same
  pair indices for every text).
- Each is reported as mean ± 1.96·std/√R over R replications (official R = 20).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import linalg

R_PRECISION_BATCH = 32
TOP_K = 3
DIVERSITY_PAIRS = 300
MM_PAIRS = 10


def _as_2d(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2 or len(a) == 0:
        raise ValueError(f"{name}: expected a non-empty (N, dim) array, found shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: holds NaN or infinite values")
    return a


def distance_matrix(a, b) -> np.ndarray:
    """(N, M) Euclidean distances between rows of a (N, d) and b (M, d)."""
    a, b = _as_2d(a, "a"), _as_2d(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"embeddings of different sizes: {a.shape[1]} and {b.shape[1]}")
    sq = (a * a).sum(1)[:, None] - 2 * a @ b.T + (b * b).sum(1)[None, :]
    return np.sqrt(np.maximum(sq, 0.0))


def top_k_hits(dist, top_k: int = TOP_K) -> np.ndarray:
    """For a square distance matrix whose diagonal holds the matching pairs: (top_k,) counts of rows whose
    match ranks within the first 1, 2, …, top_k columns (official ``calculate_top_k`` summed over rows;
    ties are broken by column order, as a stable argsort does)."""
    d = np.asarray(dist, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"expected a square distance matrix, found shape {d.shape}")
    order = np.argsort(d, axis=1, kind="stable")
    rank = np.argmax(order == np.arange(len(d))[:, None], axis=1)  # 0 = the match is the closest
    return np.array([(rank < k).sum() for k in range(1, top_k + 1)], dtype=np.int64)


def r_precision(text_emb, motion_emb, *, batch_size: int = R_PRECISION_BATCH, top_k: int = TOP_K,
                rng: np.random.Generator | None = None) -> tuple[np.ndarray, float]:
    """(R-precision top-1..top_k, MM-Dist) of matching rows (text i ↔ motion i): texts are rows, motions
    columns. Pairs are shuffled with ``rng`` (None: kept in order) into batches of ``batch_size``; a final
    partial batch is dropped, so at least ``batch_size`` pairs are needed. MM-Dist is over the same pairs."""
    t, m = _as_2d(text_emb, "text embeddings"), _as_2d(motion_emb, "motion embeddings")
    if len(t) != len(m):
        raise ValueError(f"{len(t)} texts but {len(m)} motions: R-precision needs matching pairs")
    if len(t) < batch_size:
        raise ValueError(f"R-precision needs at least {batch_size} pairs (one batch); got {len(t)}")
    order = rng.permutation(len(t)) if rng is not None else np.arange(len(t))
    n_batches = len(t) // batch_size
    hits = np.zeros(top_k, dtype=np.int64)
    trace = 0.0
    for b in range(n_batches):
        idx = order[b * batch_size:(b + 1) * batch_size]
        d = distance_matrix(t[idx], m[idx])
        hits += top_k_hits(d, top_k)
        trace += float(np.trace(d))
    n = n_batches * batch_size
    return hits / n, trace / n


def matching_score(text_emb, motion_emb) -> float:
    """MM-Dist over all pairs: mean distance between text i and motion i."""
    t, m = _as_2d(text_emb, "text embeddings"), _as_2d(motion_emb, "motion embeddings")
    if t.shape != m.shape:
        raise ValueError(f"text and motion embeddings differ in shape: {t.shape} and {m.shape}")
    return float(np.linalg.norm(t - m, axis=1).mean())


def gaussian_statistics(emb) -> tuple[np.ndarray, np.ndarray]:
    """(mean, covariance) of embeddings (rows are samples; np.cov with N − 1)."""
    a = _as_2d(emb, "embeddings")
    if len(a) < 2:
        raise ValueError("a covariance needs at least 2 embeddings")
    return a.mean(0), np.cov(a, rowvar=False)


def frechet_distance(mu1, sigma1, mu2, sigma2, eps: float = 1e-6) -> float:
    """‖μ1 − μ2‖² + Tr(Σ1 + Σ2 − 2(Σ1Σ2)^½) (official ``calculate_frechet_distance``): when the matrix square
    root is not finite, ``eps``·I is added to both covariances; a small imaginary part is dropped."""
    mu1, mu2 = np.atleast_1d(mu1).astype(np.float64), np.atleast_1d(mu2).astype(np.float64)
    s1, s2 = np.atleast_2d(sigma1).astype(np.float64), np.atleast_2d(sigma2).astype(np.float64)
    if mu1.shape != mu2.shape or s1.shape != s2.shape or s1.shape != (len(mu1), len(mu1)):
        raise ValueError(f"mismatched statistics: means {mu1.shape} / {mu2.shape}, covariances {s1.shape} / "
                         f"{s2.shape}")
    diff = mu1 - mu2
    covmean = linalg.sqrtm(s1 @ s2)
    if not np.isfinite(covmean).all():
        offset = np.eye(len(s1)) * eps
        covmean = linalg.sqrtm((s1 + offset) @ (s2 + offset))
    if np.iscomplexobj(covmean):
        if not np.allclose(np.diagonal(covmean).imag, 0, atol=1e-3):
            raise ValueError(f"FID: the covariance product has a large imaginary square root "
                             f"({np.max(np.abs(covmean.imag)):.3g})")
        covmean = covmean.real
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def fid(generated, ground_truth) -> float:
    """FID between two sets of motion embeddings."""
    return frechet_distance(*gaussian_statistics(generated), *gaussian_statistics(ground_truth))


def diversity(emb, n_pairs: int = DIVERSITY_PAIRS, rng: np.random.Generator | None = None) -> tuple[float, int]:
    """(mean distance between two random index sets of ``n_pairs`` embeddings each, drawn without
    replacement, pairs used). The official code needs more than 300 motions; a smaller set uses all its
    motions (``n_pairs`` = N), which the second value reports."""
    a = _as_2d(emb, "embeddings")
    if len(a) < 2:
        raise ValueError("diversity needs at least 2 embeddings")
    rng = rng or np.random.default_rng()
    n = min(int(n_pairs), len(a))
    first = rng.choice(len(a), n, replace=False)
    second = rng.choice(len(a), n, replace=False)
    return float(np.linalg.norm(a[first] - a[second], axis=1).mean()), n


def multimodality(emb, n_pairs: int = MM_PAIRS, rng: np.random.Generator | None = None) -> float:
    """``emb`` (n_texts, n_samples, dim): several generations per text. The same ``n_pairs`` random index pairs
    (two draws without replacement from n_samples) are used for every text; mean distance over all."""
    a = np.asarray(emb, dtype=np.float64)
    if a.ndim != 3 or a.shape[0] == 0:
        raise ValueError(f"expected (texts, samples, dim) embeddings, found shape {a.shape}")
    if a.shape[1] < n_pairs:
        raise ValueError(f"multimodality with {n_pairs} pairs needs at least {n_pairs} samples per text; "
                         f"got {a.shape[1]}")
    rng = rng or np.random.default_rng()
    first = rng.choice(a.shape[1], n_pairs, replace=False)
    second = rng.choice(a.shape[1], n_pairs, replace=False)
    return float(np.linalg.norm(a[:, first] - a[:, second], axis=2).mean())


def mean_ci(values) -> tuple[float, float]:
    """(mean, half-width of the 95% interval) over replications: 1.96·std/√R (population std, official)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        raise ValueError("no values")
    return float(v.mean()), float(1.96 * v.std() / math.sqrt(v.size))
