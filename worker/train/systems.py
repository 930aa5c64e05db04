"""The systems an evaluation scores, loaded by registry name or folder: TM2T models and retrieval baselines,
behind two small interfaces that work on the data set's own tokenised captions and raw features.

    t2m = text_to_motion("t2m/T2M_Seq2Seq_NML1_Ear_SME0_N")   # or a folder path
    feats = t2m.motions(token_lists, n_samples=1, seed=0)      # raw features per (text, sample); None = empty
    m2t = motion_to_text("path/to/M2T_demo")
    words = m2t.captions(raw_features)                         # word lists (official beam search)
    base = RandomTokens("demo/tokenizer")                      # a motion baseline with a meaningful FID
    feats = base.motions([120, 64], rng)                       # decoded from uniformly random codebook ids
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from worker.motion.dataset import normalise, text_tensors
from worker.motion.text import WordVectorizer
from worker.tm2t import checkpoints, decoding, registry, retrieval


def entry_for(name: str) -> tuple[registry.Entry, Path]:
    """(registry entry, root it was found under): a folder path is looked up among its siblings."""
    path = Path(name)
    if (path / "opt.txt").is_file() or path.is_dir():
        root = path.resolve().parent
        entries = registry.discover(root)
        if path.name in entries:
            return entries[path.name], root
        if (path / "opt.txt").is_file():
            raise checkpoints.CheckpointError(f"{path}: has opt.txt but no model/finest.tar")
    entry = registry.find(name)
    return entry, getattr(entry, "root", None) or registry.checkpoints_root()


def _glove(entry: registry.Entry, root: Path) -> WordVectorizer:
    return WordVectorizer(registry.glove_dir_for(entry, root))


class TM2TTextToMotion:
    def __init__(self, entry: registry.Entry, root: Path, device):
        self.name = entry.name
        self.ckpt = checkpoints.load(entry.path, device=device)
        if self.ckpt.kind not in ("text2motion", "text2motion_transformer"):
            raise checkpoints.CheckpointError(f"{entry.path}: is a {self.ckpt.kind} checkpoint, not a text2motion model")
        self.tok = checkpoints.load(registry.tokenizer_for(entry, root).path, kind="tokenizer", device=device)
        self.vec = _glove(entry, root)

    def motions(self, token_lists: list[list[str]], n_samples: int = 1, seed: int | None = None,
                top_k: int = 100) -> list[np.ndarray | None]:
        rows = [text_tensors(t, self.vec) for t in token_lists]
        embs = torch.from_numpy(np.stack([r["word_embs"] for r in rows]))
        lens = torch.tensor([r["sent_len"] for r in rows])
        ids = decoding.motion_tokens(self.ckpt.model, embs, lens, n_samples, top_k=top_k, seed=seed)
        return _decode(self.tok, ids)


class RetrievalTextToMotion:
    def __init__(self, entry: registry.Entry, device):
        self.name = entry.name
        self.ret = retrieval.load(entry.path, device=device)
        self.tok = checkpoints.load(retrieval.tokenizer_path(self.ret), kind="tokenizer", device=device)
        self.vec = WordVectorizer(retrieval.glove_dir(self.ret))

    def motions(self, token_lists, n_samples: int = 1, seed: int | None = None, top_k: int = 100):
        return _decode(self.tok, self.ret.motion_tokens(token_lists, self.vec, n_samples))


class T2MGPTTextToMotion:
    """A T2M-GPT transformer (worker.t2mgpt). The corpus text encoder of the demo models reads the data set's
    word vectors as TM2T's models do; a CLIP-conditioned one reads the caption's words joined by spaces (the
    release's evaluation gives CLIP the raw caption, which the evaluation items do not carry)."""

    def __init__(self, entry: registry.Entry, root: Path, device):
        from worker.t2mgpt import pipeline

        self.name = entry.name
        self.pipe = pipeline.load(entry, device=device or "cpu", root=root)

    def motions(self, token_lists: list[list[str]], n_samples: int = 1, seed: int | None = None,
                top_k: int | None = None) -> list[np.ndarray | None]:
        from worker.t2mgpt import pipeline, text

        if self.pipe.clip is not None:
            feats = self.pipe.clip([" ".join(w.rsplit("/", 1)[0] for w in t) for t in token_lists])
        else:
            embs, lens = text.token_list_inputs(token_lists, self.pipe.vectorizer)
            feats = pipeline.encode_word_inputs(self.pipe, embs, lens)
        ids = pipeline.motion_tokens(self.pipe, feats, n_samples, top_k=top_k, seed=seed)
        keep = [i for i, t in enumerate(ids) if t]
        decoded = pipeline.decode(self.pipe.vq, [ids[i] for i in keep])
        out: list[np.ndarray | None] = [None] * len(ids)
        for i, f in zip(keep, decoded):
            out[i] = f
        return out


def _decode(tok: checkpoints.Checkpoint, ids: list[list[int]]) -> list[np.ndarray | None]:
    keep = [i for i, t in enumerate(ids) if t]
    feats = decoding.tokens_to_features(tok.model, [ids[i] for i in keep], tok.mean, tok.std) if keep else []
    out: list[np.ndarray | None] = [None] * len(ids)
    for i, f in zip(keep, feats):
        out[i] = f
    return out


class TM2TMotionToText:
    def __init__(self, entry: registry.Entry, root: Path, device):
        self.name = entry.name
        self.ckpt = checkpoints.load(entry.path, kind="motion2text", device=device)
        self.tok = checkpoints.load(registry.tokenizer_for(entry, root).path, kind="tokenizer", device=device)
        self.vec = _glove(entry, root)

    def captions(self, features: list[np.ndarray], method: str = "beam") -> list[list[str]]:
        unit, limit = self.tok.model.cfg.unit_length, self.ckpt.model.cfg.n_src_position - 2
        feats = [f[: limit * unit] for f in features]
        tokens = decoding.features_to_tokens(self.tok.model, feats, self.tok.mean, self.tok.std)
        ids = decoding.captions(self.ckpt.model, tokens, method=method)
        return [[self.vec.itos(w) for w in row] for row in ids]


class RetrievalMotionToText:
    def __init__(self, entry: registry.Entry, device):
        self.name = entry.name
        self.ret = retrieval.load(entry.path, device=device)

    def captions(self, features: list[np.ndarray], method: str = "beam") -> list[list[str]]:
        ev = self.ret.evaluator
        return self.ret.describe_normalised([normalise(f, ev.mean, ev.std).astype(np.float32) for f in features])


def random_token_lists(frame_lengths, n_codes: int, unit_length: int, rng: np.random.Generator) -> list[list[int]]:
    """Per length, uniformly random codebook ids covering it (length // unit_length, at least one)."""
    return [rng.integers(0, n_codes, max(1, int(n) // unit_length)).tolist() for n in frame_lengths]


class RandomTokens:
    """The FID baseline: motions the tokenizer decodes from uniformly random codebook ids, as long as the
    ground-truth motions. They move like the tokenizer's motion pieces, in no order: a generator that learnt
    nothing about how motions unfold lands here, whatever its R-precision."""

    def __init__(self, name: str, device=None):
        entry, _ = entry_for(name)
        self.name = "random tokens"
        self.tok = checkpoints.load(entry.path, kind="tokenizer", device=device)

    def motions(self, frame_lengths, rng: np.random.Generator) -> list[np.ndarray]:
        cfg = self.tok.model.cfg
        ids = random_token_lists(frame_lengths, cfg.n_codes, cfg.unit_length, rng)
        return decoding.tokens_to_features(self.tok.model, ids, self.tok.mean, self.tok.std)


def text_to_motion(name: str, device=None):
    entry, root = entry_for(name)
    if entry.family == "t2mgpt":
        return T2MGPTTextToMotion(entry, root, device)
    if entry.kind == retrieval.KIND:
        return RetrievalTextToMotion(entry, device)
    return TM2TTextToMotion(entry, root, device)


def motion_to_text(name: str, device=None):
    entry, root = entry_for(name)
    if entry.kind == retrieval.KIND:
        return RetrievalMotionToText(entry, device)
    return TM2TMotionToText(entry, root, device)
