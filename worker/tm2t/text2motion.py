"""TM2T text→motion, the released model (T2M_Seq2Seq_NML1_Ear_SME0_N): a bidirectional-GRU text encoder
over word vectors and a GRU-cell decoder over motion tokens with "early" attention (the previous hidden
state attends the text before the token is fed), output projection tied to the token embedding.

Names follow the official ``Seq2SeqText2MotModel`` (``text_encoder``, ``motion_decoder_step``) so the released
weights load strictly (``docs/tm2t-reference.md`` §5.1; 16,953,856 parameters, 28 keys). The text
encoder sees the word vectors only: the official model has no POS input (no ``pos_emb`` key), although its
data loader hands it the one-hots too.

Two oddities of the official code shaped the released weights, so with ``official_quirks`` (the ``paper``
preset and every official checkpoint) they are kept:
- the backward GRU's outputs are time-reversed within each caption's length before they are concatenated
  with the forward ones (the official code flips outputs that PyTorch already aligns with time);
- its attention has no padding mask: padded steps of the text (zero vectors, so zero keys and the W_v bias
  as values) take part in the softmax during training.
Inference is a different matter for the second one: the official scripts generate one text at a time, so they
never see padding; ``start`` therefore always masks padded steps, which gives every row of a batch exactly
the result it would get alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence


@dataclass(frozen=True)
class TextToMotionConfig:
    n_codes: int = 1024  # motion codebook size; vocabulary = codes + sos, eos, pad
    dim_word: int = 300  # word vector size
    dim_txt_hid: int = 512  # text GRU size per direction
    dim_mot_hid: int = 1024  # motion GRU size
    n_mot_layers: int = 1
    official_quirks: bool = True  # see the module docstring

    @classmethod
    def paper(cls, dataset: str = "t2m") -> TextToMotionConfig:
        """T2M_Seq2Seq_NML1_Ear_SME0_N; KIT-ML uses the same sizes."""
        if dataset not in ("t2m", "kit"):
            raise ValueError(f"dataset must be 't2m' or 'kit'; got {dataset!r}")
        return cls()

    @classmethod
    def demo(cls, dataset: str = "t2m") -> TextToMotionConfig:
        return cls(n_codes=256, dim_txt_hid=128, dim_mot_hid=256, official_quirks=False)

    @property
    def vocab_size(self) -> int:
        return self.n_codes + 3


class TextEncoderBiGRU(nn.Module):
    def __init__(self, cfg: TextToMotionConfig):
        super().__init__()
        self.quirks = cfg.official_quirks
        self.input_emb = nn.Linear(cfg.dim_word, cfg.dim_txt_hid)
        self.gru = nn.GRU(cfg.dim_txt_hid, cfg.dim_txt_hid, batch_first=True, bidirectional=True)
        self.hidden = nn.Parameter(torch.randn(2, 1, cfg.dim_txt_hid))  # learned initial state

    def forward(self, word_embs: torch.Tensor, cap_lens: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """word_embs (B, L, dim_word), cap_lens (B,) incl. sos/eos → (outputs (B, max len, 2·hid) zero past
        each length, final state (B, 2·hid))."""
        b = word_embs.shape[0]
        lens = cap_lens.cpu()
        packed = pack_padded_sequence(self.input_emb(word_embs), lens, batch_first=True, enforce_sorted=False)
        seq, last = self.gru(packed, self.hidden.repeat(1, b, 1))
        seq = pad_packed_sequence(seq, batch_first=True)[0]
        if self.quirks:
            # Official quirk: the backward half is flipped within each caption's length.
            h = seq.shape[-1] // 2
            t = torch.arange(seq.shape[1])[None, :]
            src = torch.where(t < lens[:, None], lens[:, None] - 1 - t, t).to(seq.device)
            backward = seq[..., h:].gather(1, src[..., None].expand(-1, -1, h))
            seq = torch.cat([seq[..., :h], backward], -1)
        return seq, torch.cat([last[0], last[1]], -1)


class AttLayer(nn.Module):
    def __init__(self, query_dim: int, key_dim: int, value_dim: int):
        super().__init__()
        self.W_q = nn.Linear(query_dim, value_dim)
        self.W_k = nn.Linear(key_dim, value_dim, bias=False)
        self.W_v = nn.Linear(key_dim, value_dim)
        self.dim = value_dim

    def attend(self, query: torch.Tensor, keys: torch.Tensor, values: torch.Tensor,
               mask: torch.Tensor | None) -> torch.Tensor:
        """query (B, query_dim); keys/values = W_k/W_v of the text, projected once (B, L, value_dim)."""
        return self.attend_scores(torch.bmm(keys, self.W_q(query)[..., None])[..., 0], values, mask)

    def attend_scores(self, scores: torch.Tensor, values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """Attention output for the scores keys·W_q(query) (B, L)."""
        weights = scores / math.sqrt(self.dim)
        if mask is not None:
            weights = weights.masked_fill(~mask, float("-inf"))
        return torch.bmm(F.softmax(weights, dim=1)[:, None], values)[:, 0]


@dataclass
class GRUState:
    """Decoder state for one-token steps: per-layer hidden states and the text projected once (rows as the
    hidden states). The attention scores keys·W_q(h) are computed as (keys·W_q)·h + keys·b_q: ``query_keys``
    holds keys·W_q and ``key_bias`` keys·b_q, so no step multiplies its hidden state by W_q."""
    hidden: list[torch.Tensor]
    query_keys: torch.Tensor  # (B, L, query_dim)
    key_bias: torch.Tensor  # (B, L)
    values: torch.Tensor
    mask: torch.Tensor | None  # (B, L) True on real text steps

    def select(self, rows: torch.Tensor) -> GRUState:
        return GRUState([h.index_select(0, rows) for h in self.hidden], self.query_keys.index_select(0, rows),
                        self.key_bias.index_select(0, rows), self.values.index_select(0, rows),
                        None if self.mask is None else self.mask.index_select(0, rows))


class MotionEarlyAttDecoder(nn.Module):
    def __init__(self, cfg: TextToMotionConfig):
        super().__init__()
        hid, enc = cfg.dim_mot_hid, 2 * cfg.dim_txt_hid
        self.hidden_size = hid
        self.input_emb = nn.Embedding(cfg.vocab_size, hid)
        self.z2init = nn.Linear(enc, hid * cfg.n_mot_layers)
        self.gru = nn.ModuleList([nn.GRUCell(hid, hid) for _ in range(cfg.n_mot_layers)])
        self.att_layer = AttLayer(hid, enc, hid)
        self.att_linear = nn.Sequential(nn.Linear(2 * hid, hid), nn.LayerNorm(hid), nn.LeakyReLU(0.2, inplace=True))
        self.trg_word_prj = nn.Linear(hid, cfg.vocab_size, bias=False)
        self.trg_word_prj.weight = self.input_emb.weight

    def start(self, enc_seq: torch.Tensor, enc_last: torch.Tensor, mask: torch.Tensor | None) -> GRUState:
        hidden = list(self.z2init(enc_last).split(self.hidden_size, dim=-1))
        att = self.att_layer
        if mask is None or torch.is_grad_enabled():
            keys = att.W_k(enc_seq)
            return GRUState(hidden, keys @ att.W_q.weight, keys @ att.W_q.bias, att.W_v(enc_seq), mask)
        # Only the real text steps are projected (a batch of captions is ~40 % padding); the padded ones stay
        # zero, which the mask gives no weight (each real row gets exactly what the padded batch would give).
        real = enc_seq[mask]
        keys = att.W_k(real)
        query_keys = enc_seq.new_zeros(*mask.shape, att.W_q.weight.shape[1])
        key_bias, values = enc_seq.new_zeros(mask.shape), enc_seq.new_zeros(*mask.shape, att.dim)
        query_keys[mask], key_bias[mask], values[mask] = keys @ att.W_q.weight, keys @ att.W_q.bias, att.W_v(real)
        return GRUState(hidden, query_keys, key_bias, values, mask)

    def step(self, tokens: torch.Tensor, state: GRUState) -> torch.Tensor:
        """Feed tokens (B,); updates state.hidden; returns logits (B, vocab)."""
        scores = torch.baddbmm(state.key_bias[..., None], state.query_keys, state.hidden[-1][..., None])[..., 0]
        att = self.att_layer.attend_scores(scores, state.values, state.mask)
        linear, norm_act = self.att_linear[0], self.att_linear[1:]
        projection = None
        if torch.is_grad_enabled():
            h = linear(torch.cat([att, self.input_emb(tokens)], -1))
        else:  # the token half of the input layer is a lookup in a table made once per set of weights
            w_att, token_rows, projection = self._token_table()
            h = torch.addmm(token_rows[tokens], att, w_att)
        h = norm_act(h)
        for i, cell in enumerate(self.gru):
            h = state.hidden[i] = cell(h, state.hidden[i])
        if projection is None:
            return self.trg_word_prj(h)
        return F.linear(h, projection)[:, : self.input_emb.num_embeddings]

    def _token_table(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(W_att transposed, input_emb · W_tok + b) of att_linear's Linear split into its attention and token
        halves, and the output projection with zero rows up to a multiple of 8 (the 1027 tokens as 1032: MKL
        ran that GEMM 1.25× as fast, the same logits), kept until a weight changes (in place or replaced)."""
        linear, emb = self.att_linear[0], self.input_emb.weight
        key = tuple((p.data_ptr(), p._version) for p in (linear.weight, linear.bias, emb))
        if getattr(self, "_table_key", None) != key:
            hid = self.hidden_size
            with torch.inference_mode():
                self._table = (linear.weight[:, :hid].t().contiguous(),
                               torch.addmm(linear.bias, emb, linear.weight[:, hid:].t()),
                               F.pad(self.trg_word_prj.weight, (0, 0, 0, -emb.shape[0] % 8)))
            self._table_key = key
        return self._table


def length_mask(lens: torch.Tensor, n: int) -> torch.Tensor:
    return torch.arange(n, device=lens.device)[None, :] < lens[:, None]


class TextToMotion(nn.Module):
    def __init__(self, cfg: TextToMotionConfig):
        super().__init__()
        self.cfg = cfg
        self.text_encoder = TextEncoderBiGRU(cfg)
        self.motion_decoder_step = MotionEarlyAttDecoder(cfg)

    def forward(self, word_embs: torch.Tensor, cap_lens: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Teacher-forced logits (B, T, vocab) for input tokens (B, T) (sos, codes…)."""
        enc_seq, enc_last = self.text_encoder(word_embs, cap_lens)
        # With official quirks the training attention has no padding mask (see the module docstring).
        mask = None if self.cfg.official_quirks else length_mask(cap_lens.to(enc_seq.device), enc_seq.shape[1])
        state = self.motion_decoder_step.start(enc_seq, enc_last, mask)
        return torch.stack([self.motion_decoder_step.step(tokens[:, t], state) for t in range(tokens.shape[1])], 1)

    # one-token decoding (decoding.py drives these)
    def start(self, word_embs: torch.Tensor, cap_lens: torch.Tensor) -> GRUState:
        enc_seq, enc_last = self.text_encoder(word_embs, cap_lens)
        # Always masked here: the official scripts sample one text at a time (no padding at all), and the mask
        # gives each row of a batch exactly that result.
        return self.motion_decoder_step.start(enc_seq, enc_last,
                                              length_mask(cap_lens.to(enc_seq.device), enc_seq.shape[1]))

    def step(self, tokens: torch.Tensor, state: GRUState) -> torch.Tensor:
        return self.motion_decoder_step.step(tokens, state)
