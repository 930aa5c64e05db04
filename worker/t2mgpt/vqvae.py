"""The T2M-GPT motion tokenizer: a 1-D convolutional VQ-VAE with dilated residual blocks and an EMA codebook.

Shapes are the released ``VQVAE/net_last.pth`` (HumanML3D: 263-dim features, 512 codes of 512 dims, time
÷ 4). The module tree mirrors the official one so that its state_dict (``ckpt['net']``, every key prefixed
``vqvae.``) loads strictly:

    vqvae.encoder.model   0 Conv1d(dim_pose→width, k3)  1 ReLU
                          2…1+n_down  [Conv1d(k4, s2, p1), DilatedStack]   (one per halving of time)
                          2+n_down Conv1d(width→dim_code, k3)
    vqvae.quantizer       codebook (n_codes, dim_code), a buffer (the EMA updates it, no gradient)
    vqvae.decoder.model   0 Conv1d(dim_code→width, k3)  1 ReLU
                          2…1+n_down  [DilatedStack, Upsample ×2, Conv1d(k3)]
                          then Conv1d(k3), ReLU, Conv1d(width→dim_pose, k3)

A ``DilatedStack`` is ``depth`` pre-activation residual blocks x + conv_k1(relu(conv_k3,dilated(relu(x))))
with dilations growth**(depth-1), …, growth, 1 (the release runs them largest first in the encoder and in
the decoder alike). Unlike TM2T's tokenizer the encoder sees all 263 dims, foot contacts included.

Batches of clips of different lengths are exact: with ``lengths`` every convolution's input is zeroed past
each clip's own end, which is what its zero padding sees when the clip is run alone (the official code runs
one clip at a time). The codebook search is the official formula ‖x‖² − 2x·c + ‖c‖², first minimum wins.

Training (``worker.train.t2mgpt``) uses the official EMA-reset quantiser: codes move to the running mean of
the vectors assigned to them (decay ``mu``), a code whose running count drops below 1 is reset onto a random
encoder output of the batch, and the first training batch initialises the whole codebook.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class VQVAEConfig:
    dim_pose: int = 263  # feature size: HumanML3D 263, KIT-ML 251
    n_codes: int = 512  # codebook size; the GPT's end token is n_codes, its pad n_codes + 1
    dim_code: int = 512  # codebook vectors (the official code_dim = output_emb_width)
    width: int = 512  # convolution channels
    n_down: int = 2  # each halves time: one token per 2**n_down frames (official down_t)
    depth: int = 3  # residual blocks per stack
    dilation_growth: int = 3  # dilations growth**k, k < depth
    mu: float = 0.99  # EMA decay of the codebook (training only)

    @classmethod
    def paper(cls, dataset: str = "t2m") -> VQVAEConfig:
        """The released ``VQVAE`` (nb_code 512, code_dim 512, down_t 2, depth 3, dilation 3, width 512)."""
        return cls(dim_pose=_dim_pose(dataset))

    @classmethod
    def demo(cls, dataset: str = "t2m") -> VQVAEConfig:
        """Small enough to train on two CPU cores in a minute or two."""
        return cls(dim_pose=_dim_pose(dataset), n_codes=256, dim_code=64, width=96, depth=2)

    @property
    def unit_length(self) -> int:
        """Frames per token."""
        return 2 ** self.n_down

    @property
    def end(self) -> int:
        return self.n_codes

    @property
    def pad(self) -> int:
        return self.n_codes + 1


def _dim_pose(dataset: str) -> int:
    if dataset not in ("t2m", "kit"):
        raise ValueError(f"dataset must be 't2m' (HumanML3D) or 'kit' (KIT-ML); got {dataset!r}")
    return 263 if dataset == "t2m" else 251


def _mask(x: torch.Tensor, lengths: torch.Tensor | None) -> torch.Tensor:
    """Zero the time steps of (B, C, T) at or past each row's length."""
    if lengths is None or bool((lengths >= x.shape[-1]).all()):
        return x
    keep = torch.arange(x.shape[-1], device=x.device)[None, :] < lengths[:, None]
    return x * keep[:, None, :].to(x.dtype)


class DilatedBlock(nn.Module):
    """x + conv2(relu(conv1(relu(x)))), conv1 k3 with the given dilation (same length), conv2 k1."""

    def __init__(self, channels: int, dilation: int):
        super().__init__()
        self.conv1 = nn.Conv1d(channels, channels, 3, 1, dilation, dilation)
        self.conv2 = nn.Conv1d(channels, channels, 1, 1, 0)

    def forward(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        h = self.conv1(_mask(F.relu(x), lengths))
        return x + self.conv2(F.relu(h))


class DilatedStack(nn.Module):
    def __init__(self, channels: int, depth: int, growth: int):
        super().__init__()
        self.model = nn.Sequential(*[DilatedBlock(channels, growth ** k) for k in reversed(range(depth))])

    def forward(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        for block in self.model:
            x = block(x, lengths)
        return x


def _conv(conv: nn.Conv1d, x: torch.Tensor, lengths: torch.Tensor | None) -> torch.Tensor:
    return conv(_mask(x, lengths))


class MotionEncoder(nn.Module):
    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(cfg.dim_pose, cfg.width, 3, 1, 1), nn.ReLU()]
        for _ in range(cfg.n_down):
            layers.append(nn.Sequential(nn.Conv1d(cfg.width, cfg.width, 4, 2, 1),
                                        DilatedStack(cfg.width, cfg.depth, cfg.dilation_growth)))
        layers.append(nn.Conv1d(cfg.width, cfg.dim_code, 3, 1, 1))
        self.model = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """(B, dim_pose, T) → (B, dim_code, T / 2**n_down); ``lengths`` in frames."""
        first, relu, *downs, last = self.model
        x = relu(_conv(first, x, lengths))
        for down in downs:
            x = _conv(down[0], x, lengths)
            lengths = None if lengths is None else lengths // 2
            x = down[1](x, lengths)
        return _conv(last, x, lengths)


class MotionDecoder(nn.Module):
    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(cfg.dim_code, cfg.width, 3, 1, 1), nn.ReLU()]
        for _ in range(cfg.n_down):
            layers.append(nn.Sequential(DilatedStack(cfg.width, cfg.depth, cfg.dilation_growth),
                                        nn.Upsample(scale_factor=2, mode="nearest"),
                                        nn.Conv1d(cfg.width, cfg.width, 3, 1, 1)))
        layers += [nn.Conv1d(cfg.width, cfg.width, 3, 1, 1), nn.ReLU(), nn.Conv1d(cfg.width, cfg.dim_pose, 3, 1, 1)]
        self.model = nn.Sequential(*layers)
        self.n_down = cfg.n_down

    def forward(self, z: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """(B, dim_code, N) → (B, dim_pose, N · 2**n_down); ``lengths`` in tokens."""
        layers = list(self.model)
        x = layers[1](_conv(layers[0], z, lengths))
        for up in layers[2:2 + self.n_down]:
            x = up[0](x, lengths)
            x = up[1](x)
            lengths = None if lengths is None else lengths * 2
            x = _conv(up[2], x, lengths)
        conv, relu, out = layers[2 + self.n_down:]
        x = relu(_conv(conv, x, lengths))
        return _mask(_conv(out, x, lengths), lengths)


class EMACodebook(nn.Module):
    """The official ``QuantizeEMAReset``: nearest code by squared L2; in training an EMA update with reset of
    unused codes. Its only state_dict entry is ``codebook``; the running sums live outside it, as in the
    release (a resumed training run starts them again from the codebook)."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.n_codes, self.dim_code, self.mu = cfg.n_codes, cfg.dim_code, cfg.mu
        self.register_buffer("codebook", torch.zeros(cfg.n_codes, cfg.dim_code))
        self.initialised = False
        self.code_sum: torch.Tensor | None = None
        self.code_count: torch.Tensor | None = None
        self.generator: torch.Generator | None = None  # seeded by the trainer; the resets draw from it

    def quantize(self, flat: torch.Tensor) -> torch.Tensor:
        """(N, dim_code) → (N,) code ids: argmin of ‖x‖² − 2 x·c + ‖c‖² (the official formula and order)."""
        k = self.codebook.t()
        d = torch.sum(flat ** 2, dim=-1, keepdim=True) - 2 * torch.matmul(flat, k) + torch.sum(k ** 2, dim=0,
                                                                                               keepdim=True)
        return torch.min(d, dim=-1).indices

    def dequantize(self, ids: torch.Tensor) -> torch.Tensor:
        return F.embedding(ids, self.codebook)

    def _tiled(self, flat: torch.Tensor) -> torch.Tensor:
        """At least n_codes rows of encoder outputs (repeated with a little noise when the batch has fewer)."""
        n = flat.shape[0]
        if n >= self.n_codes:
            return flat
        reps = (self.n_codes + n - 1) // n
        out = flat.repeat(reps, 1)
        noise = torch.randn(out.shape, generator=self.generator, device="cpu").to(out)
        return out + noise * (0.01 / np.sqrt(self.dim_code))

    def _random_rows(self, flat: torch.Tensor) -> torch.Tensor:
        tiled = self._tiled(flat)
        perm = torch.randperm(tiled.shape[0], generator=self.generator, device="cpu").to(tiled.device)
        return tiled[perm[: self.n_codes]]

    @torch.no_grad()
    def _update(self, flat: torch.Tensor, ids: torch.Tensor) -> None:
        onehot = F.one_hot(ids, self.n_codes).to(flat.dtype).t()  # (n_codes, N)
        code_sum, code_count = onehot @ flat, onehot.sum(-1)
        self.code_sum = self.mu * self.code_sum + (1 - self.mu) * code_sum
        self.code_count = self.mu * self.code_count + (1 - self.mu) * code_count
        used = (self.code_count >= 1.0).to(flat.dtype)[:, None]
        mean = self.code_sum / self.code_count[:, None]
        self.codebook.copy_(used * mean + (1 - used) * self._random_rows(flat))

    def forward(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Training pass on (B, dim_code, N): returns (z_q with the straight-through gradient, commitment loss
        ‖z − sg(code)‖², perplexity of the batch's code use, ids (B, N))."""
        b, c, n = z.shape
        flat = z.permute(0, 2, 1).reshape(-1, c)
        if self.training and not self.initialised:
            with torch.no_grad():
                self.codebook.copy_(self._tiled(flat.detach())[: self.n_codes])
            self.code_sum, self.code_count = self.codebook.clone(), torch.ones(self.n_codes, device=z.device)
            self.initialised = True
        ids = self.quantize(flat.detach())
        z_q = self.dequantize(ids)
        if self.training:
            self._update(flat.detach(), ids)
        counts = torch.bincount(ids, minlength=self.n_codes).to(z.dtype)
        prob = counts / counts.sum()
        perplexity = torch.exp(-(prob * torch.log(prob + 1e-7)).sum())
        loss = F.mse_loss(flat, z_q.detach())
        z_q = flat + (z_q - flat).detach()
        return z_q.view(b, n, c).permute(0, 2, 1), loss, perplexity, ids.view(b, n)


class _Core(nn.Module):
    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.encoder = MotionEncoder(cfg)
        self.decoder = MotionDecoder(cfg)
        self.quantizer = EMACodebook(cfg)


class MotionVQVAE(nn.Module):
    """The tokenizer; ``vqvae`` holds encoder, decoder and codebook, as the official ``HumanVQVAE`` does."""

    def __init__(self, cfg: VQVAEConfig):
        super().__init__()
        self.cfg = cfg
        self.vqvae = _Core(cfg)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Training pass on normalised features (B, T, dim_pose), T a multiple of unit_length: returns
        (reconstruction (B, T, dim_pose), commitment loss, perplexity)."""
        z = self.vqvae.encoder(x.permute(0, 2, 1))
        z_q, loss, perplexity, _ = self.vqvae.quantizer(z)
        return self.vqvae.decoder(z_q).permute(0, 2, 1), loss, perplexity

    @torch.no_grad()
    def encode(self, x: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Normalised features (B, T, dim_pose) → code ids (B, T // unit_length). With ``lengths`` (frames,
        multiples of unit_length) each row is encoded exactly as if alone; ids past a row's end are garbage."""
        z = self.vqvae.encoder(x.permute(0, 2, 1), lengths).permute(0, 2, 1)
        return self.vqvae.quantizer.quantize(z.reshape(-1, z.shape[-1])).view(z.shape[:2])

    @torch.no_grad()
    def decode(self, ids: torch.Tensor, lengths: torch.Tensor | None = None) -> torch.Tensor:
        """Code ids (B, N) → normalised features (B, N · unit_length, dim_pose); ``lengths`` in tokens, rows
        decoded exactly as if alone, frames past a row's end zero."""
        z = self.vqvae.quantizer.dequantize(ids).permute(0, 2, 1)
        return self.vqvae.decoder(z, lengths).permute(0, 2, 1)
