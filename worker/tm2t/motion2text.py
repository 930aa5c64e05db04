"""TM2T motion→text: a post-LN encoder–decoder transformer from motion tokens to words.

The official ``TransformerV2`` (jadore801120-style with TM2T's differences, see
``docs/tm2t-reference.md`` §4): embeddings × √d_model plus a sinusoidal table that is a persistent
buffer (``*.position_enc.positional_encoding``), no dropout after it and no final LayerNorm; attention
projections with biases; LayerNorm eps 1e-6 after each residual; the output projection tied to the decoder's
word embedding (both keys are in the state_dict). Masks as the official code: the source mask hides motion pad
tokens only (sos/eos are attended), the target mask hides text pads and the future.

The decoder also runs one token at a time with a key/value cache: the encoder memory is projected to keys and
values once, and each step adds one row to the self-attention cache, so a caption of n words costs n decoder
rows instead of n(n+1)/2. Because the model is causal and post-LN, the cached step gives the same logits as
re-decoding the whole prefix (the official translator's way), which ``PrefixState`` keeps for comparison.

The building blocks here (attention, layers, decoder, caches) are shared with text2motion_transformer.py.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

TEXT_SOS, TEXT_EOS, TEXT_UNK = 0, 1, 2  # fixed rows of the official vocabulary; pad is len(vocabulary)


@dataclass(frozen=True)
class MotionToTextConfig:
    n_codes: int = 1024  # motion codebook size; source vocabulary = codes + sos, eos, pad
    n_words: int = 4199  # text vocabulary size (sos 0, eos 1, unk 2, …); its pad id is n_words
    d_model: int = 512
    d_inner: int = 2048
    n_head: int = 8
    n_enc_layers: int = 4
    n_dec_layers: int = 4
    dropout: float = 0.1
    n_src_position: int = 100  # motion tokens incl. sos/eos
    n_trg_position: int = 50  # words incl. sos/eos

    @classmethod
    def paper(cls, dataset: str = "t2m") -> MotionToTextConfig:
        """M2T_EL4_DL4_NH8_PS (HumanML3D) or M2T_EL3_DL3_NH8_PS (KIT-ML)."""
        layers = {"t2m": 4, "kit": 3}[dataset]
        return cls(n_enc_layers=layers, n_dec_layers=layers)

    @classmethod
    def demo(cls, dataset: str = "t2m", n_words: int = 4199) -> MotionToTextConfig:
        return cls(n_codes=256, n_words=n_words, d_model=128, d_inner=256, n_head=4, n_enc_layers=2,
                   n_dec_layers=2)

    @property
    def src_vocab(self) -> int:
        return self.n_codes + 3

    @property
    def src_pad(self) -> int:
        return self.n_codes + 2

    @property
    def trg_vocab(self) -> int:
        return self.n_words + 1

    @property
    def trg_pad(self) -> int:
        return self.n_words


# --- building blocks ------------------------------------------------------------------------------------

def sinusoid_table(n_position: int, d: int) -> torch.Tensor:
    """pe[p, 2i] = sin(p / 10000^(2i/d)), pe[p, 2i+1] = cos(p / 10000^(2i/d))."""
    pos = np.arange(n_position)[:, None]
    angle = pos / np.power(10000, 2 * (np.arange(d) // 2) / d)[None, :]
    angle[:, 0::2] = np.sin(angle[:, 0::2])
    angle[:, 1::2] = np.cos(angle[:, 1::2])
    return torch.tensor(angle, dtype=torch.float32)


class PositionalEncoding(nn.Module):
    def __init__(self, d: int, n_position: int):
        super().__init__()
        self.register_buffer("positional_encoding", sinusoid_table(n_position, d))  # persistent: official key

    def forward(self, x: torch.Tensor, start: int = 0) -> torch.Tensor:
        n = x.shape[1]
        if start + n > self.positional_encoding.shape[0]:
            raise ValueError(f"sequence of {start + n} positions; this model has {self.positional_encoding.shape[0]}")
        return x + self.positional_encoding[start:start + n]


def scaled_dot_product(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None,
                       dropout: nn.Dropout) -> torch.Tensor:
    """The official attention, step for step: softmax((q/√d_k)·kᵀ) with masked keys at -inf (the official -1e9
    gives the same weights: no row here is ever fully masked), dropout on the weights, times v. Written out
    rather than ``F.scaled_dot_product_attention``: that kernel is tiled for long sequences, and on decoding's
    one or two query positions it took 2–3.5× as long on CPU (a fifth of a beam search's time)."""
    scores = torch.matmul(q / q.shape[-1] ** 0.5, k.transpose(-2, -1))
    if mask is not None:
        scores = scores.masked_fill(~mask, float("-inf"))
    return torch.matmul(dropout(F.softmax(scores, dim=-1)), v)


class MultiHeadAttention(nn.Module):
    def __init__(self, d_model: int, n_head: int, dropout: float):
        super().__init__()
        self.n_head, self.d_k = n_head, d_model // n_head
        self.w_qs = nn.Linear(d_model, d_model)
        self.w_ks = nn.Linear(d_model, d_model)
        self.w_vs = nn.Linear(d_model, d_model)
        self.fc = nn.Linear(d_model, d_model)
        self.dropout = nn.Dropout(dropout)
        self.layer_norm = nn.LayerNorm(d_model, eps=1e-6)

    def heads(self, x: torch.Tensor, w: nn.Linear) -> torch.Tensor:
        """(B, L, d) → (B, H, L, d_k)."""
        return w(x).view(x.shape[0], x.shape[1], self.n_head, self.d_k).transpose(1, 2)

    def project_kv(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.heads(x, self.w_ks), self.heads(x, self.w_vs)

    def attend(self, x: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor | None,
               group: int = 1) -> torch.Tensor:
        """Queries from x (B·group, L, d) over keys/values (B, H, S, d_k); ``group`` rows of x share one row
        of k/v (the beams of one clip), taking turns as extra query positions. Returns LN(x + fc(·))."""
        b, length, d = x.shape
        q = self.heads(x, self.w_qs)  # (B·g, H, L, d_k)
        if group > 1:
            q = q.view(b // group, group, self.n_head, length, self.d_k).transpose(1, 2)
            q = q.reshape(b // group, self.n_head, group * length, self.d_k)
        out = scaled_dot_product(q, k, v, None if mask is None else mask.bool(), self.dropout)
        if group > 1:
            out = out.view(b // group, self.n_head, group, length, self.d_k).transpose(1, 2)
        out = out.reshape(b, self.n_head, length, self.d_k).transpose(1, 2).reshape(b, length, d)
        return self.layer_norm(self.dropout(self.fc(out)) + x)

    def forward(self, q: torch.Tensor, kv: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """mask: (B, 1 or L_q, L_k), 0 where attention is not allowed."""
        k, v = self.project_kv(kv)
        return self.attend(q, k, v, None if mask is None else mask.unsqueeze(1))


class PositionwiseFeedForward(nn.Module):
    def __init__(self, d_model: int, d_inner: int, dropout: float):
        super().__init__()
        self.w_1 = nn.Linear(d_model, d_inner)
        self.w_2 = nn.Linear(d_inner, d_model)
        self.layer_norm = nn.LayerNorm(d_model, eps=1e-6)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layer_norm(self.dropout(self.w_2(F.relu(self.w_1(x)))) + x)


class EncoderLayer(nn.Module):
    def __init__(self, d_model: int, d_inner: int, n_head: int, dropout: float):
        super().__init__()
        self.slf_attn = MultiHeadAttention(d_model, n_head, dropout)
        self.pos_ffn = PositionwiseFeedForward(d_model, d_inner, dropout)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.pos_ffn(self.slf_attn(x, x, mask))


class DecoderLayer(nn.Module):
    def __init__(self, d_model: int, d_inner: int, n_head: int, dropout: float):
        super().__init__()
        self.slf_attn = MultiHeadAttention(d_model, n_head, dropout)
        self.enc_attn = MultiHeadAttention(d_model, n_head, dropout)
        self.pos_ffn = PositionwiseFeedForward(d_model, d_inner, dropout)

    def forward(self, x, trg_mask, memory, src_mask):
        return self.pos_ffn(self.enc_attn(self.slf_attn(x, x, trg_mask), memory, src_mask))


def pad_mask(seq: torch.Tensor, pad: int) -> torch.Tensor:
    """(B, L) → (B, 1, L): True where seq is not pad."""
    return (seq != pad).unsqueeze(-2)


def subsequent_mask(seq: torch.Tensor) -> torch.Tensor:
    """(B, L) → (1, L, L) lower-triangular."""
    n = seq.shape[1]
    return torch.tril(torch.ones(1, n, n, dtype=torch.bool, device=seq.device))


@dataclass
class KVCache:
    """Decoder state for one-token steps. ``mem`` holds, per layer, the encoder memory projected to enc-attn
    keys/values (B_mem, H, S, d_k) once; ``slf`` the self-attention keys/values of the tokens fed so far, in
    buffers (B_mem·group, H, capacity, d_k) whose first ``length`` positions are filled, so a step writes one
    position instead of concatenating the whole cache again. ``group`` decoder rows (beams) share one memory
    row. ``spare`` holds a second set of buffers: ``select`` gathers the kept rows into them and hands both sets
    on to the state it returns (no new allocation per step), so a state must not be stepped once selected from."""
    mem: list[tuple[torch.Tensor, torch.Tensor]]
    src_mask: torch.Tensor  # (B_mem, 1, 1, S)
    group: int = 1
    slf: list[tuple[torch.Tensor, torch.Tensor]] | None = field(default_factory=list)
    length: int = 0
    spare: list[tuple[torch.Tensor, torch.Tensor]] = field(default_factory=list)

    def reserve(self, rows: int, n_head: int, d_k: int, like: torch.Tensor) -> None:
        """Make room for one more position in every layer's buffers (doubling the capacity when full)."""
        if self.slf is None:
            raise RuntimeError("this decoding state was handed on by select(); step the state select() returned")
        if not self.slf:
            self.slf = [(like.new_empty(rows, n_head, 32, d_k), like.new_empty(rows, n_head, 32, d_k))
                        for _ in self.mem]
            self.spare = []
        elif self.length == self.slf[0][0].shape[2]:
            self.slf = [(_grown(k, self.length), _grown(v, self.length)) for k, v in self.slf]
            self.spare = []

    def select(self, rows: torch.Tensor, memory_rows: torch.Tensor | None = None, group: int | None = None):
        """Keep/reorder decoder ``rows``. With one decoder row per memory row the memory rows follow; otherwise
        ``memory_rows`` says which memory rows stay (None: all; beam search drops finished clips) and ``group`` sets the
        new decoder rows per memory row (beam search widens 1 → beam after its first step)."""
        if self.slf is None:
            raise RuntimeError("this decoding state was already handed on by select()")
        mem, mask = self.mem, self.src_mask
        if memory_rows is None and self.group == 1 and group in (None, 1):
            memory_rows = rows
        if memory_rows is not None:
            mem = [(k.index_select(0, memory_rows), v.index_select(0, memory_rows)) for k, v in mem]
            mask = mask.index_select(0, memory_rows)
        t = self.length
        if memory_rows is None and group in (None, self.group) and self.slf and len(rows) == len(self.slf[0][0]):
            # Beam search's usual step: every decoder row stays, some take another beam's history. Only the
            # rows whose source differs are copied, in place (the gather reads all sources before writing).
            moved = (rows != torch.arange(len(rows), device=rows.device)).nonzero()[:, 0]
            if len(moved):
                src = rows[moved]
                for k, v in self.slf:
                    k[moved, :, :t] = k[src, :, :t]
                    v[moved, :, :t] = v[src, :, :t]
            slf, self.slf = self.slf, None  # its buffers now belong to the new state
            return KVCache(mem, mask, self.group, slf, t, self.spare)
        slf, spare = [], []
        for i, (k, v) in enumerate(self.slf):
            if self.spare and self.spare[i][0].shape[0] >= len(rows):
                dk, dv = (b[: len(rows)] for b in self.spare[i])
            else:
                dk, dv = k.new_empty((len(rows), *k.shape[1:])), v.new_empty((len(rows), *v.shape[1:]))
            # gathered whole, then copied in: index_select into the strided view itself is an element-wise loop
            dk[:, :, :t] = k[:, :, :t].index_select(0, rows)
            dv[:, :, :t] = v[:, :, :t].index_select(0, rows)
            slf.append((dk, dv))
            spare.append((k, v))
        self.slf = None  # its buffers now belong to the new state
        return KVCache(mem, mask, self.group if group is None else group, slf, t, spare)


def _grown(buf: torch.Tensor, filled: int) -> torch.Tensor:
    out = buf.new_empty(buf.shape[0], buf.shape[1], 2 * buf.shape[2], buf.shape[3])
    out[:, :, :filled] = buf[:, :, :filled]
    return out


@dataclass
class PrefixState:
    """The official translator's decoding: keep the token prefix and re-decode all of it at every step (the
    encoder memory re-projected each time). Gives the same logits as KVCache; kept for tests and the bench."""
    memory: torch.Tensor  # (B_mem, S, d)
    src_mask: torch.Tensor  # (B_mem, 1, S)
    group: int = 1
    prefix: torch.Tensor | None = None  # (B_mem·group, t)

    @property
    def length(self) -> int:
        return 0 if self.prefix is None else self.prefix.shape[1]

    def select(self, rows: torch.Tensor, memory_rows: torch.Tensor | None = None, group: int | None = None):
        """As KVCache.select."""
        memory, mask = self.memory, self.src_mask
        if memory_rows is None and self.group == 1 and group in (None, 1):
            memory_rows = rows
        if memory_rows is not None:
            memory, mask = memory.index_select(0, memory_rows), mask.index_select(0, memory_rows)
        prefix = None if self.prefix is None else self.prefix.index_select(0, rows)
        return PrefixState(memory, mask, self.group if group is None else group, prefix)


class Decoder(nn.Module):
    def __init__(self, n_vocab: int, pad: int, d_model: int, d_inner: int, n_head: int, n_layers: int,
                 n_position: int, dropout: float):
        super().__init__()
        self.d_model = d_model
        self.trg_word_emb = nn.Embedding(n_vocab, d_model, padding_idx=pad)
        self.position_enc = PositionalEncoding(d_model, n_position)
        self.layer_stack = nn.ModuleList(
            [DecoderLayer(d_model, d_inner, n_head, dropout) for _ in range(n_layers)])

    def embed(self, tokens: torch.Tensor, start: int = 0) -> torch.Tensor:
        return self.position_enc(self.trg_word_emb(tokens) * self.d_model ** 0.5, start)

    def forward(self, trg, trg_mask, memory, src_mask):
        x = self.embed(trg)
        for layer in self.layer_stack:
            x = layer(x, trg_mask, memory, src_mask)
        return x

    def start(self, memory: torch.Tensor, src_mask: torch.Tensor, cached: bool = True) -> KVCache | PrefixState:
        """Decoding state for encoder memory (B, S, d) and src_mask (B, 1, S): with ``cached`` the memory is
        projected to every layer's keys/values once."""
        if not cached:
            return PrefixState(memory, src_mask)
        # contiguous (B, H, S, d_k): as strided head views of (B, S, d) every step's attention would copy them
        mem = [tuple(t.contiguous() for t in layer.enc_attn.project_kv(memory)) for layer in self.layer_stack]
        return KVCache(mem, src_mask.unsqueeze(1))

    def step(self, tokens: torch.Tensor, state: KVCache | PrefixState) -> torch.Tensor:
        """Feed one token per row (B,) at position state.length; updates the state; returns (B, d)."""
        if isinstance(state, PrefixState):
            return self._step_uncached(tokens, state)
        cache, t = state, state.length
        x = self.embed(tokens[:, None], t)
        first = self.layer_stack[0].slf_attn
        cache.reserve(x.shape[0], first.n_head, first.d_k, x)
        for i, layer in enumerate(self.layer_stack):
            kbuf, vbuf = cache.slf[i]
            kbuf[:, :, t: t + 1], vbuf[:, :, t: t + 1] = layer.slf_attn.project_kv(x)
            # every cached position is a real earlier token: no mask
            x = layer.slf_attn.attend(x, kbuf[:, :, : t + 1], vbuf[:, :, : t + 1], None)
            mk, mv = cache.mem[i]
            x = layer.enc_attn.attend(x, mk, mv, cache.src_mask, cache.group)
            x = layer.pos_ffn(x)
        cache.length = t + 1
        return x[:, 0]

    def _step_uncached(self, tokens: torch.Tensor, state: PrefixState) -> torch.Tensor:
        """The official way: append the token and run the decoder over the whole prefix."""
        state.prefix = tokens[:, None] if state.prefix is None else torch.cat([state.prefix, tokens[:, None]], 1)
        memory = state.memory.repeat_interleave(state.group, 0)
        src_mask = state.src_mask.repeat_interleave(state.group, 0)
        # the translator masks only the future: the prefix never holds a pad token
        return self.forward(state.prefix, subsequent_mask(state.prefix), memory, src_mask)[:, -1]


def init_xavier(model: nn.Module) -> None:
    """The official initialisation: xavier-uniform for every matrix (embeddings included)."""
    for p in model.parameters():
        if p.dim() > 1:
            nn.init.xavier_uniform_(p)


# --- the model ------------------------------------------------------------------------------------------

class Encoder(nn.Module):
    def __init__(self, cfg: MotionToTextConfig):
        super().__init__()
        self.d_model = cfg.d_model
        self.src_word_emb = nn.Embedding(cfg.src_vocab, cfg.d_model, padding_idx=cfg.src_pad)
        self.position_enc = PositionalEncoding(cfg.d_model, cfg.n_src_position)
        self.layer_stack = nn.ModuleList([EncoderLayer(cfg.d_model, cfg.d_inner, cfg.n_head, cfg.dropout)
                                          for _ in range(cfg.n_enc_layers)])

    def forward(self, src: torch.Tensor, src_mask: torch.Tensor) -> torch.Tensor:
        x = self.position_enc(self.src_word_emb(src) * self.d_model ** 0.5)
        for layer in self.layer_stack:
            x = layer(x, src_mask)
        return x


class MotionToText(nn.Module):
    def __init__(self, cfg: MotionToTextConfig):
        super().__init__()
        self.cfg = cfg
        self.encoder = Encoder(cfg)
        self.decoder = Decoder(cfg.trg_vocab, cfg.trg_pad, cfg.d_model, cfg.d_inner, cfg.n_head, cfg.n_dec_layers,
                               cfg.n_trg_position, cfg.dropout)
        self.trg_word_prj = nn.Linear(cfg.d_model, cfg.trg_vocab, bias=False)
        init_xavier(self)
        self.trg_word_prj.weight = self.decoder.trg_word_emb.weight

    def forward(self, src: torch.Tensor, trg: torch.Tensor) -> torch.Tensor:
        """Teacher-forced logits (B, L_trg, trg_vocab) for motion ids src (B, S) (sos … eos, pad) and word ids
        trg (B, L_trg) (sos …, pad)."""
        src_mask = pad_mask(src, self.cfg.src_pad)
        trg_mask = pad_mask(trg, self.cfg.trg_pad) & subsequent_mask(trg)
        return self.trg_word_prj(self.decoder(trg, trg_mask, self.encoder(src, src_mask), src_mask))

    # one-token decoding (decoding.py drives these)
    def start(self, src: torch.Tensor, cached: bool = True, encode_batch: int = 16) -> KVCache | PrefixState:
        """Decoding state for motion ids src (B, S). The encoder runs ``encode_batch`` rows at a time, each
        group cut to its own longest row: a big decoding batch of length-sorted clips then costs little more
        encoder work than small batches would (the memory past a row's end is masked, so it stays zero)."""
        src_mask = pad_mask(src, self.cfg.src_pad)
        ends = (src_mask[:, 0] * torch.arange(1, src.shape[1] + 1, device=src.device)).amax(-1)  # last real + 1
        memory = torch.zeros(*src.shape, self.cfg.d_model, device=src.device)
        for i in range(0, len(src), encode_batch):
            rows, width = slice(i, i + encode_batch), int(ends[i: i + encode_batch].max())
            memory[rows, :width] = self.encoder(src[rows, :width], src_mask[rows, :, :width])
        return self.decoder.start(memory, src_mask, cached)

    def step(self, tokens: torch.Tensor, state: KVCache | PrefixState) -> torch.Tensor:
        """Logits (B, trg_vocab) of the next word after feeding ``tokens`` (B,)."""
        return self.trg_word_prj(self.decoder.step(tokens, state))
