"""The text-to-motion evaluator (``text_mot_match``): a text and a motion encoder whose embeddings are close
when the text describes the motion. Every text→motion and motion→text metric (R-precision, MM-Dist, FID,
Diversity, MultiModality) is computed in this embedding space.

Three parts, named and shaped as the official checkpoint (``checkpoints/t2m/text_mot_match/model/finest.tar``
holds ``text_encoder``, ``motion_encoder``, ``movement_encoder`` and ``epoch``):

- ``movement_encoder``: two strided 1-D convolutions (kernel 4, stride 2, dropout 0.2, LeakyReLU 0.2) over the
  features without their 4 foot-contact dims, then a per-step Linear: T frames → T/4 "movement" vectors;
- ``motion_encoder``: a bidirectional GRU (learned initial state ``hidden``) over the movement vectors; the
  two final states go through Linear → LayerNorm → LeakyReLU → Linear;
- ``text_encoder``: word vector + Linear(POS one-hot) → Linear → bidirectional GRU (learned ``hidden``) over
  the caption (sos … eos) → the same output head.

Motions are fed z-normalised with the statistics the evaluator was trained with (``meta/`` of our folders;
for the official folder, the data set's Mean and Std with the root and contact entries divided by 5, i.e. the
``Comp_v6`` meta the official evaluation uses) and zero-padded to 196 frames, as the official loader pads: the
convolutions see zeros past a clip's end, so a clip embeds the same alone or in any batch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from worker.motion.dataset import text_tensors

N_CONTACT_DIMS = 4  # the movement encoder ignores the foot contacts (last 4 feature dims)
PAD_FRAMES = 196  # official max_motion_length: every motion is zero-padded to at least this


@dataclass(frozen=True)
class EvaluatorConfig:
    dim_pose: int = 263  # 251 for KIT-ML
    dim_word: int = 300
    dim_pos_ohot: int = 15
    dim_movement_enc_hidden: int = 512
    dim_movement_latent: int = 512
    dim_text_hidden: int = 512
    dim_motion_hidden: int = 1024
    dim_coemb_hidden: int = 512  # embedding size
    unit_length: int = 4  # frames per movement vector

    @classmethod
    def paper(cls, dataset: str = "t2m") -> EvaluatorConfig:
        """The official ``text_mot_match`` sizes (HumanML3D: 1.84M + 4.10M + 15.75M parameters)."""
        if dataset not in ("t2m", "kit"):
            raise ValueError(f"dataset must be 't2m' or 'kit'; got {dataset!r}")
        return cls(dim_pose=263 if dataset == "t2m" else 251)

    @classmethod
    def demo(cls, dataset: str = "t2m") -> EvaluatorConfig:
        """Small enough to train on MotionEval-Synth in a few CPU minutes (about 0.5M parameters)."""
        return cls(dim_pose=263 if dataset == "t2m" else 251, dim_movement_enc_hidden=128, dim_movement_latent=128,
                   dim_text_hidden=128, dim_motion_hidden=128, dim_coemb_hidden=128)


def _init(m: nn.Module) -> None:
    """Official ``init_weight``: xavier-normal weights, zero biases for conv / linear layers."""
    if isinstance(m, (nn.Conv1d, nn.Linear, nn.ConvTranspose1d)):
        nn.init.xavier_normal_(m.weight)
        if m.bias is not None:
            nn.init.zeros_(m.bias)


def _head(hidden: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(hidden * 2, hidden), nn.LayerNorm(hidden), nn.LeakyReLU(0.2), nn.Linear(hidden, out))


class MovementConvEncoder(nn.Module):
    def __init__(self, dim_in: int, hidden: int, out: int):
        super().__init__()
        self.main = nn.Sequential(nn.Conv1d(dim_in, hidden, 4, 2, 1), nn.Dropout(0.2), nn.LeakyReLU(0.2),
                                  nn.Conv1d(hidden, out, 4, 2, 1), nn.Dropout(0.2), nn.LeakyReLU(0.2))
        self.out_net = nn.Linear(out, out)
        self.apply(_init)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, T, dim_in) → (B, T/4, out)."""
        return self.out_net(self.main(x.permute(0, 2, 1)).permute(0, 2, 1))


class MovementConvDecoder(nn.Module):
    """The official decomposition decoder (transposed convolutions); used only to pre-train the movement
    encoder as an autoencoder, never saved with the evaluator."""

    def __init__(self, dim_in: int, hidden: int, out: int):
        super().__init__()
        self.main = nn.Sequential(nn.ConvTranspose1d(dim_in, hidden, 4, 2, 1), nn.LeakyReLU(0.2),
                                  nn.ConvTranspose1d(hidden, out, 4, 2, 1), nn.LeakyReLU(0.2))
        self.out_net = nn.Linear(out, out)
        self.apply(_init)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.out_net(self.main(z.permute(0, 2, 1)).permute(0, 2, 1))


class _BiGRUCo(nn.Module):
    def __init__(self, dim_in: int, hidden: int, out: int):
        super().__init__()
        self.input_emb = nn.Linear(dim_in, hidden)
        self.gru = nn.GRU(hidden, hidden, batch_first=True, bidirectional=True)
        self.output_net = _head(hidden, out)
        self.hidden = nn.Parameter(torch.randn(2, 1, hidden))  # learned initial state
        self.input_emb.apply(_init)
        self.output_net.apply(_init)

    def _encode(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        packed = pack_padded_sequence(self.input_emb(x), lengths.cpu(), batch_first=True, enforce_sorted=False)
        _, last = self.gru(packed, self.hidden.repeat(1, x.shape[0], 1))
        return self.output_net(torch.cat([last[0], last[1]], -1))


class TextEncoderBiGRUCo(_BiGRUCo):
    def __init__(self, dim_word: int, dim_pos: int, hidden: int, out: int):
        super().__init__(dim_word, hidden, out)
        self.pos_emb = nn.Linear(dim_pos, dim_word)
        self.pos_emb.apply(_init)

    def forward(self, word_embs, pos_ohot, cap_lens) -> torch.Tensor:
        return self._encode(word_embs + self.pos_emb(pos_ohot), cap_lens)


class MotionEncoderBiGRUCo(_BiGRUCo):
    def forward(self, movements, m_lens) -> torch.Tensor:
        return self._encode(movements, m_lens)


class TextMotionEvaluator(nn.Module):
    """The three encoders; ``encode_text`` / ``encode_motion`` keep the order of their inputs (the official
    wrapper returns them sorted by motion length)."""

    def __init__(self, cfg: EvaluatorConfig):
        super().__init__()
        self.cfg = cfg
        self.movement_encoder = MovementConvEncoder(cfg.dim_pose - N_CONTACT_DIMS, cfg.dim_movement_enc_hidden,
                                                    cfg.dim_movement_latent)
        self.text_encoder = TextEncoderBiGRUCo(cfg.dim_word, cfg.dim_pos_ohot, cfg.dim_text_hidden,
                                               cfg.dim_coemb_hidden)
        self.motion_encoder = MotionEncoderBiGRUCo(cfg.dim_movement_latent, cfg.dim_motion_hidden,
                                                   cfg.dim_coemb_hidden)

    def encode_text(self, word_embs: torch.Tensor, pos_ohot: torch.Tensor, cap_lens: torch.Tensor) -> torch.Tensor:
        """word_embs (B, L, dim_word), pos_ohot (B, L, 15), cap_lens (B,) incl. sos/eos → (B, dim)."""
        return self.text_encoder(word_embs, pos_ohot, cap_lens)

    def movements(self, motions: torch.Tensor) -> torch.Tensor:
        return self.movement_encoder(motions[..., : -N_CONTACT_DIMS])

    def encode_motion(self, motions: torch.Tensor, m_lens: torch.Tensor, movements: torch.Tensor | None = None
                      ) -> torch.Tensor:
        """motions (B, T, dim_pose) normalised and zero-padded, m_lens (B,) frames → (B, dim). Only
        m_lens // unit_length movement steps are read; every length must be at least one unit."""
        steps = torch.div(m_lens, self.cfg.unit_length, rounding_mode="floor")
        if int(steps.min()) < 1:
            raise ValueError(f"every motion needs at least {self.cfg.unit_length} frames; got {m_lens.tolist()}")
        if movements is None:
            movements = self.movements(motions)
        return self.motion_encoder(movements, steps)


def contrastive_loss(text_emb: torch.Tensor, motion_emb: torch.Tensor, shift: int, margin: float = 10.0
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The appendix's contrastive loss (official ``ContrastiveLoss`` + ``TextMotionMatchTrainer.backward``).

    Matched pairs (row i with row i) are pulled together: mean d². Mismatched pairs — text i with motion
    (i + shift) mod B, for a shift in 1..B-1 that the trainer draws per batch — are pushed apart up to the
    margin: mean max(0, margin − d)². Returns (total, positive, negative); d is the Euclidean distance."""
    b = text_emb.shape[0]
    if b < 2:
        raise ValueError("the contrastive loss needs a batch of at least 2 pairs")
    if not 1 <= shift < b:
        raise ValueError(f"shift must be in 1..{b - 1}; got {shift}")
    pos = F.pairwise_distance(text_emb, motion_emb).pow(2).mean()
    neg_d = F.pairwise_distance(text_emb, motion_emb.roll(-shift, 0))
    neg = torch.clamp(margin - neg_d, min=0).pow(2).mean()
    return pos + neg, pos, neg


# --- embeddings of texts and motions, batched ------------------------------------------------------------

def text_arrays(token_lists: list[list[str]], vectorizer, max_text_len: int = 20
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Official text tensors for ``word/POS`` token lists: (word_embs (N, 22, dim), pos_ohot (N, 22, 15),
    sent_lens (N,)), sos/eos added, long captions cut to ``max_text_len`` tokens."""
    if not token_lists:
        raise ValueError("no texts to embed")
    rows = [text_tensors(list(t), vectorizer, max_text_len) for t in token_lists]
    return (np.stack([r["word_embs"] for r in rows]), np.stack([r["pos_ohot"] for r in rows]),
            np.array([r["sent_len"] for r in rows], dtype=np.int64))


class _EvalMode:
    def __init__(self, model: nn.Module):
        self.model, self.was = model, model.training

    def __enter__(self):
        self.model.eval()

    def __exit__(self, *exc):
        self.model.train(self.was)


@torch.inference_mode()
def embed_token_lists(model: TextMotionEvaluator, token_lists: list[list[str]], vectorizer,
                      batch_size: int = 256) -> np.ndarray:
    """(N, dim) float32 text embeddings of tokenised captions (``word/POS`` lists), in input order."""
    words, pos, lens = text_arrays(token_lists, vectorizer)
    device = next(model.parameters()).device
    out = []
    with _EvalMode(model):
        for i in range(0, len(lens), batch_size):
            out.append(model.encode_text(torch.from_numpy(words[i:i + batch_size]).float().to(device),
                                         torch.from_numpy(pos[i:i + batch_size]).float().to(device),
                                         torch.from_numpy(lens[i:i + batch_size])).float().cpu())
    return torch.cat(out).numpy()


@torch.inference_mode()
def embed_motions(model: TextMotionEvaluator, motions: list[np.ndarray], lengths: list[int] | None = None,
                  batch_size: int = 256) -> np.ndarray:
    """(N, dim) float32 embeddings of motions: each (L, dim_pose) already normalised with the evaluator's
    statistics. A motion is read for ``lengths[i]`` frames (default: all) cut down to a multiple of
    unit_length, at least one unit; batches are zero-padded to max(196, longest) frames."""
    unit, dim = model.cfg.unit_length, model.cfg.dim_pose
    if not len(motions):
        raise ValueError("no motions to embed")
    lens = []
    for i, m in enumerate(motions):
        if m.ndim != 2 or m.shape[1] != dim:
            raise ValueError(f"motion {i}: expected ({dim},)-dim feature rows, found shape {tuple(m.shape)}")
        n = len(m) if lengths is None else int(lengths[i])
        n = (min(n, len(m)) // unit) * unit
        if n < unit:
            raise ValueError(f"motion {i}: {len(m)} frames; the evaluator needs at least {unit}")
        lens.append(n)
    device = next(model.parameters()).device
    out = []
    with _EvalMode(model):
        for i in range(0, len(motions), batch_size):
            chunk = range(i, min(i + batch_size, len(motions)))
            width = max(PAD_FRAMES, max(lens[j] for j in chunk))
            x = np.zeros((len(chunk), width, dim), np.float32)
            for k, j in enumerate(chunk):
                x[k, : lens[j]] = motions[j][: lens[j]]
            out.append(model.encode_motion(torch.from_numpy(x).to(device),
                                           torch.tensor([lens[j] for j in chunk])).float().cpu())
    return torch.cat(out).numpy()
