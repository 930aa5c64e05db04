"""MotionEval-Synth as a data set in the official HumanML3D layout.

``write_corpus`` generates the clips (in parallel when ``jobs`` > 1), passes each through the project's
own feature pipeline (:func:`worker.motion.features.joints_to_features`, then ``features_to_joints`` for
``new_joints/`` exactly as the official files are made) and writes::

    new_joints/<id>.npy       (T-1, 22, 3) float32
    new_joint_vecs/<id>.npy   (T-1, 263) float32
    texts/<id>.txt            3 lines: caption#word/POS ...#0.0#0.0   (POS tags by worker.motion.text)
    train.txt val.txt test.txt train_val.txt all.txt
    Mean.npy Std.npy          over all clips; Std averaged per feature block (official cal_mean_variance)
    glove/our_vab_{data.npy,words.pkl,idx.pkl}   the corpus's own 300-d word vectors (see .vectors)
    corpus_stats.json         size, primitive counts, measured physical sanity, caption variety, timing

Everything but the ``timing`` entry of corpus_stats.json is a pure function of (n_clips, seed, splits):
the bytes do not depend on ``jobs``.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import time
from collections import Counter
from pathlib import Path

import numpy as np

from .. import io as motion_io
from ..features import feature_slices, features_to_joints, joints_to_features
from ..skeleton import HUMANML3D
from ..text import tokenize_batch, write_glove_dir
from . import metrics
from .captions import describe
from .clip import clip_name, clip_seed, make_clip, sample_plan  # the naming lives with the clip (no text)
from .segments import sample_style
from .vectors import DIM, train_vectors

GENERATOR_VERSION = 1
DEFAULT_CLIPS = 3000


def make_corpus(n_clips: int, seed: int = 0):
    """Yield the corpus's clips in order (names 000000, 000001, ...)."""
    for i in range(n_clips):
        yield make_clip(clip_seed(seed, i), name=clip_name(i))


def split_names(names: list[str], seed: int, splits=(0.8, 0.1, 0.1)) -> dict[str, list[str]]:
    """Seeded random train/val/test split (sizes rounded, every clip in exactly one split)."""
    fr = np.asarray(splits, dtype=np.float64)
    if fr.shape != (3,) or np.any(fr < 0) or fr.sum() <= 0:
        raise ValueError(f"splits must be three non-negative fractions, got {splits!r}")
    fr = fr / fr.sum()
    n = len(names)
    perm = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5917])).permutation(n)
    n_train = round(fr[0] * n)
    n_val = round(fr[1] * n) if n - n_train > 0 else 0
    n_val = min(n_val, n - n_train)
    parts = {"train": perm[:n_train], "val": perm[n_train:n_train + n_val], "test": perm[n_train + n_val:]}
    return {k: [names[i] for i in sorted(v)] for k, v in parts.items()}


# --- statistics --------------------------------------------------------------------------------------------------
class RunningMoments:
    """Mean and population variance over rows, merged clip by clip (Chan et al.) in a fixed order."""

    def __init__(self, dim: int):
        self.n = 0
        self.mean = np.zeros(dim)
        self.m2 = np.zeros(dim)

    def add(self, n: int, mean: np.ndarray, m2: np.ndarray) -> None:
        if n == 0:
            return
        total = self.n + n
        delta = mean - self.mean
        self.mean = self.mean + delta * (n / total)
        self.m2 = self.m2 + m2 + delta ** 2 * (self.n * n / total)
        self.n = total

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.m2 / max(self.n, 1))


def block_averaged_std(std: np.ndarray, skeleton=HUMANML3D) -> np.ndarray:
    """The official ``cal_mean_variance``: every feature block's std replaced by the block's mean std."""
    out = np.asarray(std, dtype=np.float64).copy()
    for sl in feature_slices(skeleton).values():
        out[sl] = out[sl].mean()
    return out


# --- a chunk of clips ---------------------------------------------------------------------------------------------------
CHUNK = 12  # clips per job: their captions are POS-tagged in one spaCy batch


def text_line(caption: str, tokens: list[str]) -> str:
    return f"{caption}#{' '.join(tokens)}#0.0#0.0"


def _process(job: tuple[str, int, int, int]) -> list[dict]:
    """Generate clips ``first`` .. ``first + count - 1``, write their files, return their statistics."""
    out_dir, first, count, seed = job
    out = Path(out_dir)
    clips = [make_clip(clip_seed(seed, i), name=clip_name(i)) for i in range(first, first + count)]
    tagged = iter(tokenize_batch([c for clip in clips for c in clip.captions]))
    results = []
    for clip in clips:
        feats = joints_to_features(clip.joints, HUMANML3D)
        joints = features_to_joints(feats, HUMANML3D)
        motion_io.save_features(out / "new_joint_vecs" / f"{clip.name}.npy", feats)
        motion_io.save_joints(out / "new_joints" / f"{clip.name}.npy", joints)
        tokens = [next(tagged) for _ in clip.captions]
        with open(out / "texts" / f"{clip.name}.txt", "w", encoding="utf-8", newline="\n") as fh:
            fh.write("".join(text_line(c, t) + "\n" for c, t in zip(clip.captions, tokens)))
        f64 = feats.astype(np.float64)
        mean = f64.mean(axis=0)
        results.append({
            "name": clip.name,
            "frames": len(feats),
            "kinds": [p["kind"] for p in clip.primitives],
            "captions": clip.captions,
            "templates": clip.templates,
            "tokens": tokens,
            "moments": (len(f64), mean, ((f64 - mean) ** 2).sum(axis=0)),
            "skate": metrics.foot_skate_sums(joints, floor=0.0),
            "bone_std": metrics.bone_length_std(joints),
            "bone_err": metrics.bone_length_error(joints),
            "min_height": float(clip.joints[..., 1].min()),
        })
    return results


def lexicon_words(n_plans: int = 2000, seed: int = 20240601) -> list[str]:
    """Every surface word the caption grammar produced for ``n_plans`` random plans (no motion is made):
    the word list the tokeniser is run on so that the vectors cover words a given corpus never used."""
    rng = np.random.default_rng(seed)
    style = sample_style(rng)
    seen: set[str] = set()
    for _ in range(n_plans):
        plan = sample_plan(rng, style)
        records = [{"kind": k, **p} for k, p in plan]
        texts, _ = describe(records, rng, 3)
        for t in texts:
            seen.update(w for w in t.replace("-", "").replace(",", " ").replace(".", " ").split() if w.isalpha())
    return sorted(seen)


# --- the corpus -------------------------------------------------------------------------------------------------------------
def _cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children (the pool's workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _pool(jobs: int):
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    return ctx.Pool(jobs)


def write_corpus(out_dir, n_clips: int = DEFAULT_CLIPS, seed: int = 0, progress: bool = True,
                 splits=(0.8, 0.1, 0.1), jobs: int = 1) -> dict:
    """Write the corpus (see the module docstring) and return its statistics (also in corpus_stats.json)."""
    if n_clips < 1:
        raise ValueError("n_clips must be at least 1")
    t_start, cpu_start = time.perf_counter(), _cpu_seconds()
    out = Path(out_dir)
    for sub in ("new_joints", "new_joint_vecs", "texts"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    names = [clip_name(i) for i in range(n_clips)]
    parts = split_names(names, seed, splits)
    from ..text import load_nlp

    load_nlp()  # once, before the workers fork
    work = [(str(out), i, min(CHUNK, n_clips - i), seed) for i in range(0, n_clips, CHUNK)]
    jobs = max(1, min(int(jobs), len(work)))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_clips, unit="clip", desc="MotionEval-Synth", smoothing=0.05)
    results = []
    pool = _pool(jobs) if jobs > 1 else None
    try:
        for chunk in (pool.imap(_process, work) if pool is not None else map(_process, work)):
            results.extend(chunk)
            if bar is not None:
                bar.update(len(chunk))
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        if bar is not None:
            bar.close()
    t_clips = time.perf_counter() - t_start

    moments = RunningMoments(HUMANML3D.feature_dim)
    skate = Counter()
    for r in results:
        moments.add(*r["moments"])
        skate.update(r["skate"])
    mean = moments.mean.astype(np.float32)
    std = block_averaged_std(moments.std).astype(np.float32)
    np.save(out / "Mean.npy", mean, allow_pickle=False)
    np.save(out / "Std.npy", std, allow_pickle=False)
    for split, members in parts.items():
        (out / f"{split}.txt").write_text("".join(f"{m}\n" for m in members), encoding="utf-8")
    (out / "train_val.txt").write_text("".join(f"{m}\n" for m in sorted(parts["train"] + parts["val"])),
                                       encoding="utf-8")
    (out / "all.txt").write_text("".join(f"{m}\n" for m in names), encoding="utf-8")

    sentences = [[t.rsplit("/", 1)[0] for t in toks] for r in results for toks in r["tokens"]]
    lexicon = [t.rsplit("/", 1)[0] for toks in tokenize_batch(lexicon_words()) for t in toks]
    words, vectors = train_vectors(sentences, extra_words=lexicon, seed=seed)
    write_glove_dir(out / "glove", words, vectors)
    t_total, cpu_total = time.perf_counter() - t_start, _cpu_seconds() - cpu_start

    captions = [c for r in results for c in r["captions"]]
    templates = {k for r in results for k in r["templates"]}
    frames = np.array([r["frames"] for r in results])
    kinds = Counter(k for r in results for k in r["kinds"])
    stats = {
        "generator": f"MotionEval-Synth v{GENERATOR_VERSION}",
        "seed": int(seed),
        "clips": int(n_clips),
        "splits": {k: len(v) for k, v in parts.items()},
        "frames": {"total": int(frames.sum()), "mean": round(float(frames.mean()), 2), "min": int(frames.min()),
                   "max": int(frames.max())},
        "hours": round(float(frames.sum()) / HUMANML3D.fps / 3600, 3),
        "primitives": dict(sorted(kinds.items())),
        "primitives_per_clip": {str(k): v for k, v in sorted(Counter(len(r["kinds"]) for r in results).items())},
        "physical": {
            **{k: round(v, 4) if isinstance(v, float) else v for k, v in metrics.summarise_skate(skate).items()},
            "bone_length_std_max_m": float(max(r["bone_std"] for r in results)),
            "bone_length_error_max_m": float(max(r["bone_err"] for r in results)),
            "min_joint_height_m": float(min(r["min_height"] for r in results)),
            "definitions": "see worker/motion/synth/metrics.py",
        },
        "captions": {
            "total": len(captions),
            "distinct": len(set(captions)),
            "distinct_ratio": round(len(set(captions)) / len(captions), 4),
            "vocabulary_corpus": len({w for s in sentences for w in s}),
            "templates_distinct": len(templates),
            "verb_phrase_templates": len({vp for k in templates for vp in k.split("|")[1:]}),
            "connective_templates": len({k.split("|")[0] for k in templates}),
            "mean_words": round(float(np.mean([len(s) for s in sentences])), 2),
        },
        "word_vectors": {"words": len(words), "dim": DIM, "method": "PPMI (window 4, 1/d, cds 0.75) + truncated SVD, "
                         "random orthonormal projection to 300 dims, norm 6; see worker/motion/synth/vectors.py"},
        "timing": {"seconds": round(t_total, 2), "clips_seconds": round(t_clips, 2),
                   "cpu_seconds": round(cpu_total, 2), "jobs": jobs, "cpus": os.cpu_count(),
                   "load_average": round(os.getloadavg()[0], 2)},
    }
    (out / "corpus_stats.json").write_text(json.dumps(stats, indent=2) + "\n", encoding="utf-8")
    return stats
