"""The T2M-GPT text→motion transformer: a causal (pre-LN, GPT-style) transformer over motion codes whose first
position is the text feature (CLIP ViT-B/32 ``encode_text`` in the release).

Position 0 holds ``cond_emb(text feature)``, position t ≥ 1 the embedding of code t-1; a fixed sinusoidal
table (a parameter without gradient, ``pos_embed.embed``) is added to every position, and the logits of
position t score code t, or the end token (id ``n_codes``). The release splits its 2·n_layers blocks into a
``trans_base`` (embeddings + n_layers blocks) and a ``trans_head`` (n_layers blocks, final LayerNorm, the
output projection without bias); the names here are the release's so ``ckpt['trans']`` loads strictly.
Two entries of the release's state_dict are never used by its forward pass and are kept only so that the
file loads: ``trans_base.pos_embedding`` (a learned table the sinusoidal one replaced) and each block's
causal ``attn.mask`` buffer. The token table has n_codes + 2 rows (codes, end, pad); training feeds pad after
the end token.

Block: x + proj(attention(ln1(x))), then x + mlp(ln2(x)), mlp = Linear(d, ff·d), GELU (exact), Linear(ff·d,
d), dropout; attention with biases on key / query / value / proj, scores / √(d/heads), causal.

Decoding runs one position at a time with a key/value cache (``start`` / ``step``): each step writes one row
per block into the cache's preallocated buffers, so a motion of n codes costs n + 1 positions instead of the (n + 1)(n + 2)/2 the
release's loop computes (it re-runs the whole prefix for every new code). Because the model is causal the
cached logits equal the full forward pass's (tested).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class GPTConfig:
    n_codes: int = 512  # motion codes; id n_codes is the end token, n_codes + 1 the pad (inputs only)
    dim_text: int = 512  # text feature size (CLIP ViT-B/32: 512)
    d_model: int = 1024
    n_head: int = 16
    n_layers: int = 9  # blocks in trans_base and again in trans_head (2·n_layers in all)
    block_size: int = 51  # positions: the text + at most 50 codes
    ff_rate: int = 4
    dropout: float = 0.1

    @classmethod
    def paper(cls, dataset: str = "t2m") -> GPTConfig:
        """``VQTransformer_corruption05`` (embed 1024, 9 + 9 layers, 16 heads, block 51)."""
        if dataset not in ("t2m", "kit"):
            raise ValueError(f"dataset must be 't2m' or 'kit'; got {dataset!r}")
        return cls()

    @classmethod
    def demo(cls, dataset: str = "t2m", dim_text: int = 128) -> GPTConfig:
        return cls(n_codes=256, dim_text=dim_text, d_model=128, n_head=4, n_layers=2)

    @property
    def end(self) -> int:
        return self.n_codes

    @property
    def pad(self) -> int:
        return self.n_codes + 1

    @property
    def max_tokens(self) -> int:
        """Codes a motion can have: every position but the text's."""
        return self.block_size - 1


def sinusoid_table(n_position: int, d: int) -> torch.Tensor:
    """(n_position, 1, d): [sin(p·ω_i), cos(p·ω_i)] interleaved, ω_i = 10000^(−2i/d) (computed in float32)."""
    if d % 2:
        raise ValueError(f"the sinusoidal table needs an even width, got {d}")
    pos = torch.arange(n_position).float()[:, None]
    omega = torch.exp(torch.arange(0, d, 2, dtype=torch.float) * -(math.log(10000.0) / d))
    table = torch.zeros(n_position, d)
    table[:, 0::2] = torch.sin(pos * omega)
    table[:, 1::2] = torch.cos(pos * omega)
    return table[:, None, :]


class SinusoidTable(nn.Module):
    def __init__(self, n_position: int, d: int):
        super().__init__()
        self.embed = nn.Parameter(sinusoid_table(n_position, d), requires_grad=False)

    def rows(self, start: int, n: int) -> torch.Tensor:
        if start + n > self.embed.shape[0]:
            raise ValueError(f"position {start + n - 1} is past this model's {self.embed.shape[0]} positions")
        return self.embed[start:start + n, 0]


class CausalSelfAttention(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        d = cfg.d_model
        self.key, self.query, self.value, self.proj = (nn.Linear(d, d) for _ in range(4))
        self.attn_drop = nn.Dropout(cfg.dropout)
        self.resid_drop = nn.Dropout(cfg.dropout)
        # kept for the release's state_dict only: the causal mask is built where it is needed
        self.register_buffer("mask", torch.tril(torch.ones(cfg.block_size, cfg.block_size))
                             .view(1, 1, cfg.block_size, cfg.block_size))
        self.n_head = cfg.n_head

    def _heads(self, x: torch.Tensor, w: nn.Linear) -> torch.Tensor:
        b, t, d = x.shape
        return w(x).view(b, t, self.n_head, d // self.n_head).transpose(1, 2)

    def _out(self, y: torch.Tensor) -> torch.Tensor:
        b, h, t, k = y.shape
        return self.resid_drop(self.proj(y.transpose(1, 2).reshape(b, t, h * k)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q, k, v = self._heads(x, self.query), self._heads(x, self.key), self._heads(x, self.value)
        y = F.scaled_dot_product_attention(q, k, v, is_causal=True,
                                           dropout_p=self.attn_drop.p if self.training else 0.0)
        return self._out(y)

    def step(self, x: torch.Tensor, cache: list[torch.Tensor] | None, t: int) -> tuple[torch.Tensor, list]:
        """One new position ``t`` per row (B, 1, d). The cache [k, v] holds (B, H, block_size, dk) buffers
        allocated at the first step and filled in place (no copy of the earlier positions per step)."""
        k, v = self._heads(x, self.key), self._heads(x, self.value)
        if cache is None:
            b, h, _, dk = k.shape
            n = self.mask.shape[-1]
            cache = [k.new_empty(b, h, n, dk), v.new_empty(b, h, n, dk)]
        cache[0][:, :, t] = k[:, :, 0]
        cache[1][:, :, t] = v[:, :, 0]
        y = F.scaled_dot_product_attention(self._heads(x, self.query), cache[0][:, :, : t + 1],
                                           cache[1][:, :, : t + 1])  # every cached position is earlier
        return self._out(y), cache


class Block(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.ln1 = nn.LayerNorm(cfg.d_model)
        self.ln2 = nn.LayerNorm(cfg.d_model)
        self.attn = CausalSelfAttention(cfg)
        self.mlp = nn.Sequential(nn.Linear(cfg.d_model, cfg.ff_rate * cfg.d_model), nn.GELU(),
                                 nn.Linear(cfg.ff_rate * cfg.d_model, cfg.d_model), nn.Dropout(cfg.dropout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln1(x))
        return x + self.mlp(self.ln2(x))

    def step(self, x, cache, t: int):
        a, cache = self.attn.step(self.ln1(x), cache, t)
        x = x + a
        return x + self.mlp(self.ln2(x)), cache


def _init(module: nn.Module) -> None:
    """The release's initialisation: N(0, 0.02) weights, zero biases, unit LayerNorms."""
    if isinstance(module, (nn.Linear, nn.Embedding)):
        nn.init.normal_(module.weight, 0.0, 0.02)
        if isinstance(module, nn.Linear) and module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


class TransBase(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.tok_emb = nn.Embedding(cfg.n_codes + 2, cfg.d_model)
        self.cond_emb = nn.Linear(cfg.dim_text, cfg.d_model)
        self.pos_embedding = nn.Embedding(cfg.block_size, cfg.d_model)  # unused (release state_dict)
        self.blocks = nn.Sequential(*[Block(cfg) for _ in range(cfg.n_layers)])
        self.pos_embed = SinusoidTable(cfg.block_size, cfg.d_model)
        self.apply(_init)

    def embed(self, ids: torch.Tensor | None, text: torch.Tensor) -> torch.Tensor:
        """Positions 0…t of (text, codes ids (B, t)) → (B, t + 1, d), the table added."""
        x = self.cond_emb(text)[:, None]
        if ids is not None and ids.shape[1]:
            x = torch.cat([x, self.tok_emb(ids)], 1)
        return x + self.pos_embed.rows(0, x.shape[1])


class TransHead(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.blocks = nn.Sequential(*[Block(cfg) for _ in range(cfg.n_layers)])
        self.ln_f = nn.LayerNorm(cfg.d_model)
        self.head = nn.Linear(cfg.d_model, cfg.n_codes + 1, bias=False)
        self.apply(_init)


@dataclass
class GPTCache:
    """Decoding state: per block the keys/values of the positions fed so far (buffers of block_size
    positions, the first ``length`` filled)."""
    text: torch.Tensor  # (B, dim_text)
    layers: list = field(default_factory=list)
    length: int = 0

    def select(self, rows: torch.Tensor) -> GPTCache:
        return GPTCache(self.text.index_select(0, rows),
                        [[t.index_select(0, rows) for t in kv] for kv in self.layers], self.length)


@dataclass
class PrefixState:
    """The release's way of decoding: keep the codes and run the whole prefix again at every step."""
    text: torch.Tensor
    ids: torch.Tensor | None = None

    @property
    def length(self) -> int:
        return 0 if self.ids is None else self.ids.shape[1] + 1

    def select(self, rows: torch.Tensor) -> PrefixState:
        return PrefixState(self.text.index_select(0, rows), None if self.ids is None else self.ids.index_select(0, rows))


class TextToMotionGPT(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.cfg = cfg
        self.trans_base = TransBase(cfg)
        self.trans_head = TransHead(cfg)

    def _blocks(self):
        return [*self.trans_base.blocks, *self.trans_head.blocks]

    def forward(self, ids: torch.Tensor | None, text: torch.Tensor) -> torch.Tensor:
        """Teacher-forced logits (B, t + 1, n_codes + 1) for code ids (B, t) (None or t = 0: the text alone)
        and text features (B, dim_text)."""
        if ids is not None and ids.shape[1] + 1 > self.cfg.block_size:
            raise ValueError(f"{ids.shape[1]} codes: this model takes at most {self.cfg.max_tokens}")
        x = self.trans_base.embed(ids, text)
        for block in self._blocks():
            x = block(x)
        return self.trans_head.head(self.trans_head.ln_f(x))

    # one position at a time (worker.t2mgpt.sampling drives these)
    def start(self, text: torch.Tensor, cached: bool = True) -> GPTCache | PrefixState:
        return GPTCache(text) if cached else PrefixState(text)

    def step(self, ids: torch.Tensor | None, state: GPTCache | PrefixState) -> torch.Tensor:
        """Logits (B, n_codes + 1) of the next code after feeding ``ids`` (B,) (None at the first step: the
        text's position)."""
        if isinstance(state, PrefixState):
            if ids is not None:
                state.ids = ids[:, None] if state.ids is None else torch.cat([state.ids, ids[:, None]], 1)
            return self.forward(state.ids, state.text)[:, -1]
        t = state.length
        if t >= self.cfg.block_size:
            raise ValueError(f"position {t} is past this model's {self.cfg.block_size} positions")
        base = self.trans_base
        x = base.cond_emb(state.text)[:, None] if ids is None else base.tok_emb(ids)[:, None]
        x = x + base.pos_embed.rows(t, 1)
        caches = state.layers or [None] * len(self._blocks())
        new = []
        for block, cache in zip(self._blocks(), caches):
            x, kv = block.step(x, cache, t)
            new.append(kv)
        state.layers, state.length = new, t + 1
        return self.trans_head.head(self.trans_head.ln_f(x))[:, 0]
