"""TM2T text→motion, transformer variant (official ``TransformerV1``; no checkpoint was released).

Encoder input: word vectors through ``encoder.emb`` (Linear without bias) × √d_model plus sinusoidal
positions, source mask from the caption lengths. Decoder: motion tokens, exactly the motion2text decoder
(post-LN, tied projection, key/value cache); see motion2text.py for the shared blocks.
(``docs/tm2t-reference.md`` §5.2.) The ``paper`` preset has 3 encoder and 3 decoder layers as
in the paper; the official script's default is 6/6 (``n_layers``).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from .motion2text import (
    Decoder,
    EncoderLayer,
    KVCache,
    PositionalEncoding,
    PrefixState,
    init_xavier,
    pad_mask,
    subsequent_mask,
)
from .text2motion import length_mask


@dataclass(frozen=True)
class TextToMotionTransformerConfig:
    n_codes: int = 1024  # motion codebook size; vocabulary = codes + sos, eos, pad
    dim_word: int = 300
    d_model: int = 512
    d_inner: int = 2048
    n_head: int = 8
    n_layers: int = 3  # encoder and decoder each
    dropout: float = 0.1
    n_src_position: int = 50  # words incl. sos/eos
    n_trg_position: int = 100  # motion tokens incl. sos/eos

    @classmethod
    def paper(cls, dataset: str = "t2m") -> TextToMotionTransformerConfig:
        if dataset not in ("t2m", "kit"):
            raise ValueError(f"dataset must be 't2m' or 'kit'; got {dataset!r}")
        return cls()

    @classmethod
    def demo(cls, dataset: str = "t2m") -> TextToMotionTransformerConfig:
        return cls(n_codes=256, d_model=128, d_inner=256, n_head=4, n_layers=2)

    @property
    def vocab_size(self) -> int:
        return self.n_codes + 3

    @property
    def pad(self) -> int:
        return self.n_codes + 2


class WordVectorEncoder(nn.Module):
    def __init__(self, cfg: TextToMotionTransformerConfig):
        super().__init__()
        self.d_model = cfg.d_model
        self.emb = nn.Linear(cfg.dim_word, cfg.d_model, bias=False)
        self.position_enc = PositionalEncoding(cfg.d_model, cfg.n_src_position)
        self.layer_stack = nn.ModuleList([EncoderLayer(cfg.d_model, cfg.d_inner, cfg.n_head, cfg.dropout)
                                          for _ in range(cfg.n_layers)])

    def forward(self, word_embs: torch.Tensor, src_mask: torch.Tensor) -> torch.Tensor:
        x = self.position_enc(self.emb(word_embs) * self.d_model ** 0.5)
        for layer in self.layer_stack:
            x = layer(x, src_mask)
        return x


class TextToMotionTransformer(nn.Module):
    def __init__(self, cfg: TextToMotionTransformerConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = WordVectorEncoder(cfg)
        self.decoder = Decoder(cfg.vocab_size, cfg.pad, cfg.d_model, cfg.d_inner, cfg.n_head, cfg.n_layers,
                               cfg.n_trg_position, cfg.dropout)
        self.trg_word_prj = nn.Linear(cfg.d_model, cfg.vocab_size, bias=False)
        init_xavier(self)
        self.trg_word_prj.weight = self.decoder.trg_word_emb.weight

    def _encode(self, word_embs, cap_lens):
        src_mask = length_mask(cap_lens.to(word_embs.device), word_embs.shape[1]).unsqueeze(1)  # (B, 1, L)
        return self.encoder(word_embs, src_mask), src_mask

    def forward(self, word_embs: torch.Tensor, cap_lens: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Teacher-forced logits (B, T, vocab) for input tokens (B, T) (sos, codes…, pad)."""
        memory, src_mask = self._encode(word_embs, cap_lens)
        trg_mask = pad_mask(tokens, self.cfg.pad) & subsequent_mask(tokens)
        return self.trg_word_prj(self.decoder(tokens, trg_mask, memory, src_mask))

    def start(self, word_embs: torch.Tensor, cap_lens: torch.Tensor, cached: bool = True) -> KVCache | PrefixState:
        return self.decoder.start(*self._encode(word_embs, cap_lens), cached)

    def step(self, tokens: torch.Tensor, state: KVCache | PrefixState) -> torch.Tensor:
        return self.trg_word_prj(self.decoder.step(tokens, state))
