"""The TM2T motion tokenizer: a 1D-convolutional VQ-VAE that turns normalised pose features into discrete
motion tokens (one per 4 frames) and back.

Parameter names follow the official ``VQEncoderV3`` / ``Quantizer`` / ``VQDecoderV3`` so that the released
``VQVAEV3_CB1024_CMT_H1024_NRES3`` weights load strictly (``docs/tm2t-reference.md`` §3):

    encoder   main.{0,3} Conv1d(k4,s2,p1), main.{1,4} LeakyReLU, main.{2,5} ResBlock   (12 keys)
    quantizer embedding.weight (n_codes, dim_code)                                   (1 key)
    decoder   main.{0,1,2} ResBlock, then per up-sampling [Upsample, Conv1d(k3), LeakyReLU], final Conv1d
                                                                                    (18 keys)

The encoder sees the features without their last 4 dims (foot contacts); the decoder predicts all of them
(contacts are just its last 4 channels). Inputs and outputs are (B, T, C); the convolutions are channels
first inside. Each nearest ×2 up-sampling and the convolution after it run as one polyphase step
(``upsample_conv``): the same result without convolving every column twice.

Batches of clips of different lengths are exact: with ``lengths`` given, every layer's output is zeroed past
each clip's own length, which is what the zero padding of each convolution sees when the clip is run alone.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class VQConfig:
    dim_pose: int = 263  # feature size: HumanML3D 263, KIT-ML 251
    n_contacts: int = 4  # trailing feature dims the encoder does not see
    hidden: int = 1024  # convolution channels
    dim_code: int = 1024  # size of a codebook vector (the encoder's output channels)
    n_codes: int = 1024  # codebook size; token ids n_codes, n_codes+1, n_codes+2 are sos, eos, pad
    n_down: int = 2  # each halves time: one token per 2**n_down frames
    n_resblk: int = 3  # residual blocks at the start of the decoder
    beta: float = 1.0  # commitment weight

    @classmethod
    def paper(cls, dataset: str = "t2m") -> VQConfig:
        """The released tokenizer (VQVAEV3_CB1024_CMT_H1024_NRES3); dataset 'kit' gives the 251-dim variant."""
        return cls(dim_pose=_dim_pose(dataset))

    @classmethod
    def demo(cls, dataset: str = "t2m") -> VQConfig:
        """Small enough to train on two CPU cores in minutes."""
        return cls(dim_pose=_dim_pose(dataset), hidden=128, dim_code=128, n_codes=256, n_resblk=2)

    @property
    def unit_length(self) -> int:
        """Frames per token."""
        return 2 ** self.n_down

    @property
    def sos(self) -> int:
        return self.n_codes

    @property
    def eos(self) -> int:
        return self.n_codes + 1

    @property
    def pad(self) -> int:
        return self.n_codes + 2

    @property
    def vocab_size(self) -> int:
        """Codes plus sos/eos/pad: the motion vocabulary of motion2text and text2motion."""
        return self.n_codes + 3


def _dim_pose(dataset: str) -> int:
    if dataset not in ("t2m", "kit"):
        raise ValueError(f"dataset must be 't2m' (HumanML3D) or 'kit' (KIT-ML); got {dataset!r}")
    return 263 if dataset == "t2m" else 251


def init_weight(m: nn.Module) -> None:
    """The official initialisation: xavier-normal weights, zero biases."""
    if isinstance(m, (nn.Conv1d, nn.Linear, nn.ConvTranspose1d)):
        nn.init.xavier_normal_(m.weight)
        if m.bias is not None:
            nn.init.zeros_(m.bias)


def _mask(x: torch.Tensor, lengths: torch.Tensor | None) -> torch.Tensor:
    """Zero the time steps of (B, C, T) at or past each row's length."""
    if lengths is None or bool((lengths >= x.shape[-1]).all()):
        return x
    keep = torch.arange(x.shape[-1], device=x.device)[None, :] < lengths[:, None]
    return x * keep[:, None, :].to(x.dtype)


class ResBlock(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.model = nn.Sequential(
            nn.Conv1d(channels, channels, 3, 1, 1),
            nn.LeakyReLU(0.2, inplace=True),
            nn.Conv1d(channels, channels, 3, 1, 1),
        )

    def forward(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        h = _mask(self.model[1](self.model[0](x)), lengths)
        return x + _mask(self.model[2](h), lengths)


def upsample_conv(x: torch.Tensor, conv: nn.Conv1d) -> torch.Tensor:
    """conv(Upsample(×2, nearest)(x)) for a k3/s1/p1 convolution, without building the doubled input: every
    input column appears twice, so output 2t is w0·x[t-1] + (w1+w2)·x[t] and output 2t+1 is
    (w0+w1)·x[t] + w2·x[t+1] — two 2-tap convolutions, a third fewer multiplications."""
    w, b = conv.weight, conv.bias
    even = F.conv1d(F.pad(x, (1, 0)), torch.stack([w[..., 0], w[..., 1] + w[..., 2]], -1), b)
    odd = F.conv1d(F.pad(x, (0, 1)), torch.stack([w[..., 0] + w[..., 1], w[..., 2]], -1), b)
    return torch.stack([even, odd], -1).flatten(-2)


def _run(main: nn.Sequential, x: torch.Tensor, lengths: torch.Tensor | None) -> torch.Tensor:
    """Run the layers of an encoder or decoder, keeping every intermediate zero past each row's length."""
    x = _mask(x, lengths)
    layers = list(main)
    i = 0
    while i < len(layers):
        layer = layers[i]
        if isinstance(layer, ResBlock):
            x = layer(x, lengths)
        elif isinstance(layer, nn.Upsample):  # fused with the convolution after it
            x, i = upsample_conv(x, layers[i + 1]), i + 1
        else:
            x = layer(x)
        if lengths is not None and not isinstance(layer, ResBlock):
            if isinstance(layer, nn.Conv1d) and layer.stride[0] == 2:
                lengths = lengths // 2
            elif isinstance(layer, nn.Upsample):
                lengths = lengths * 2
            x = _mask(x, lengths)
        i += 1
    return x


class VQEncoder(nn.Module):
    def __init__(self, cfg: VQConfig):
        super().__init__()
        channels = [cfg.hidden] * (cfg.n_down - 1) + [cfg.dim_code]
        layers, c_in = [], cfg.dim_pose - cfg.n_contacts
        for c in channels:
            layers += [nn.Conv1d(c_in, c, 4, 2, 1), nn.LeakyReLU(0.2, inplace=True), ResBlock(c)]
            c_in = c
        self.main = nn.Sequential(*layers)
        self.main.apply(init_weight)

    def forward(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, dim_pose - 4) → (B, T // 2**n_down, dim_code)."""
        return _run(self.main, x.transpose(1, 2), lengths).transpose(1, 2)


class Quantizer(nn.Module):
    def __init__(self, cfg: VQConfig):
        super().__init__()
        self.beta = cfg.beta
        self.embedding = nn.Embedding(cfg.n_codes, cfg.dim_code)
        self.embedding.weight.data.uniform_(-1.0 / cfg.n_codes, 1.0 / cfg.n_codes)

    def map2index(self, z: torch.Tensor) -> torch.Tensor:
        """Nearest code (squared L2) of each vector of (..., dim_code) → (...) long."""
        flat = z.reshape(-1, z.shape[-1])
        w = self.embedding.weight
        d = flat.pow(2).sum(1, keepdim=True) + w.pow(2).sum(1) - 2 * flat @ w.t()
        return d.argmin(1).view(z.shape[:-1])

    def get_codebook_entry(self, ids: torch.Tensor) -> torch.Tensor:
        return self.embedding(ids)

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Returns (loss, z_q with the straight-through gradient, ids).
        loss = codebook term + beta * commitment term, as the official Quantizer."""
        ids = self.map2index(z)
        z_q = self.embedding(ids)
        loss = F.mse_loss(z_q, z.detach()) + self.beta * F.mse_loss(z_q.detach(), z)
        return loss, z + (z_q - z).detach(), ids


class VQDecoder(nn.Module):
    def __init__(self, cfg: VQConfig):
        super().__init__()
        channels = [cfg.hidden] * cfg.n_down + [cfg.dim_pose]
        layers = [] if cfg.dim_code == cfg.hidden else [nn.Conv1d(cfg.dim_code, cfg.hidden, 3, 1, 1)]
        layers += [ResBlock(cfg.hidden) for _ in range(cfg.n_resblk)]
        for c_in, c_out in itertools.pairwise(channels):
            layers += [nn.Upsample(scale_factor=2, mode="nearest"), nn.Conv1d(c_in, c_out, 3, 1, 1),
                       nn.LeakyReLU(0.2, inplace=True)]
        layers += [nn.Conv1d(channels[-1], channels[-1], 3, 1, 1)]
        self.main = nn.Sequential(*layers)
        self.main.apply(init_weight)

    def forward(self, z: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """(B, N, dim_code) → (B, N * 2**n_down, dim_pose); ``lengths`` are in tokens."""
        return _run(self.main, z.transpose(1, 2), lengths).transpose(1, 2)


class VQTokenizer(nn.Module):
    """Encoder + quantiser + decoder. The official checkpoint stores the three state_dicts separately
    (keys ``vq_encoder``, ``quantizer``, ``vq_decoder``), hence the attribute names."""

    def __init__(self, cfg: VQConfig):
        super().__init__()
        self.cfg = cfg
        self.vq_encoder = VQEncoder(cfg)
        self.quantizer = Quantizer(cfg)
        self.vq_decoder = VQDecoder(cfg)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Training pass on normalised features (B, T, dim_pose), T a multiple of unit_length:
        returns (reconstruction (B, T, dim_pose), embedding loss, ids (B, T // unit_length))."""
        z = self.vq_encoder(x[..., : self.cfg.dim_pose - self.cfg.n_contacts])
        loss, z_q, ids = self.quantizer(z)
        return self.vq_decoder(z_q), loss, ids

    @torch.no_grad()
    def encode(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Normalised features (B, T, dim_pose) → token ids (B, T // unit_length). With ``lengths`` (frames,
        multiples of unit_length) each row is encoded exactly as if alone; ids past a row's end are garbage."""
        z = self.vq_encoder(x[..., : self.cfg.dim_pose - self.cfg.n_contacts], lengths)
        return self.quantizer.map2index(z)

    @torch.no_grad()
    def decode(self, ids: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Token ids (B, N) (codes only) → normalised features (B, N * unit_length, dim_pose).
        ``lengths`` in tokens; rows are decoded exactly as if alone, frames past a row's end are zero. Runs the
        decoder's inference form (vq_fast.py: the same function with fewer multiplications)."""
        from .vq_fast import FastDecoder  # vq_fast builds on this module's layers

        return FastDecoder.for_tokenizer(self)(ids, lengths)
