"""Nearest-neighbour retrieval baselines in the evaluator's embedding space, as a checkpoint folder.

- motion→text: embed the query motion, answer the caption of the closest *training motion*;
- text→motion: embed the query text, answer the motion of the closest *training caption* (``n_samples`` > 1
  gives the motions of the next-closest captions, one per distinct clip).

Folder (the official layout, so the registry lists it like any model)::

    <folder>/opt.txt           model_kind: retrieval, evaluator_name, tokenizer_name, dataset_name, counts
    <folder>/model/finest.tar  tensors and lists only (loaded with weights_only=True):
        motion_embeddings (N, d)  one per training sample (clip or sub-segment)
        text_embeddings (M, d)    one per training caption; caption_sample (M,) its sample
        captions                  per sample, the words of its first caption (lemmatised, as models answer)
        tokens, token_offsets     per sample, its motion tokens (the tokenizer's codes, one pass from frame 0)
        names                     per sample, its name in the data set

Motions are stored as motion tokens and decoded by the tokenizer at answer time: a few bytes per clip and
any data set works; the cost is that retrieved motions carry the tokenizer's reconstruction error, like every
generated motion (the ground-truth row of an evaluation is the ceiling without it). The evaluator and the
tokenizer are found by name: a folder beside this one, or a registry name.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from worker.motion.dataset import load_checkpoint_meta

from . import checkpoints
from .evaluator import embed_motions, embed_token_lists

KIND = "retrieval"


@dataclass
class Retrieval:
    path: Path
    opt: dict
    evaluator: checkpoints.Checkpoint
    motion_emb: np.ndarray
    text_emb: np.ndarray
    caption_sample: np.ndarray
    captions: list[list[str]]
    tokens: list[list[int]]
    names: list[str]

    def nearest_motions(self, motion_emb: np.ndarray) -> np.ndarray:
        """Index of the closest training sample for each query motion embedding."""
        return _cdist(motion_emb, self.motion_emb).argmin(1)

    def nearest_captions(self, text_emb: np.ndarray, k: int = 1) -> np.ndarray:
        """(Q, k) sample indices: the clips of the k closest training captions, distinct clips."""
        d = _cdist(text_emb, self.text_emb)
        out = np.zeros((len(d), k), dtype=np.int64)
        for q, row in enumerate(d):
            seen: list[int] = []
            for j in np.argsort(row, kind="stable"):
                s = int(self.caption_sample[j])
                if s not in seen:
                    seen.append(s)
                    if len(seen) == k:
                        break
            if len(seen) < k:
                raise ValueError(f"asked for {k} retrieved motions, the baseline holds {len(seen)} clips")
            out[q] = seen
        return out

    def describe_normalised(self, motions: list[np.ndarray]) -> list[list[str]]:
        """Captions (word lists) for motions already normalised with the evaluator's statistics."""
        idx = self.nearest_motions(embed_motions(self.evaluator.model, motions))
        return [list(self.captions[i]) for i in idx]

    def motion_tokens(self, token_lists: list[list[str]], vectorizer, n_samples: int = 1) -> list[list[int]]:
        """Motion tokens for tokenised texts (``word/POS``), text-major like the models' sampling."""
        idx = self.nearest_captions(embed_token_lists(self.evaluator.model, token_lists, vectorizer), n_samples)
        return [list(self.tokens[i]) for row in idx for i in row]


def _cdist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return np.sqrt(np.maximum((a * a).sum(1)[:, None] - 2 * a @ b.T + (b * b).sum(1)[None, :], 0))


def is_retrieval(opt: dict) -> bool:
    return opt.get("model_kind") == KIND


def _sibling_or_registry(folder: Path, name: str, kind: str) -> Path:
    from . import registry

    sib = folder.parent / name
    if (sib / "opt.txt").is_file():
        return sib
    return registry.find(name, kind=kind).path


def build(out, *, evaluator: checkpoints.Checkpoint, evaluator_name: str, tokenizer: checkpoints.Checkpoint,
          tokenizer_name: str, samples, vectorizer, dataset: str = "t2m") -> Path:
    """Write a retrieval folder from training ``samples`` (``worker.motion.dataset.MotionSample``, raw
    features) with the evaluator (its ``meta`` statistics normalise the motions) and the tokenizer."""
    from worker.motion.dataset import normalise

    from .decoding import features_to_tokens

    samples = list(samples)
    if not samples:
        raise ValueError("no training samples to retrieve from")
    if evaluator.mean is None:
        raise checkpoints.CheckpointError(f"{evaluator.path}: the evaluator has no meta/ statistics to normalise "
                                          f"motions with")
    model = evaluator.model
    motions = [normalise(s.motion, evaluator.mean, evaluator.std).astype(np.float32) for s in samples]
    motion_emb = embed_motions(model, motions)
    caps = [(i, c) for i, s in enumerate(samples) for c in s.captions]
    text_emb = embed_token_lists(model, [c.tokens for _, c in caps], vectorizer)
    tokens = features_to_tokens(tokenizer.model, [s.motion for s in samples], tokenizer.mean, tokenizer.std)
    offsets = np.cumsum([0] + [len(t) for t in tokens])
    out = Path(out)
    (out / "model").mkdir(parents=True, exist_ok=True)
    checkpoints.write_opt(out / "opt.txt", {
        "name": out.name, "dataset_name": dataset, "model_kind": KIND, "evaluator_name": evaluator_name,
        "tokenizer_name": tokenizer_name, "n_samples": len(samples), "n_captions": len(caps)})
    (out / "meta").mkdir(exist_ok=True)  # the statistics the embeddings were made with
    np.save(out / "meta" / "mean.npy", np.asarray(evaluator.mean, np.float32), allow_pickle=False)
    np.save(out / "meta" / "std.npy", np.asarray(evaluator.std, np.float32), allow_pickle=False)
    torch.save({
        "motion_embeddings": torch.from_numpy(motion_emb), "text_embeddings": torch.from_numpy(text_emb),
        "caption_sample": torch.tensor([i for i, _ in caps], dtype=torch.long),
        "captions": [list(s.captions[0].words) for s in samples],
        "tokens": torch.tensor([t for row in tokens for t in row], dtype=torch.long),
        "token_offsets": torch.from_numpy(offsets.astype(np.int64)), "names": [s.name for s in samples],
    }, out / "model" / "finest.tar")
    return out


def load(folder, device=None) -> Retrieval:
    """A retrieval folder with its evaluator (found beside it or in the registry)."""
    folder = Path(folder)
    opt = checkpoints.read_opt(folder / "opt.txt")
    if not is_retrieval(opt):
        raise checkpoints.CheckpointError(f"{folder}: is not a retrieval baseline (opt.txt model_kind: "
                                          f"{opt.get('model_kind')!r})")
    for key in ("evaluator_name", "tokenizer_name"):
        if not opt.get(key):
            raise checkpoints.CheckpointError(f"{folder / 'opt.txt'}: '{key}' is missing")
    data = checkpoints._torch_load(folder / "model" / "finest.tar")
    need = ("motion_embeddings", "text_embeddings", "caption_sample", "captions", "tokens", "token_offsets", "names")
    missing = [k for k in need if k not in data]
    if missing:
        raise checkpoints.CheckpointError(f"{folder / 'model' / 'finest.tar'}: missing {', '.join(missing)}")
    ev = checkpoints.load(_sibling_or_registry(folder, str(opt["evaluator_name"]), "evaluator"), kind="evaluator",
                          device=device)
    ev.mean, ev.std = load_checkpoint_meta(folder)  # what the stored embeddings were made with
    n = len(data["names"])
    off = data["token_offsets"].tolist()
    flat = data["tokens"].tolist()
    if not (len(data["captions"]) == data["motion_embeddings"].shape[0] == len(off) - 1 == n) \
            or data["motion_embeddings"].shape[1] != ev.model.cfg.dim_coemb_hidden:
        raise checkpoints.CheckpointError(f"{folder / 'model' / 'finest.tar'}: its tables disagree in size with each "
                                          f"other or with the evaluator {ev.path.name}")
    return Retrieval(folder, opt, ev, data["motion_embeddings"].numpy(), data["text_embeddings"].numpy(),
                     data["caption_sample"].numpy(), [list(c) for c in data["captions"]],
                     [flat[off[i]:off[i + 1]] for i in range(n)], list(data["names"]))


def tokenizer_path(r: Retrieval) -> Path:
    return _sibling_or_registry(r.path, str(r.opt["tokenizer_name"]), "tokenizer")


def glove_dir(r: Retrieval) -> Path:
    """The evaluator's word vectors: its own glove/, else a glove/ beside the evaluator or this folder (the
    demo layout), else wherever the registry finds them for the evaluator."""
    from . import registry

    for c in (r.evaluator.path / "glove", r.evaluator.path.parent / "glove", r.path.parent / "glove"):
        if (c / "our_vab_data.npy").is_file():
            return c
    return registry.glove_dir_for(registry.find(str(r.opt["evaluator_name"]), kind="evaluator"))
