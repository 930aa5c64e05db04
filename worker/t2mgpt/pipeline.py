"""T2M-GPT text → motion, end to end: the registry entry of a transformer, its VQVAE, its text encoder.

    pipe = load(registry.find("demo/t2mgpt"))
    motions = generate(pipe, ["a person walks forward"], n_samples=3, seed=0)   # [[(T, 22, 3) joints, ×3]]

``worker.tm2t.api.generate`` routes a T2M-GPT checkpoint here, so the platform's callers (the model
workers, the evaluation, the bench) do not tell the families apart. The defaults are the release's
evaluation: draws from the whole distribution (``top_k=None``, temperature 1), at most ``block_size - 1`` (50)
codes, i.e. 200 frames.

Input rules as TM2T's (``worker.tm2t.api``): an empty text is an ``InputError``; with the corpus text encoder
(the demo models) a text none of whose words the model knows is one too; CLIP reads any text (the first 77
BPE ids). A motion whose first draw is the end token has no frame: the release's evaluation then decodes the
single code 1 instead; here ``generate`` raises ``GenerationError`` naming the text, as TM2T's does.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from worker.motion.dataset import denormalise
from worker.motion.features import features_to_joints
from worker.motion.skeleton import get_skeleton
from worker.motion.text import WordVectorizer

from . import checkpoints, sampling, text


@dataclass
class Pipeline:
    name: str
    gpt: checkpoints.GPTCheckpoint
    vq: checkpoints.VQCheckpoint
    clip: text.ClipTextEncoder | None
    vectorizer: WordVectorizer | None

    @property
    def skeleton(self):
        return get_skeleton(self.vq.model.cfg.dim_pose)

    @property
    def max_tokens(self) -> int:
        return self.gpt.model.cfg.max_tokens


def load(entry, *, device=None, root: Path | None = None) -> Pipeline:
    """The models behind a registry entry of kind ``t2mgpt`` (``root``: the tree it was found in)."""
    from worker.tm2t import registry

    device = device or "cpu"
    gpt = checkpoints.load_gpt(entry.path, weights=entry.weights_file, device=device)
    vq_entry = registry.tokenizer_for(entry, root)
    tm2t_meta = None
    try:
        tm2t_meta = registry.find(checkpoints.TM2T_META, kind="tokenizer", root=root).path
    except checkpoints.CheckpointError:
        pass
    vq = checkpoints.load_vqvae(vq_entry.path, weights=vq_entry.weights_file, tm2t_meta=tm2t_meta, device=device)
    if vq.model.cfg.n_codes != gpt.model.cfg.n_codes:
        raise checkpoints.CheckpointError(f"{entry.name}: predicts {gpt.model.cfg.n_codes} codes but its VQVAE "
                                          f"{vq_entry.name} has {vq.model.cfg.n_codes}")
    clip = vec = None
    if gpt.text_encoder == "clip":
        path = text.find_clip(entry.path, root if root is not None else entry.root)
        clip = text.load_clip(path, device, expected_dim=gpt.model.cfg.dim_text)
    else:
        vec = WordVectorizer(registry.glove_dir_for(entry, root))
        if vec.dim != gpt.corpus_encoder.cfg.dim_word:
            raise checkpoints.CheckpointError(f"{entry.name}: takes {gpt.corpus_encoder.cfg.dim_word}-dim word "
                                              f"vectors, the ones found are {vec.dim}-dim")
    return Pipeline(entry.name, gpt, vq, clip, vec)


def text_features(pipe: Pipeline, texts: list[str]) -> torch.Tensor:
    """(B, dim_text) features of the texts, validated (InputError names the text)."""
    from worker.tm2t.api import InputError

    for i, t in enumerate(texts):
        if not isinstance(t, str):
            raise InputError(f"text {i}: must be a string, not {type(t).__name__}")
        if not t.strip():
            raise InputError(f"text {i}: is empty")
    if pipe.clip is not None:
        return pipe.clip(texts)
    embs, lens = text.word_inputs(texts, pipe.vectorizer)
    return encode_word_inputs(pipe, embs, lens)


@torch.inference_mode()
def encode_word_inputs(pipe: Pipeline, embs: torch.Tensor, lens: torch.Tensor) -> torch.Tensor:
    device = next(pipe.gpt.model.parameters()).device
    return pipe.gpt.corpus_encoder(embs.to(device), lens)


@torch.inference_mode()
def decode(vq: checkpoints.VQCheckpoint, token_lists: list[list[int]], batch_size: int = 64) -> list[np.ndarray]:
    """Codes → raw features (4·n, dim_pose), batched by length, each decoded exactly as if alone."""
    model = vq.model
    device = next(model.parameters()).device
    unit = model.cfg.unit_length
    out: list[np.ndarray] = [np.zeros((0, model.cfg.dim_pose), np.float32) for _ in token_lists]
    order = sorted((i for i, t in enumerate(token_lists) if t), key=lambda i: -len(token_lists[i]))
    for start in range(0, len(order), batch_size):
        chunk = order[start:start + batch_size]
        width = len(token_lists[chunk[0]])
        ids = torch.zeros(len(chunk), width, dtype=torch.long)
        for j, i in enumerate(chunk):
            ids[j, : len(token_lists[i])] = torch.tensor(token_lists[i])
        lens = torch.tensor([len(token_lists[i]) for i in chunk], device=device)
        x = model.decode(ids.to(device), lens).cpu().numpy()
        for j, i in enumerate(chunk):
            out[i] = denormalise(x[j, : len(token_lists[i]) * unit], vq.mean, vq.std).astype(np.float32)
    return out


@torch.inference_mode()
def encode(vq: checkpoints.VQCheckpoint, features: list[np.ndarray], batch_size: int = 32) -> list[list[int]]:
    """Raw features (T, dim_pose) → codes: normalised with the VQVAE's meta, cropped to a multiple of 4 frames."""
    from worker.motion.dataset import normalise

    model = vq.model
    device = next(model.parameters()).device
    unit = model.cfg.unit_length
    lengths = [(len(f) // unit) * unit for f in features]
    out: list[list[int]] = [[] for _ in features]
    order = sorted(range(len(features)), key=lambda i: -lengths[i])
    for start in range(0, len(order), batch_size):
        chunk = [i for i in order[start:start + batch_size] if lengths[i]]
        if not chunk:
            continue
        x = np.zeros((len(chunk), lengths[chunk[0]], model.cfg.dim_pose), np.float32)
        for j, i in enumerate(chunk):
            x[j, : lengths[i]] = normalise(features[i][: lengths[i]], vq.mean, vq.std)
        ids = model.encode(torch.from_numpy(x).to(device), torch.tensor([lengths[i] for i in chunk], device=device))
        for j, i in enumerate(chunk):
            out[i] = ids[j, : lengths[i] // unit].cpu().tolist()
    return out


def motion_tokens(pipe: Pipeline, features: torch.Tensor, n_samples: int = 1, *, top_k: int | None = None,
                  temperature: float = 1.0, seed: int | None = None, max_tokens: int | None = None,
                  greedy: bool = False) -> list[list[int]]:
    return sampling.sample(pipe.gpt.model, features, n_samples, top_k=top_k, temperature=temperature, seed=seed,
                           max_tokens=max_tokens, greedy=greedy)


def generate(pipe: Pipeline, texts: list[str], n_samples: int = 1, *, top_k: int | None = None,
             temperature: float = 1.0, seed: int | None = None, max_tokens: int | None = None
             ) -> list[list[np.ndarray]]:
    """``n_samples`` motions per text as joints (4·n, J, 3) float32 in metres."""
    from worker.tm2t.api import GenerationError, InputError

    if max_tokens is not None and (not isinstance(max_tokens, int) or not 1 <= max_tokens <= pipe.max_tokens):
        raise InputError(f"max_tokens must be an integer from 1 to {pipe.max_tokens}; got {max_tokens!r}")
    if top_k is not None and (not isinstance(top_k, int) or top_k < 1):
        raise InputError(f"top_k must be a positive integer or None (the whole distribution); got {top_k!r}")
    feats = text_features(pipe, texts)
    ids = motion_tokens(pipe, feats, n_samples, top_k=top_k, temperature=temperature, seed=seed,
                        max_tokens=max_tokens)
    empty = sorted({i // n_samples for i, t in enumerate(ids) if not t})
    if empty:
        raise GenerationError("the model ends the motion before its first code for "
                              + ", ".join(f"text {i} ({texts[i][:60]!r})" for i in empty) + "; rephrase it")
    motions = decode(pipe.vq, ids)
    joints = [features_to_joints(f, pipe.skeleton) for f in motions]
    return [joints[i * n_samples:(i + 1) * n_samples] for i in range(len(texts))]
