"""The inference API the model workers call.

    captions = describe(clips, checkpoint="t2m/M2T_EL4_DL4_NH8_PS", method="beam")   # one word list per clip
    motions = generate(["a person walks forward"], n_samples=3, seed=0)                # joints (T, 22, 3)

Checkpoints are chosen by registry name (registry.py); without one, the official model when installed, else
the shipped demo model (``registry.default_name``); the models they need (tokenizer, word vectors) are
found beside them, loaded once per process and kept (a few at a time). Everything runs batched on the
default device (CUDA when available).

Input rules (each refused with an ``InputError`` or ``MotionFormatError``, both ValueErrors, saying what is
wrong and for which clip or text):
- clips: joints (T, J, 3) or features (T, D) of the checkpoint's data set (HumanML3D 22 / 263, KIT-ML 21 /
  251), finite; joints give T-1 feature frames. At least 4 feature frames (one token); at most
  4·(n_src_position − 2) (392 frames, 19.6 s at 20 fps, for the official model, whose training clips were
  under 200 frames). Feature frames past the last multiple of 4 are dropped, as the official tokenisation.
- texts: non-empty strings with at least one word the model knows. Only the first 200 whitespace-separated
  words are processed, and of the resulting tokens the first 20 are used (the official rule, so a long text
  is truncated, not refused). Text is lower-cased before tokenisation (the vocabulary is lower-case).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch

from worker.motion.dataset import MAX_TEXT_LEN, normalise, text_tensors
from worker.motion.features import features_to_joints, joints_to_features
from worker.motion.io import validate_features, validate_joints
from worker.motion.skeleton import get_skeleton
from worker.motion.text import WordVectorizer, tokenize_batch

from . import checkpoints, decoding, registry, retrieval

MAX_WORDS = 200  # whitespace-separated words of a text that are tokenised at all
METHODS = ("beam", "greedy", "sample")


class InputError(ValueError):
    """Input the models cannot take; the message says which clip or text and why."""


class GenerationError(RuntimeError):
    """The model produced nothing usable (e.g. a motion ended before its first token)."""


TASK_KINDS = {"motion2text": ("motion2text", "retrieval"),
              "text2motion": ("text2motion", "text2motion_transformer", "retrieval", "t2mgpt")}


@dataclass
class Pipeline:
    model: checkpoints.Checkpoint
    tokenizer: checkpoints.Checkpoint
    vectorizer: WordVectorizer

    @property
    def skeleton(self):
        return get_skeleton(self.tokenizer.model.cfg.dim_pose)


def pipeline(name: str, task: str, device=None) -> Pipeline:
    """The models behind checkpoint ``name`` for ``task`` (motion2text or text2motion), loaded once per process
    and device (reloaded when the checkpoint file changes)."""
    entry = registry.find(name, kind=TASK_KINDS[task])
    stamp = entry.weights.stat().st_mtime_ns
    if entry.family == "t2mgpt":  # another family: its own pipeline (worker.t2mgpt.pipeline)
        if task != "text2motion":
            raise checkpoints.CheckpointError(f"{entry.name}: is a T2M-GPT text→motion model; it does not describe")
        return _load_t2mgpt(entry, str(device or decoding.default_device()), stamp)
    if entry.kind == retrieval.KIND:
        return _load_retrieval(entry.path, str(device or decoding.default_device()), stamp)
    return _load_pipeline(entry, task, str(device or decoding.default_device()), stamp)


@dataclass
class RetrievalPipeline:
    """A retrieval baseline with the evaluator it searches with and the tokenizer that decodes its motions."""
    model: retrieval.Retrieval
    tokenizer: checkpoints.Checkpoint
    vectorizer: WordVectorizer

    @property
    def skeleton(self):
        return get_skeleton(self.model.evaluator.model.cfg.dim_pose)


@functools.lru_cache(maxsize=4)
def _load_retrieval(path, device: str, _stamp: int) -> RetrievalPipeline:
    ret = retrieval.load(path, device=device)
    tok = checkpoints.load(retrieval.tokenizer_path(ret), kind="tokenizer", device=device)
    return RetrievalPipeline(ret, tok, WordVectorizer(retrieval.glove_dir(ret)))


@functools.lru_cache(maxsize=2)
def _load_t2mgpt(entry: registry.Entry, device: str, _stamp: int):
    from worker.t2mgpt import pipeline as t2mgpt_pipeline

    return t2mgpt_pipeline.load(entry, device=device)


@functools.lru_cache(maxsize=4)
def _load_pipeline(entry: registry.Entry, task: str, device: str, _stamp: int) -> Pipeline:
    ckpt = checkpoints.load(entry.path, device=device)
    if ckpt.kind not in TASK_KINDS[task]:
        raise checkpoints.CheckpointError(f"{entry.name}: is a {ckpt.kind} checkpoint, not a {task} model")
    tok = checkpoints.load(registry.tokenizer_for(entry).path, kind="tokenizer", device=device)
    cfg = ckpt.model.cfg
    if tok.model.cfg.n_codes != cfg.n_codes:
        raise checkpoints.CheckpointError(f"{entry.name}: expects {cfg.n_codes} motion codes but its tokenizer "
                                          f"{tok.path.name} has {tok.model.cfg.n_codes}")
    vec = WordVectorizer(registry.glove_dir_for(entry))
    if task == "motion2text" and len(vec.words) != cfg.n_words:
        raise checkpoints.CheckpointError(f"{entry.name}: has a {cfg.n_words}-word vocabulary but the word list "
                                          f"found has {len(vec.words)} words")
    if task == "text2motion" and vec.dim != cfg.dim_word:
        raise checkpoints.CheckpointError(f"{entry.name}: takes {cfg.dim_word}-dim word vectors, the ones found "
                                          f"are {vec.dim}-dim")
    return Pipeline(ckpt, tok, vec)


# --- motion → text ----------------------------------------------------------------------------------------

def _clip_list(motion) -> list:
    if isinstance(motion, (np.ndarray, torch.Tensor)):
        return [motion]
    return list(motion)


def _as_features(clip, skeleton, i: int) -> np.ndarray:
    if isinstance(clip, torch.Tensor):
        clip = clip.detach().cpu().numpy()
    arr = np.asarray(clip)
    name = f"clip {i}"
    if arr.ndim == 3:
        joints, sk = validate_joints(arr, name=name)
        if sk != skeleton:
            raise InputError(f"{name}: {sk.name} joints ({sk.n_joints}), but the model works on {skeleton.name} "
                             f"({skeleton.n_joints} joints)")
        return joints_to_features(joints, skeleton)
    features, sk = validate_features(arr, name=name)
    if sk != skeleton:
        raise InputError(f"{name}: {sk.feature_dim}-dim features, but the model works on {skeleton.feature_dim}")
    return features


def describe(motion, *, checkpoint: str | None = None, method: str = "beam", beam_size: int = 2,
             max_len: int = 30, alpha: float = 0.7, top_k: int = 3, temperature: float = 1.0,
             seed: int | None = None, batch_size: int = 64, device=None) -> list[list[str]]:
    """Caption each clip (one array or a list of them): joints (T, J, 3) or raw features (T, D).

    ``method``: "beam" (official: beam 2, length penalty 0.7), "greedy", or "sample" (top-k, temperature,
    seed). ``max_len`` follows the official evaluation: for beam search it is ``max_seq_len``, counting sos
    and eos (30 → at most 28 words); for greedy and sampling it is ``max_steps`` (30 → up to 30 words). Returns, per clip, its caption as the model's words (lemmatised, lower-case;
    join with spaces to display)."""
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    clips = _clip_list(motion)
    if not clips:
        return []
    pipe = pipeline(checkpoint or registry.default_name("motion2text"), "motion2text", device)
    if isinstance(pipe, RetrievalPipeline):
        ev = pipe.model.evaluator
        feats = [_as_features(clip, pipe.skeleton, i) for i, clip in enumerate(clips)]
        short = next((i for i, f in enumerate(feats) if len(f) < ev.model.cfg.unit_length), None)
        if short is not None:
            raise InputError(f"clip {short}: {len(feats[short])} feature frames; at least "
                             f"{ev.model.cfg.unit_length} are needed")
        return pipe.model.describe_normalised([normalise(f, ev.mean, ev.std).astype(np.float32) for f in feats])
    m2t, vq = pipe.model.model, pipe.tokenizer.model
    unit, max_tokens = vq.cfg.unit_length, m2t.cfg.n_src_position - 2
    features = []
    for i, clip in enumerate(clips):
        f = _as_features(clip, pipe.skeleton, i)
        if len(f) < unit:
            raise InputError(f"clip {i}: {len(f)} feature frames; a clip needs at least {unit} (one motion token; "
                             f"{unit + 1} frames of joints)")
        if len(f) // unit > max_tokens:
            raise InputError(f"clip {i}: {len(f)} feature frames; this model describes at most {max_tokens * unit} "
                             f"({max_tokens * unit / pipe.skeleton.fps:.1f} s): crop the clip")
        features.append(f)
    tokens = decoding.features_to_tokens(vq, features, pipe.tokenizer.mean, pipe.tokenizer.std)
    ids = decoding.captions(m2t, tokens, method=method, beam_size=beam_size, max_len=max_len, alpha=alpha,
                            top_k=top_k, temperature=temperature, seed=seed, batch_size=batch_size)
    return [[pipe.vectorizer.itos(w) for w in row] for row in ids]


# --- text → motion ----------------------------------------------------------------------------------------

def text_inputs(texts: list[str], vectorizer: WordVectorizer) -> tuple[torch.Tensor, torch.Tensor]:
    """Validate and tokenise texts → (word vectors (B, 22, dim), caption lengths (B,)), official rules."""
    for i, t in enumerate(texts):
        if not isinstance(t, str):
            raise InputError(f"text {i}: must be a string, not {type(t).__name__}")
        if not t.strip():
            raise InputError(f"text {i}: is empty")
    tokens = tokenize_batch([" ".join(t.split()[:MAX_WORDS]) for t in texts], lowercase=True)
    embs, lens = [], []
    for i, (t, toks) in enumerate(zip(texts, tokens)):
        if not toks:
            raise InputError(f"text {i}: has no words (only numbers or punctuation?): {t[:80]!r}")
        known = [w for w in toks[:MAX_TEXT_LEN] if w.rsplit("/", 1)[0] in vectorizer]
        if not known:
            words = " ".join(w.rsplit("/", 1)[0] for w in toks[:MAX_TEXT_LEN])
            raise InputError(f"text {i}: none of its words is in the model's vocabulary ({words[:120]!r})")
        tt = text_tensors(toks, vectorizer)
        embs.append(tt["word_embs"])
        lens.append(tt["sent_len"])
    return torch.from_numpy(np.stack(embs)), torch.tensor(lens)


def generate(texts, n_samples: int = 1, *, checkpoint: str | None = None, top_k: int | None = 100,
             temperature: float = 1.0, seed: int | None = None, max_tokens: int | None = None, device=None
             ) -> list[list[np.ndarray]]:
    """``n_samples`` motions per text, as joints (4·n_tokens, J, 3) float32 in metres (HumanML3D 20 fps,
    KIT-ML 12.5 fps).

    Official TM2T sampling: top-k 100, at most 49 tokens (196 frames; ``max_tokens=None``), a motion ends at
    the first step whose most likely token is eos. ``temperature`` divides the logits (1 = official); ``seed``
    makes the result reproducible; ``top_k=None`` draws from the whole distribution. A T2M-GPT checkpoint
    goes to its own pipeline (``worker.t2mgpt.pipeline``: a motion ends when the end token is drawn; at most
    50 codes with ``max_tokens=None``; its release samples with ``top_k=None``)."""
    texts = [texts] if isinstance(texts, str) else list(texts)
    if not isinstance(n_samples, int) or n_samples < 1:
        raise InputError(f"n_samples must be a positive integer; got {n_samples!r}")
    if not texts:
        return []
    pipe = pipeline(checkpoint or registry.default_name("text2motion"), "text2motion", device)
    if not isinstance(pipe, (Pipeline, RetrievalPipeline)):  # T2M-GPT
        from worker.t2mgpt import pipeline as t2mgpt_pipeline

        return t2mgpt_pipeline.generate(pipe, texts, n_samples, top_k=top_k, temperature=temperature, seed=seed,
                                        max_tokens=max_tokens)
    max_tokens = 49 if max_tokens is None else max_tokens
    if isinstance(pipe, RetrievalPipeline):
        text_inputs(texts, pipe.vectorizer)  # the same validation as for the models
        tokens = tokenize_batch([" ".join(t.split()[:MAX_WORDS]) for t in texts], lowercase=True)
        ids = pipe.model.motion_tokens(tokens, pipe.vectorizer, n_samples)
        feats = decoding.tokens_to_features(pipe.tokenizer.model, ids, pipe.tokenizer.mean, pipe.tokenizer.std)
        joints = [features_to_joints(f, pipe.skeleton) for f in feats]
        return [joints[i * n_samples:(i + 1) * n_samples] for i in range(len(texts))]
    t2m, vq = pipe.model.model, pipe.tokenizer.model
    positions = getattr(t2m.cfg, "n_trg_position", None)  # the transformer's table; the GRU has no limit
    if not isinstance(max_tokens, int) or not 1 <= max_tokens <= (positions or max_tokens):
        raise InputError(f"max_tokens must be an integer from 1 to {positions or 'any'}; got {max_tokens!r}")
    embs, lens = text_inputs(texts, pipe.vectorizer)
    ids = decoding.motion_tokens(t2m, embs, lens, n_samples, top_k=top_k, temperature=temperature, seed=seed,
                                 max_tokens=max_tokens)
    empty = sorted({i // n_samples for i, t in enumerate(ids) if not t})
    if empty:
        raise GenerationError("the model ends the motion before its first token for "
                              + ", ".join(f"text {i} ({texts[i][:60]!r})" for i in empty) + "; rephrase it")
    feats = decoding.tokens_to_features(vq, ids, pipe.tokenizer.mean, pipe.tokenizer.std)
    joints = [features_to_joints(f, pipe.skeleton) for f in feats]  # metres (KIT-ML features are in mm)
    return [joints[i * n_samples:(i + 1) * n_samples] for i in range(len(texts))]
