"""MotionEval-Synth's own 300-dimensional word vectors, derived from its captions.

Method (count-based, numpy only; Levy, Goldberg & Dagan 2015, "Improving distributional similarity"):

1. Sentences are the words of the tokenised captions (the word part of ``word/POS``, i.e. exactly what the
   models look up), wrapped in ``sos`` ... ``eos`` so the two boundary words get vectors from the words
   that begin and end captions.
2. Symmetric co-occurrence counts within a window of 4 words, each pair weighted 1/distance.
3. Positive PMI with context-distribution smoothing (context counts raised to 0.75).
4. Truncated SVD of the PPMI matrix; word vectors U_k S_k^0.5 with k = min(300, vocabulary - 1).
5. When k < 300 the k-dim vectors are mapped into 300 dims by a fixed random orthonormal projection
   (seeded): dot products and distances are kept exactly and no dimension is constant.
6. Every vector is rescaled to norm 6 -- about the size of the GloVe 840B vectors the official models were
   trained on -- so a model's input layer sees inputs of a familiar scale.

``unk`` is the normalised mean of all word vectors (a generic word). Words the grammar can produce but the
corpus never used (its lexicon, tokenised word by word; a handful for a corpus of a few hundred clips) get
seeded random directions: distinct, and unrelated to the words that were seen. The vocabulary is ordered like the official one:
``sos``, ``eos``, ``unk``, then by decreasing frequency (ties alphabetically).
"""
from __future__ import annotations

from collections import Counter

import numpy as np

DIM = 300
WINDOW = 4
CDS_ALPHA = 0.75
NORM = 6.0
SPECIALS = ("sos", "eos", "unk")


def vocabulary(sentences: list[list[str]], extra_words=()) -> tuple[list[str], Counter]:
    counts = Counter(w for s in sentences for w in s)
    words = [w for w, _ in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])) if w not in SPECIALS]
    rest = sorted(set(extra_words) - set(words) - set(SPECIALS))
    return list(SPECIALS) + words + rest, counts


def cooccurrence(sentences: list[list[str]], index: dict[str, int], window: int = WINDOW) -> np.ndarray:
    v = len(index)
    c = np.zeros((v, v))
    for s in sentences:
        ids = [index["sos"]] + [index[w] for w in s] + [index["eos"]]
        n = len(ids)
        for d in range(1, window + 1):
            if d >= n:
                break
            a, b = np.array(ids[:-d]), np.array(ids[d:])
            np.add.at(c, (a, b), 1.0 / d)
            np.add.at(c, (b, a), 1.0 / d)
    return c


def ppmi(c: np.ndarray, alpha: float = CDS_ALPHA) -> np.ndarray:
    total = c.sum()
    if total <= 0:
        return np.zeros_like(c)
    row = c.sum(axis=1)
    ctx = row ** alpha
    ctx = ctx / ctx.sum()
    with np.errstate(divide="ignore", invalid="ignore"):
        pmi = np.log((c / total) / (row[:, None] / total) / ctx[None, :])
    pmi[~np.isfinite(pmi)] = 0.0
    return np.maximum(pmi, 0.0)


def train_vectors(sentences: list[list[str]], extra_words=(), dim: int = DIM, seed: int = 0):
    """(words, vectors (V, dim) float32) for tokenised sentences (lists of words)."""
    words, _ = vocabulary(sentences, extra_words)
    index = {w: i for i, w in enumerate(words)}
    m = ppmi(cooccurrence(sentences, index))
    u, s, _ = np.linalg.svd(m, hermitian=True)
    order = np.argsort(-s)  # hermitian SVD returns |eigenvalues|, not necessarily sorted
    k = min(dim, len(words) - 1)
    vec = u[:, order[:k]] * np.sqrt(s[order[:k]])
    # fix the sign of each component (SVD is unique only up to sign): largest entry positive
    vec *= np.sign(vec[np.abs(vec).argmax(axis=0), np.arange(k)])
    rng = np.random.default_rng(seed)
    if k < dim:
        q, _ = np.linalg.qr(rng.standard_normal((dim, k)))
        vec = vec @ q.T
    norms = np.linalg.norm(vec, axis=1)
    used = norms > 1e-9
    unk_dir = vec[used].mean(axis=0) if used.any() else rng.standard_normal(dim)
    unk_dir /= np.linalg.norm(unk_dir)
    vec[used] /= norms[used, None]
    for i in np.flatnonzero(~used):  # never seen in context: a random direction, unrelated to every word
        r = rng.standard_normal(dim)
        vec[i] = r / np.linalg.norm(r)
    vec[index["unk"]] = unk_dir
    return words, (NORM * vec).astype(np.float32)


def nearest(words, vectors, word: str, k: int = 5) -> list[str]:
    """The ``k`` nearest words by cosine (for inspection and tests)."""
    v = vectors / np.linalg.norm(vectors, axis=1, keepdims=True)
    i = words.index(word)
    sims = v @ v[i]
    return [words[j] for j in np.argsort(-sims) if j != i][:k]
