"""The tokenizer decoder's inference path: the same function as ``VQDecoder`` (the official layers) with about
40 % fewer multiplications, for generation, where the decoder is most of text→motion's work.

Three exact rewrites (equal in real arithmetic; in float32 they differ from the layer-by-layer result by
rounding only, ~1e-6 relative, which tests/unit/tm2t/test_tm2t_vq_fast.py bounds against the official layers):

- The first convolution sees codebook vectors, so it is a table lookup: per tap k, ``E · W_kᵀ`` for every code,
  made once per set of weights; the layer becomes three gathers and two additions.
- The other kernel-3 convolutions use Winograd's F(4,3): each four outputs from six products of transformed
  inputs and filters instead of twelve (1.5 GEMM columns per output instead of 3).
- A nearest ×2 up-sampling followed by a kernel-3 convolution is the convolution's three taps applied once to
  the low-resolution input (one GEMM), then shifted and summed: output 2t = w0·x[t-1] + (w1+w2)·x[t], output
  2t+1 = (w0+w1)·x[t] + w2·x[t+1] (3 products per input column; the doubled input would cost 6).

Everything here is time-major (B, T, C), the GEMMs' natural layout, so no transposes; rows of different lengths
are exact as in ``vq.py``: every layer's output is zeroed past each row's own length. A channel count that is
not a multiple of 8 (the 263 pose features of the last two layers) is carried with zero channels up to the next
multiple and cut at the end: MKL ran (2940×1024)·(1024×789) at two thirds the rate of ·(1024×792).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .vq import ResBlock, VQTokenizer

LEAK = 0.2  # the decoder's LeakyReLU slope (official)


def _mask(x: torch.Tensor, lengths: torch.Tensor | None) -> torch.Tensor:
    """Zero the steps of (B, T, C) at or past each row's length."""
    if lengths is None or bool((lengths >= x.shape[1]).all()):
        return x
    keep = torch.arange(x.shape[1], device=x.device)[None, :] < lengths[:, None]
    return x * keep[:, :, None].to(x.dtype)


# Winograd F(4,3) (Lavin & Gray 2016, interpolation points 0, ±1, ±2, ∞): four outputs of a 3-tap filter
# from six products. Y = Aᵀ[(G·g) ⊙ (Bᵀ·d)] for an input tile d of six steps; G is applied to the weights once,
# Bᵀ and Aᵀ are written out as additions in WinogradConv.__call__:
#   Bᵀ = [[4, 0, -5, 0, 1, 0], [0, -4, -4, 1, 1, 0], [0, 4, -4, -1, 1, 0],
#         [0, -2, -1, 2, 1, 0], [0, 2, -1, -2, 1, 0], [0, 4, 0, -5, 0, 1]]
#   Aᵀ = [[1, 1, 1, 1, 1, 0], [0, 1, -1, 2, -2, 0], [0, 1, 1, 4, 4, 0], [0, 1, -1, 8, -8, 1]]
_G = torch.tensor([[1 / 4, 0, 0], [-1 / 6, -1 / 6, -1 / 6], [-1 / 6, 1 / 6, -1 / 6],
                   [1 / 24, 1 / 12, 1 / 6], [1 / 24, -1 / 12, 1 / 6], [0, 0, 1]], dtype=torch.float64)
TILE = 4  # outputs per tile
LANE = 8  # channel counts are padded to a multiple of this (see the module docstring)


def lane_width(n: int) -> int:
    return -(-n // LANE) * LANE


def _pad_to(w: torch.Tensor, rows: int, cols: int) -> torch.Tensor:
    """w (..., r, c) with zero rows and columns appended up to (rows, cols)."""
    return F.pad(w, (0, cols - w.shape[-1], 0, rows - w.shape[-2]))


def _padded_bias(conv: nn.Conv1d, c_out: int) -> torch.Tensor:
    return F.pad(conv.bias.detach(), (0, c_out - conv.out_channels))


class WinogradConv:
    """A kernel-3, stride-1, padding-1 Conv1d in F(4,3) form: the filters transformed once (made in float64,
    stored in the weights' dtype), six GEMMs of a quarter of the steps each (1.5 GEMM columns an output instead
    of 3). The input and output transforms are a few additions on strided views of the tiles, written in
    place: at 1024 channels they cost less than the GEMM columns they save."""

    def __init__(self, conv: nn.Conv1d, c_in: int | None = None, c_out: int | None = None):
        """``c_in``/``c_out``: the widths the channels are carried at (zero channels past the conv's own)."""
        w = conv.weight.detach().double()  # (C_out, C_in, 3)
        c_in, c_out = c_in or w.shape[1], c_out or w.shape[0]
        filters = torch.einsum("jk,ock->jco", _G, w).to(conv.weight.dtype)  # (6, C_in, C_out)
        self.filters = _pad_to(filters, c_in, c_out).contiguous()
        self.bias = _padded_bias(conv, c_out)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """Time-major x (B, T, C_in) → (B, T, C_out)."""
        b, t, c = x.shape
        p = -(-t // TILE)
        xp = F.pad(x, (0, 0, 1, TILE * p - t + 1))  # the padding, plus the last tile's missing steps
        d = [xp[:, j: j + TILE * p: TILE] for j in range(TILE + 2)]  # tile inputs d0..d5, each (B, P, C_in)
        v = x.new_empty(TILE + 2, b, p, c)  # Bᵀ·d, row by row
        torch.add(d[4], d[0], alpha=4, out=v[0]).add_(d[2], alpha=-5)
        t1, t2 = torch.add(d[4], d[2], alpha=-4), torch.add(d[3], d[1], alpha=-4)
        torch.add(t1, t2, out=v[1]), torch.sub(t1, t2, out=v[2])
        t3, t4 = torch.sub(d[4], d[2]), torch.sub(d[3], d[1])
        torch.add(t3, t4, alpha=2, out=v[3]), torch.add(t3, t4, alpha=-2, out=v[4])
        torch.add(d[5], d[1], alpha=4, out=v[5]).add_(d[3], alpha=-5)
        m = torch.bmm(v.view(TILE + 2, b * p, c), self.filters).view(TILE + 2, b, p, -1)
        m[1] += self.bias  # Aᵀ's column 1 is all ones: the bias reaches each output once
        y = x.new_empty(b, p, TILE, m.shape[-1])  # Aᵀ·m, written into the interleaved output
        s12, d12, s34, d34 = m[1] + m[2], m[1] - m[2], m[3] + m[4], m[3] - m[4]
        torch.add(m[0], s12, out=y[:, :, 0]).add_(s34)
        torch.add(d12, d34, alpha=2, out=y[:, :, 1])
        torch.add(s12, s34, alpha=4, out=y[:, :, 2])
        torch.add(d12, d34, alpha=8, out=y[:, :, 3]).add_(m[5])
        out = y.view(b, TILE * p, -1)
        return out if TILE * p == t else out[:, :t]


def upsample_taps(conv: nn.Conv1d, c_in: int | None = None, c_out: int | None = None) -> torch.Tensor:
    """The three taps of a kernel-3 convolution side by side: (C_in, 3·C_out), one GEMM for all of them; with
    ``c_in``/``c_out`` each tap is padded with zeros to (c_in, c_out)."""
    c_out_conv, c_in_conv, _ = conv.weight.shape
    return torch.cat([_pad_to(conv.weight[..., k].t(), c_in or c_in_conv, c_out or c_out_conv)
                      for k in range(3)], 1).contiguous()


def upsample_conv3(x: torch.Tensor, taps: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """conv(Upsample(×2, nearest)(x)) for a kernel-3/padding-1 convolution, time-major: (B, T, C_in) →
    (B, 2T, C_out). a, u, d = the taps w0, w1, w2 applied to x; output 2t = a[t-1] + u[t] + d[t], output
    2t+1 = a[t] + u[t] + d[t+1] (zero outside the input, as the padding of the doubled input)."""
    b, t, _ = x.shape
    a, u, d = (x @ taps).chunk(3, -1)
    a_prev = F.pad(a, (0, 0, 1, 0))[:, :t]
    d_next = F.pad(d, (0, 0, 0, 1))[:, 1:]
    return (torch.stack([a_prev + d, a + d_next], 2) + (u + bias)[:, :, None]).view(b, 2 * t, -1)


class FastDecoder:
    """``VQDecoder``'s layers in the forms above, made from one set of weights. ``for_tokenizer`` keeps one per
    tokenizer and makes it again when any weight changed (training, load_state_dict)."""

    def __init__(self, vq: VQTokenizer):
        layers = list(vq.vq_decoder.main)
        codes = vq.quantizer.embedding.weight
        self.codes = codes
        self.steps: list[tuple] = []
        self.dim = vq.cfg.dim_pose  # the output's channels; the last layers carry them at lane_width(dim)
        i, width = 0, vq.cfg.dim_code  # width: the channels the running tensor is carried at
        first = layers[0]
        if isinstance(first, nn.Conv1d):  # an input convolution (dim_code != hidden): a lookup
            self.steps.append(("lookup", _code_taps(codes, first), first.bias))
            i, width = 1, first.out_channels
        elif isinstance(first, ResBlock):  # the first block's first convolution: a lookup
            conv = first.model[0]
            self.steps.append(("block_lookup", _code_taps(codes, conv), conv.bias,
                               WinogradConv(first.model[2], width, width)))
            i = 1
        while i < len(layers):
            layer = layers[i]
            if isinstance(layer, ResBlock):
                c1, c2 = layer.model[0], layer.model[2]
                self.steps.append(("block", WinogradConv(c1, width, width), WinogradConv(c2, width, width)))
            elif isinstance(layer, nn.Upsample):  # with the convolution after it
                conv = layers[i + 1]
                c_out = lane_width(conv.out_channels)
                self.steps.append(("upsample", upsample_taps(conv, width, c_out), _padded_bias(conv, c_out)))
                i, width = i + 1, c_out
            elif isinstance(layer, nn.Conv1d):
                c_out = lane_width(layer.out_channels)
                self.steps.append(("conv", WinogradConv(layer, width, c_out)))
                width = c_out
            elif isinstance(layer, nn.LeakyReLU):
                self.steps.append(("leaky",))
            else:
                raise TypeError(f"no fast form for decoder layer {layer!r}")
            i += 1

    @staticmethod
    def for_tokenizer(vq: VQTokenizer) -> FastDecoder:
        key = tuple((p.data_ptr(), p._version) for p in vq.parameters())
        cached = getattr(vq, "_fast_decoder", None)
        if cached is None or cached[0] != key:
            with torch.no_grad():
                cached = (key, FastDecoder(vq))
            object.__setattr__(vq, "_fast_decoder", cached)  # not a submodule, not in the state_dict
        return cached[1]

    @torch.no_grad()
    def __call__(self, ids: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Token ids (B, N) → normalised features (B, N · 2**n_down, dim_pose), as ``VQDecoder`` on their codebook
        vectors; ``lengths`` in tokens."""
        x = None
        for step in self.steps:
            kind = step[0]
            if kind in ("lookup", "block_lookup"):
                h = _mask(_lookup_conv(ids, lengths, step[1], step[2]), lengths)
                if kind == "lookup":
                    x = h
                else:  # a residual block on the codebook vectors themselves
                    z = _mask(self.codes[ids], lengths)
                    x = z + _mask(step[3](F.leaky_relu_(h, LEAK)), lengths)
            elif kind == "block":
                h = _mask(F.leaky_relu_(step[1](x), LEAK), lengths)
                x = x + _mask(step[2](h), lengths)
            elif kind == "upsample":
                lengths = None if lengths is None else lengths * 2
                x = _mask(upsample_conv3(x, step[1], step[2]), lengths)
            elif kind == "conv":
                x = _mask(step[1](x), lengths)
            else:  # leaky: in place, a zero stays zero
                x = F.leaky_relu_(x, LEAK)
        return x if x.shape[-1] == self.dim else x[..., : self.dim]


def _code_taps(codes: torch.Tensor, conv: nn.Conv1d) -> torch.Tensor:
    """(3, n_codes + 1, C_out): each tap of ``conv`` applied to every codebook vector, plus a zero row that
    stands for the zero padding and the steps past a row's end."""
    taps = torch.einsum("nc,ock->kno", codes, conv.weight)
    return torch.cat([taps, taps.new_zeros(3, 1, taps.shape[-1])], 1).contiguous()


def _lookup_conv(ids: torch.Tensor, lengths: torch.Tensor | None, taps: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """A kernel-3 convolution of the codebook vectors of ``ids`` (B, N) from the tap tables: (B, N, C_out)."""
    zero = taps.shape[1] - 1
    if lengths is not None:
        past = torch.arange(ids.shape[1], device=ids.device)[None, :] >= lengths[:, None]
        ids = ids.masked_fill(past, zero)
    padded = F.pad(ids, (1, 1), value=zero)
    return taps[0][padded[:, :-2]] + taps[1][padded[:, 1:-1]] + taps[2][padded[:, 2:]] + bias
