"""Data for the training stages: the splits of a HumanML3D-layout folder, word vectors, motion-token files.

Every problem is an error naming the file: the data-set reader (``worker.motion.dataset``) already names a
missing ``texts/`` folder or caption file by split file and line; here an empty split (nothing left after the
official length filter) and missing token files are added.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from worker.motion.dataset import (
    MotionTextDataset,
    load_stats,
    read_split,
    read_token_file,
    text_tensors,
    token_slice,
)
from worker.motion.text import WordVectorizer

from .caption_metrics import reference_string
from .loop import TrainError


def dataset_name(dim: int) -> str:
    """'t2m' (HumanML3D, 263-dim features) or 'kit' (251)."""
    return {263: "t2m", 251: "kit"}.get(int(dim), "t2m")


def open_split(data, split: str, *, mean=None, std=None, vectorizer=None) -> MotionTextDataset:
    """One split with the official filters; refuses a split with no usable sample."""
    ds = MotionTextDataset(data, split, mean=mean, std=std, vectorizer=vectorizer)
    if len(ds) == 0:
        listed = len(read_split(ds.split_path))
        raise TrainError(f"{ds.split_path}: none of its {listed} clips is usable "
                         f"({ds.min_motion_len} <= frames < {ds.max_motion_len} with a caption; skipped: "
                         f"{', '.join(f'{k} {v}' for k, v in ds.skipped.items() if v) or 'none'})")
    return ds


def data_stats(data) -> tuple[np.ndarray, np.ndarray]:
    return load_stats(data)


def vectorizer_for(data, glove: str | None = None) -> WordVectorizer:
    """Word vectors: ``--glove`` when given, else the data set's own ``glove/`` (MotionEval-Synth writes one)."""
    folder = Path(glove) if glove else Path(data) / "glove"
    if not (folder / "our_vab_data.npy").is_file():
        raise TrainError(f"{folder}: no word vectors (our_vab_data.npy, _words.pkl, _idx.pkl); pass --glove "
                         f"with the official glove/ folder")
    return WordVectorizer(folder)


@dataclass
class TextTokenSample:
    """One caption with the motion tokens of its clip (all tokenisation passes) and its text tensors."""
    name: str
    token_lines: list[list[int]]
    word_embs: np.ndarray  # (22, dim)
    sent_len: int
    word_ids: np.ndarray  # (22,) text ids, pad past sent_len
    caption: str


def _token_lines(ds: MotionTextDataset, token_dir, n_codes: int):
    """(sample, its token lines) for each sample of a split: a whole clip's lines, a sub-segment's slice of
    them (seconds × 5); sub-segments left with no token are skipped."""
    token_dir = Path(token_dir)
    if not token_dir.is_dir():
        raise TrainError(f"{token_dir}: no motion-token folder (run python -m worker.train.tokenize first)")
    cache: dict[str, list[list[int]]] = {}
    for s in ds:
        if s.clip_id not in cache:
            cache[s.clip_id] = read_token_file(token_dir / f"{s.clip_id}.txt", n_codes)
        lines = cache[s.clip_id]
        if s.name != s.clip_id:
            cut = token_slice(s.start, s.end)
            lines = [line for line in (line[cut] for line in lines) if line]
            if not lines:
                continue
        yield s, lines


def text_token_samples(ds: MotionTextDataset, token_dir, n_codes: int) -> list[TextTokenSample]:
    """Caption ↔ motion-token pairs of a split (the official TextMotionTokenDataset, one entry per caption)."""
    out = []
    for s, lines in _token_lines(ds, token_dir, n_codes):
        for cap in s.captions:
            tt = text_tensors(cap.tokens, ds.vectorizer, ds.max_text_len)
            out.append(TextTokenSample(s.name, lines, tt["word_embs"], tt["sent_len"], tt["word_ids"],
                                       cap.caption))
    if not out:
        raise TrainError(f"{ds.split_path}: no caption with motion tokens in {token_dir}")
    return out


def motion_references(ds: MotionTextDataset, token_dir, n_codes: int) -> list[tuple[list[int], list[str]]]:
    """One entry per motion of a split: its first tokenisation pass and its captions as reference strings
    (the words of ``word/POS``, as the caption metrics take them)."""
    return [(lines[0], [reference_string(c.tokens) for c in s.captions])
            for s, lines in _token_lines(ds, token_dir, n_codes)]


def motion_ids(tokens: list[int], n_codes: int, length: int) -> np.ndarray:
    """[sos] + tokens + [eos], padded to ``length`` with pad (codes n, n+1, n+2)."""
    tokens = list(tokens)[: length - 2]
    ids = [n_codes, *tokens, n_codes + 1]
    return np.array(ids + [n_codes + 2] * (length - len(ids)), dtype=np.int64)
