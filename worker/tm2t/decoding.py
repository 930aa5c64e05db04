"""Batched decoding for the TM2T models, on whatever device the model is on.

The models expose ``start(...) -> state`` and ``step(tokens, state) -> logits``; a state has
``select(rows)``, so the loops here drop finished rows as soon as they finish (a batch is never decoded to its
slowest member's length) and beam search reorders its beams without re-decoding anything.

The rules are the official ones (``docs/tm2t-reference.md`` §4, §5.1):
- motion→text beam search (TM2T's ``networks/translator.py``): keep the best ``beam_size`` of beam²
  extensions by summed log-probability; a beam that has produced eos keeps extending and scoring; a clip
  stops when every beam contains an eos or when ``max_len`` positions (sos included) are filled. In both
  cases the answer is chosen after the loop: the beam with the best score / length^alpha, length = first eos
  position + 1 (sos included), or ``max_len`` for a beam without eos. Its words are the official caller's
  ``ids[:length][1:-1]``: without eos that drops the last word too, so at most ``max_len - 2`` words.
- sampling (text→motion ``sample_batch``, motion→text ``TransformerV2.sample``): logits (÷ temperature) →
  top-k filter; a row ends at the first step whose (filtered) argmax is eos; otherwise sample after zeroing
  sos, eos and pad. A row that never ends stops at ``max_tokens`` tokens (motion→text evaluation: 30 words,
  the official ``max_steps=30``).
- greedy: argmax until eos (the same function with ``sample=False``), also up to ``max_tokens``.

Sampling draws its random numbers up front (one uniform per row and step, from a seeded generator) and
samples by inverse CDF, so a seed gives the same result whatever rows finish early and on any device.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from worker.motion.dataset import denormalise, normalise

from .motion2text import TEXT_EOS, TEXT_SOS


def default_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def top_k_filter(logits: torch.Tensor, k: int | None) -> torch.Tensor:
    """Official ``top_k_logits``: logits below the k-th largest become -inf (ties with it stay)."""
    if k is None or k >= logits.shape[-1]:
        return logits
    kth = logits.topk(k, dim=-1).values[:, -1:]
    return logits.masked_fill(logits < kth, float("-inf"))


@torch.inference_mode()
def sample(model, state, n: int, *, sos: int, eos: int, pad: int, max_tokens: int, top_k: int | None = None,
           temperature: float = 1.0, seed: int | None = None, greedy: bool = False) -> list[list[int]]:
    """Sample (or, with ``greedy``, take the argmax of) up to ``max_tokens`` tokens after sos for each of the
    n rows of ``state``; returns each row's tokens without sos/eos."""
    if temperature <= 0:
        raise ValueError(f"temperature must be > 0; got {temperature}")
    device = next(model.parameters()).device
    out = torch.full((n, max_tokens), -1, dtype=torch.long)
    lengths = torch.full((n,), max_tokens, dtype=torch.long)
    if not greedy:
        gen = torch.Generator().manual_seed(int(seed)) if seed is not None else None
        uniforms = torch.rand(n, max_tokens, generator=gen, dtype=torch.float64)
    alive = torch.arange(n)
    tokens = torch.full((n,), sos, dtype=torch.long, device=device)
    for t in range(max_tokens):
        logits = top_k_filter(model.step(tokens, state).float() / temperature, None if greedy else top_k)
        best = logits.argmax(-1)
        stop = (best == eos).cpu()
        if greedy:
            nxt = best
        else:
            probs = F.softmax(logits, -1)
            probs[:, [sos, eos, pad]] = 0
            nxt = _inverse_cdf(probs, uniforms[alive, t].to(device))
        if stop.any():
            lengths[alive[stop]] = t
            keep = (~stop).nonzero()[:, 0]
            alive, nxt = alive[keep], nxt[keep.to(device)]
            if len(alive) == 0:
                break
            state = state.select(keep.to(device))
        out[alive, t] = nxt.cpu()
        tokens = nxt
    return [out[i, : lengths[i]].tolist() for i in range(n)]


def _inverse_cdf(probs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """One draw per row of an unnormalised distribution, from uniforms u in [0, 1). A row with no mass left
    (top-k kept only special tokens) takes its most likely token instead."""
    cdf = probs.double().cumsum(-1)
    total = cdf[:, -1:]
    idx = torch.searchsorted(cdf, u[:, None] * total, right=True)[:, 0].clamp_(max=probs.shape[-1] - 1)
    return torch.where(total[:, 0] > 0, idx, probs.argmax(-1))


@torch.inference_mode()
def beam_search(model, state, n: int, *, sos: int, eos: int, beam_size: int = 2, max_len: int = 30,
                alpha: float = 0.7) -> list[list[int]]:
    """Official beam search, batched over the n rows of ``state`` (one decoder row per row); ``max_len``
    counts sos (and eos) as the official ``max_seq_len``. Returns each row's tokens without sos/eos (at most
    ``max_len - 2``)."""
    if max_len < 2:
        raise ValueError(f"max_len counts sos and at least one word: it must be >= 2, got {max_len}")
    device = next(model.parameters()).device
    k = beam_size
    first = F.log_softmax(model.step(torch.full((n,), sos, dtype=torch.long, device=device), state).float(), -1)
    scores, idx = first.topk(k, -1)  # (n, k)
    seqs = torch.full((n, k, max_len), -1, dtype=torch.long, device=device)
    seqs[:, :, 0], seqs[:, :, 1] = sos, idx
    state = state.select(torch.arange(n, device=device).repeat_interleave(k), None, k)  # every memory row stays
    alive = torch.arange(n)
    results: list[list[int] | None] = [None] * n
    positions = torch.arange(1, max_len + 1, device=device)
    for step in range(2, max_len):
        m = len(alive)
        logp = F.log_softmax(model.step(seqs[:, :, step - 1].reshape(-1), state).float(), -1)
        top_lp, top_id = logp.topk(k, -1)  # (m·k, k) per beam
        scores, best = (scores[:, :, None] + top_lp.view(m, k, k)).view(m, k * k).topk(k, -1)
        src_beam = best // k
        seqs = seqs.gather(1, src_beam[..., None].expand(-1, -1, max_len))
        seqs[:, :, step] = top_id.view(m, k * k).gather(1, best)
        rows = (torch.arange(m, device=device)[:, None] * k + src_beam)
        done = (seqs == eos).any(-1).all(-1)
        if step == max_len - 1:  # the last position is filled: every clip answers now
            done[:] = True
        memory_rows = None
        if done.any():
            _answer(seqs[done], scores[done], alive[done.cpu()], results, eos, alpha, positions)
            keep = (~done).nonzero()[:, 0]
            if len(keep) == 0:
                break
            alive, seqs, scores, rows, memory_rows = alive[keep.cpu()], seqs[keep], scores[keep], rows[keep], keep
        state = state.select(rows.reshape(-1), memory_rows)
    if max_len <= 2:  # no step ran: answer from the first step's beams
        _answer(seqs, scores, alive, results, eos, alpha, positions)
    return results


def _answer(seqs, scores, rows, results, eos: int, alpha: float, positions) -> None:
    """The official choice after the loop: per clip the beam with the best score / length^alpha (length = first
    eos position + 1, else max_len), cut to its length and stripped of the first and last id."""
    lens = positions.masked_fill(seqs != eos, len(positions)).min(-1).values
    ans = (scores / lens.float() ** alpha).argmax(-1)
    for b, i in enumerate(rows.tolist()):
        a = int(ans[b])
        results[i] = seqs[b, a, 1: int(lens[b, a]) - 1].tolist()


# --- building the models' inputs and reading their outputs ----------------------------------------------------

def _length_sorted_chunks(lengths: list[int], batch_size: int) -> list[list[int]]:
    """Indices longest first, in chunks of at most ``batch_size`` and of equal size (300 at 128 → 3 × 100, not
    128 + 128 + 44: the small last chunk would run its steps at a fraction of the GEMM rate)."""
    order = sorted(range(len(lengths)), key=lambda i: -lengths[i])
    size = -(-len(order) // max(1, -(-len(order) // batch_size))) if order else 1
    return [order[i: i + size] for i in range(0, len(order), size)]


def motion_source(token_lists: list[list[int]], n_codes: int, device) -> torch.Tensor:
    """[sos] + tokens + [eos], padded with pad to the longest row: the motion2text source."""
    sos, eos, pad = n_codes, n_codes + 1, n_codes + 2
    width = max(len(t) for t in token_lists) + 2
    src = torch.full((len(token_lists), width), pad, dtype=torch.long)
    for i, t in enumerate(token_lists):
        src[i, : len(t) + 2] = torch.tensor([sos, *t, eos])
    return src.to(device)


@torch.inference_mode()
def captions(m2t, token_lists: list[list[int]], *, method: str = "beam", beam_size: int = 2, max_len: int = 30,
             alpha: float = 0.7, top_k: int | None = 3, temperature: float = 1.0, seed: int | None = None,
             batch_size: int = 512, cached: bool = True) -> list[list[int]]:
    """Word ids (no sos/eos) for each motion token list. Clips are decoded in chunks of ``batch_size``, sorted
    by length (the encoder runs them 16 at a time, so that little padding is encoded). ``method``: beam, greedy or sample. For beam search
    ``max_len`` is the official ``max_seq_len`` (sos and eos counted: at most ``max_len - 2`` words); for greedy
    and sampling it is the official ``max_steps`` (up to ``max_len`` words), both 30 in the official
    evaluation."""
    device = next(m2t.parameters()).device
    out: list[list[int]] = [[] for _ in token_lists]
    for chunk in _length_sorted_chunks([len(t) for t in token_lists], batch_size):
        state = m2t.start(motion_source([token_lists[i] for i in chunk], m2t.cfg.n_codes, device), cached)
        if method == "beam":
            ids = beam_search(m2t, state, len(chunk), sos=TEXT_SOS, eos=TEXT_EOS, beam_size=beam_size,
                              max_len=max_len, alpha=alpha)
        elif method in ("greedy", "sample"):
            ids = sample(m2t, state, len(chunk), sos=TEXT_SOS, eos=TEXT_EOS, pad=m2t.cfg.trg_pad,
                         max_tokens=max_len, top_k=top_k, temperature=temperature,
                         seed=None if seed is None else seed + chunk[0], greedy=method == "greedy")
        else:
            raise ValueError(f"method must be beam, greedy or sample; got {method!r}")
        for i, row in zip(chunk, ids):
            out[i] = row
    return out


@torch.inference_mode()
def motion_tokens(t2m, word_embs: torch.Tensor, cap_lens: torch.Tensor, n_samples: int = 1, *,
                  top_k: int | None = 100, temperature: float = 1.0, seed: int | None = None,
                  max_tokens: int = 49) -> list[list[int]]:
    """Sampled motion token lists (codes only), text-major (text 0's samples first). Each text is encoded once
    and its decoder state repeated for its samples; all rows are decoded together."""
    device = next(t2m.parameters()).device
    state = t2m.start(word_embs.to(device), cap_lens)
    if n_samples > 1:
        state = state.select(torch.arange(len(cap_lens), device=device).repeat_interleave(n_samples))
    n = t2m.cfg.n_codes
    return sample(t2m, state, len(cap_lens) * n_samples, sos=n, eos=n + 1, pad=n + 2, max_tokens=max_tokens,
                  top_k=top_k, temperature=temperature, seed=seed)


@torch.inference_mode()
def features_to_tokens(vq, features: list[np.ndarray], mean: np.ndarray, std: np.ndarray,
                       batch_size: int = 32) -> list[list[int]]:
    """Raw features (T, dim_pose) → motion tokens, as the official tokenisation: normalise with the
    tokenizer's meta, crop to a multiple of unit_length frames (from the start). Clips are batched by length,
    each encoded exactly as alone."""
    device = next(vq.parameters()).device
    unit = vq.cfg.unit_length
    lengths = [(len(f) // unit) * unit for f in features]
    out: list[list[int]] = [[] for _ in features]
    for chunk in _length_sorted_chunks(lengths, batch_size):
        width = lengths[chunk[0]]
        x = np.zeros((len(chunk), width, vq.cfg.dim_pose), dtype=np.float32)
        for j, i in enumerate(chunk):
            x[j, : lengths[i]] = normalise(features[i][: lengths[i]], mean, std)
        lens = torch.tensor([lengths[i] for i in chunk], device=device)
        ids = vq.encode(torch.from_numpy(x).to(device), lens).cpu()
        for j, i in enumerate(chunk):
            out[i] = ids[j, : lengths[i] // unit].tolist()
    return out


@torch.inference_mode()
def tokens_to_features(vq, token_lists: list[list[int]], mean: np.ndarray, std: np.ndarray,
                       batch_size: int = 32) -> list[np.ndarray]:
    """Motion tokens (codes only) → raw features (unit_length · n, dim_pose) float32, decoded by the
    tokenizer and de-normalised with its meta. Batched by length, each decoded exactly as alone."""
    device = next(vq.parameters()).device
    unit = vq.cfg.unit_length
    lengths = [len(t) for t in token_lists]
    out: list[np.ndarray] = [np.zeros((0, vq.cfg.dim_pose), np.float32) for _ in token_lists]
    for chunk in _length_sorted_chunks(lengths, batch_size):
        width = lengths[chunk[0]]
        if width == 0:
            continue
        ids = torch.zeros((len(chunk), width), dtype=torch.long)
        for j, i in enumerate(chunk):
            ids[j, : lengths[i]] = torch.tensor(token_lists[i], dtype=torch.long)
        lens = torch.tensor([lengths[i] for i in chunk], device=device)
        x = vq.decode(ids.to(device), lens).cpu().numpy()
        for j, i in enumerate(chunk):
            out[i] = denormalise(x[j, : lengths[i] * unit], mean, std).astype(np.float32)
    return out
