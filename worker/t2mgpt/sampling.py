"""Batched decoding for the T2M-GPT transformer, on whatever device the model is on.

The release's rule (``Text2Motion_Transformer.sample``): feed the text, then at each step take the logits of
the last position, draw a code from their softmax (``if_categorial=True``, the evaluation's setting) or take
the most likely one (``False``), and stop as soon as the code drawn is the end token. A motion that never
ends keeps ``block_size - 1`` codes (the release draws one more and drops it). Unlike TM2T (which stops when
the *most likely* token is eos) the draw itself decides, and there is no top-k in the release: ``top_k=None``
and ``temperature=1`` are its sampling, ``greedy`` (or ``top_k=1``) its argmax decoding.

As the TM2T decoders: rows leave the batch as soon as they end, every step runs one position per row with
the key/value cache, and seeded draws take one uniform per row and step up front (inverse CDF), so a seed
gives the same codes whichever rows finish first and on any device.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from worker.tm2t.decoding import _inverse_cdf, top_k_filter


@torch.inference_mode()
def sample(model, text: torch.Tensor, n_samples: int = 1, *, top_k: int | None = None, temperature: float = 1.0,
           seed: int | None = None, greedy: bool = False, max_tokens: int | None = None,
           cached: bool = True) -> list[list[int]]:
    """Code lists (end excluded) for text features (B, dim_text), ``n_samples`` per text, text-major."""
    if temperature <= 0:
        raise ValueError(f"temperature must be > 0; got {temperature}")
    cfg = model.cfg
    limit = cfg.max_tokens if max_tokens is None else max_tokens
    if not 1 <= limit <= cfg.max_tokens:
        raise ValueError(f"max_tokens must be from 1 to {cfg.max_tokens}; got {max_tokens}")
    device = next(model.parameters()).device
    text = text.to(device=device, dtype=next(model.parameters()).dtype)
    if n_samples > 1:
        text = text.repeat_interleave(n_samples, 0)
    n = text.shape[0]
    out = torch.full((n, limit), -1, dtype=torch.long)
    lengths = torch.full((n,), limit, dtype=torch.long)
    if not greedy:
        gen = torch.Generator().manual_seed(int(seed)) if seed is not None else None
        uniforms = torch.rand(n, limit, generator=gen, dtype=torch.float64)
    alive = torch.arange(n)
    state = model.start(text, cached)
    ids = None
    for t in range(limit):
        logits = model.step(ids, state).float()
        if greedy:
            nxt = logits.argmax(-1)
        else:
            probs = F.softmax(top_k_filter(logits / temperature, top_k), -1)
            nxt = _inverse_cdf(probs, uniforms[alive, t].to(device))
        stop = (nxt == cfg.end).cpu()
        if stop.any():
            lengths[alive[stop]] = t
            keep = (~stop).nonzero()[:, 0]
            alive, nxt = alive[keep], nxt[keep.to(device)]
            if len(alive) == 0:
                break
            state = state.select(keep.to(device))
        out[alive, t] = nxt.cpu()
        ids = nxt
    return [out[i, : lengths[i]].tolist() for i in range(n)]
