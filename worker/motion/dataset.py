"""Reader for the official HumanML3D / KIT-ML layout, with the official loading rules.

Layout (``root`` = e.g. ``dataset/HumanML3D``)::

    new_joint_vecs/<id>.npy   (T, 263|251) float32 features
    new_joints/<id>.npy       (T, 22|21, 3) joints
    texts/<id>.txt            one caption per line: caption#word/POS word/POS ...#start#end
    train.txt val.txt test.txt train_val.txt all.txt   one id per line
    Mean.npy Std.npy          (D,) data-set statistics (Std averaged per feature block)

Rules (TM2T / T2M ``Text2MotionDataset(V2)``): a clip is kept when 40 <= frames < 200 (KIT: 24), checked
*before* its captions are read (a clip outside the range loses its sub-segments too). A caption whose
start/end are both 0 (or NaN) describes the whole clip; any other pair makes a separate sample of
``motion[int(start*20):int(end*20)]`` (x20 for both data sets) carrying only that caption, kept under the
same length rule; motion-token lists are sliced ``[int(start*5):int(end*5)]``. The official code names
segments with a random letter (``'X_' + id``); here the letters are assigned in order (A_, B_, ...), so the
reader is deterministic. Unlike the official code (which silently skips clips whose files fail to parse),
every problem is an error naming the file and the line.

Longer than the project's ~400 lines on purpose: the official loading rules (lengths, sub-segments, crops,
text tensors, statistics) are one contract that reads best in one place.
"""
from __future__ import annotations

import math
import string
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .io import MotionFormatError, load_array
from .skeleton import HUMANML3D, KIT, Skeleton, get_skeleton

__all__ = [
    "FEAT_BIAS",
    "Caption",
    "DatasetError",
    "EvalItem",
    "MotionSample",
    "MotionTextDataset",
    "checkpoint_std",
    "crop_length",
    "denormalise",
    "frame_slice",
    "load_checkpoint_meta",
    "load_stats",
    "normalise",
    "parse_text_line",
    "read_split",
    "read_text_file",
    "read_token_file",
    "text_tensors",
    "token_segment_name",
    "token_slice",
]

FEAT_BIAS = 5.0
MAX_MOTION_LEN = 200  # exclusive upper bound on frames
MAX_MOTION_LENGTH = 196  # frames a model sees (padding length)
UNIT_LENGTH = 4
MAX_TEXT_LEN = 20
FRAMES_PER_SECOND_TAG = 20  # start/end seconds -> frames (both data sets)
TOKENS_PER_SECOND_TAG = 5  # start/end seconds -> motion tokens (20 fps / 4)


class DatasetError(MotionFormatError):
    """A data-set file that breaks the official layout; the message names the file and line."""

    def __init__(self, message: str, *, path=None, line: int | None = None):
        where = str(path) if path is not None else None
        if where and line is not None:
            where = f"{where}, line {line}"
        self.path, self.line = path, line
        super().__init__(message, name=where)


@dataclass(frozen=True)
class Caption:
    caption: str
    tokens: list[str]  # "word/POS"
    start: float = 0.0  # seconds; 0/0 = whole clip
    end: float = 0.0
    line: int | None = None

    @property
    def whole_clip(self) -> bool:
        return self.start == 0.0 and self.end == 0.0

    @property
    def words(self) -> list[str]:
        return [t.rsplit("/", 1)[0] for t in self.tokens]


@dataclass
class MotionSample:
    name: str  # id, or segment name (A_<id>, ...)
    clip_id: str
    motion: np.ndarray  # (L, D) float32, not normalised
    captions: list[Caption]
    start: float = 0.0
    end: float = 0.0

    @property
    def length(self) -> int:
        return len(self.motion)


@dataclass
class EvalItem:
    """What the official evaluation loader (Text2MotionDatasetV2) returns for one sample."""
    word_embs: np.ndarray | None  # (22, 300) or None without a vectorizer
    pos_ohot: np.ndarray | None  # (22, 15)
    caption: str
    sent_len: int
    motion: np.ndarray  # (max_motion_length, D) normalised, zero-padded
    m_length: int
    tokens: str  # '_'.join(padded tokens)
    name: str = ""
    token_list: list[str] = field(default_factory=list)


# --- captions -------------------------------------------------------------------------------------------
def parse_text_line(line: str, *, path=None, lineno: int | None = None) -> Caption:
    """``caption#word/POS word/POS ...#start#end``; NaN start/end count as 0."""
    raw = line.rstrip("\r\n")
    parts = raw.strip().rsplit("#", 3)
    if len(parts) < 4:
        raise DatasetError(
            f"truncated caption line: expected 'caption#word/POS ...#start#end' (4 fields separated by '#'), "
            f"found {len(parts)}", path=path, line=lineno)
    caption, tok, f_tag, to_tag = parts
    caption = caption.strip()
    if not caption:
        raise DatasetError("empty caption", path=path, line=lineno)
    tokens = tok.split(" ")
    if not tok.strip() or any(not t or "/" not in t for t in tokens):
        bad = next((t for t in tokens if not t or "/" not in t), "")
        raise DatasetError(f"malformed tokens: every token must be 'word/POS' (found {bad!r})", path=path, line=lineno)
    try:
        start, end = float(f_tag), float(to_tag)
    except ValueError:
        raise DatasetError(f"start/end must be numbers of seconds, found {f_tag!r} and {to_tag!r}",
                           path=path, line=lineno) from None
    start = 0.0 if math.isnan(start) else start
    end = 0.0 if math.isnan(end) else end
    if math.isinf(start) or math.isinf(end) or start < 0 or end < 0:
        raise DatasetError(f"start/end must be finite and non-negative, found {f_tag} and {to_tag}",
                           path=path, line=lineno)
    return Caption(caption, tokens, start, end, lineno)


def _decode_lines(data: bytes, path) -> list[str]:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        lineno = data[:exc.start].count(b"\n") + 1
        raise DatasetError(f"not UTF-8 text (byte {data[exc.start]:#04x} at offset {exc.start})",
                           path=path, line=lineno) from None
    text = text.removeprefix("\ufeff")
    return text.split("\n")


def read_text_file(path, problems: list[str] | None = None) -> list[Caption]:
    """All captions of one ``texts/<id>.txt``; blank lines are ignored, an empty file is an error.
    With a ``problems`` list, bad lines are recorded there and skipped instead of raising."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError("caption file not found", path=path)
    lines = _decode_lines(path.read_bytes(), path)
    caps = []
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            caps.append(parse_text_line(line, path=path, lineno=i))
        except DatasetError as exc:
            if problems is None:
                raise
            problems.append(str(exc))
    if not caps:
        raise DatasetError("caption file is empty (no caption lines)", path=path, line=1)
    return caps


def frame_slice(start: float, end: float) -> slice:
    """Frames of a sub-segment caption (seconds x 20, both data sets)."""
    return slice(int(start * FRAMES_PER_SECOND_TAG), int(end * FRAMES_PER_SECOND_TAG))


def token_slice(start: float, end: float) -> slice:
    """Motion tokens of a sub-segment caption (seconds x 5)."""
    return slice(int(start * TOKENS_PER_SECOND_TAG), int(end * TOKENS_PER_SECOND_TAG))


def token_segment_name(clip_id: str, start: float, end: float) -> str:
    """Sample name the official token data sets give a sub-segment caption: '%s_%f_%f'."""
    return f"{clip_id}_{start:f}_{end:f}"


def read_token_file(path, n_codes: int = 1024) -> list[list[int]]:
    """A motion-token file (``<VQ name>/<id>.txt``: one line of space-separated code ids per tokenisation
    pass, officially 5). Ids must be 0 <= id < n_codes."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError("token file not found", path=path)
    out = []
    for i, line in enumerate(_decode_lines(path.read_bytes(), path), 1):
        if not line.strip():
            continue
        try:
            ids = [int(x) for x in line.split()]
        except ValueError:
            raise DatasetError("motion tokens must be integers separated by spaces", path=path, line=i) from None
        bad = next((x for x in ids if not 0 <= x < n_codes), None)
        if bad is not None:
            raise DatasetError(f"token {bad} is outside the codebook (0..{n_codes - 1})", path=path, line=i)
        out.append(ids)
    if not out:
        raise DatasetError("token file is empty", path=path, line=1)
    return out


def read_split(path) -> list[tuple[str, int]]:
    """(id, line number) for every non-blank line of a split file."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError("split file not found", path=path)
    out = []
    for i, line in enumerate(_decode_lines(path.read_bytes(), path), 1):
        name = line.strip()
        if not name:
            continue
        if "/" in name or "\\" in name or name.startswith(".") or any(c.isspace() for c in name):
            raise DatasetError(f"invalid clip id {name!r}", path=path, line=i)
        out.append((name, i))
    if not out:
        raise DatasetError("split file lists no ids", path=path, line=1)
    return out


# --- normalisation --------------------------------------------------------------------------------------
def checkpoint_std(std, feat_bias: float = FEAT_BIAS) -> np.ndarray:
    """The std a trained checkpoint saves in ``meta/std.npy``: data-set Std with the 4 root entries and the
    4 contact entries divided by ``feat_bias`` (5)."""
    s = np.array(std, dtype=np.float32, copy=True)
    s[0:4] = s[0:4] / feat_bias
    s[-4:] = s[-4:] / feat_bias
    return s


def normalise(motion, mean, std) -> np.ndarray:
    """(x - mean) / std in float64, like the official loaders."""
    return (np.asarray(motion, dtype=np.float64) - np.asarray(mean, np.float64)) / np.asarray(std, np.float64)


def denormalise(motion, mean, std) -> np.ndarray:
    return np.asarray(motion, dtype=np.float64) * np.asarray(std, np.float64) + np.asarray(mean, np.float64)


def _load_vector(path, dims=(263, 251)) -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise DatasetError("statistics file not found", path=path)
    a = load_array(path, name=str(path))
    if a.ndim != 1 or a.shape[0] not in dims:
        raise DatasetError(f"expected a ({' or '.join(map(str, dims))},) vector, found shape {a.shape}", path=path)
    if not np.all(np.isfinite(a)):
        raise DatasetError("contains NaN or infinite values", path=path)
    return a.astype(np.float32)


def load_stats(root) -> tuple[np.ndarray, np.ndarray]:
    """(Mean.npy, Std.npy) of a data-set folder."""
    root = Path(root)
    mean, std = _load_vector(root / "Mean.npy"), _load_vector(root / "Std.npy")
    if mean.shape != std.shape:
        raise DatasetError(f"Mean.npy has {mean.shape[0]} entries but Std.npy {std.shape[0]}", path=root)
    if np.any(std <= 0):
        raise DatasetError("Std.npy has entries <= 0", path=root / "Std.npy")
    return mean, std


def load_checkpoint_meta(ckpt_dir) -> tuple[np.ndarray, np.ndarray]:
    """(meta/mean.npy, meta/std.npy) of a checkpoint folder -- the statistics models must be fed with."""
    meta = Path(ckpt_dir) / "meta"
    mean, std = _load_vector(meta / "mean.npy"), _load_vector(meta / "std.npy")
    if mean.shape != std.shape:
        raise DatasetError(f"meta/mean.npy has {mean.shape[0]} entries but meta/std.npy {std.shape[0]}", path=meta)
    return mean, std


# --- text tensors ---------------------------------------------------------------------------------------
def text_tensors(tokens: list[str], vectorizer=None, max_text_len: int = MAX_TEXT_LEN) -> dict:
    """The official text-side tensors for a caption's ``word/POS`` tokens.

    Fewer than ``max_text_len`` tokens: ``['sos/OTHER'] + tokens + ['eos/OTHER']``, ``sent_len`` = that
    length, padded with ``'unk/OTHER'`` to ``max_text_len + 2``; otherwise the first ``max_text_len`` tokens
    with sos/eos (sent_len 22). With a vectorizer: ``word_embs`` (22, 300), ``pos_ohot`` (22, 15), and
    ``word_ids`` (22,) where ids past sent_len are the text pad id (``len(vocab)``, 4199 officially)."""
    tokens = list(tokens)
    if len(tokens) < max_text_len:
        tokens = ["sos/OTHER", *tokens, "eos/OTHER"]
        sent_len = len(tokens)
        tokens = tokens + ["unk/OTHER"] * (max_text_len + 2 - sent_len)
    else:
        tokens = ["sos/OTHER", *tokens[:max_text_len], "eos/OTHER"]
        sent_len = len(tokens)
    out = {"tokens": tokens, "sent_len": sent_len}
    if vectorizer is not None:
        embs, ohots = zip(*(vectorizer[t] for t in tokens))
        out["word_embs"] = np.stack(embs).astype(np.float32)
        out["pos_ohot"] = np.stack(ohots).astype(np.float32)
        if hasattr(vectorizer, "word_id"):
            ids = [vectorizer.word_id(t) for t in tokens]
            pad = vectorizer.pad_id
            out["word_ids"] = np.array([i if k < sent_len else pad for k, i in enumerate(ids)], dtype=np.int64)
    return out


def crop_length(length: int, coin: str, unit_length: int = UNIT_LENGTH) -> int:
    """Official eval crop: 'single' -> (L // u) * u, 'double' -> (L // u - 1) * u."""
    if coin == "single":
        return (length // unit_length) * unit_length
    if coin == "double":
        return (length // unit_length - 1) * unit_length
    raise ValueError(f"coin must be 'single' or 'double', not {coin!r}")


# --- the data set ---------------------------------------------------------------------------------------
class MotionTextDataset:
    """Motion-text samples of one split of a HumanML3D-layout folder, with the official filters.

    ``samples`` holds whole clips (name = id, all their whole-clip captions) and sub-segment samples
    (name = 'A_<id>', one caption each), in the official order: a clip's segments come before the clip.
    ``mean``/``std`` default to the folder's Mean.npy/Std.npy; pass a checkpoint's meta statistics (see
    :func:`load_checkpoint_meta`) to feed a model.

    Every problem raises :class:`DatasetError` naming the file and line. With ``strict=False`` (closer to
    the official loader, which skips what it cannot parse) bad caption lines and clips whose caption file
    is missing, empty or not UTF-8 are skipped and described in ``problems`` instead."""

    def __init__(self, root, split: str = "train", *, skeleton: Skeleton | str | None = None,
                 motion_dir: str = "new_joint_vecs", text_dir: str = "texts", min_motion_len: int | None = None,
                 max_motion_len: int = MAX_MOTION_LEN, max_motion_length: int = MAX_MOTION_LENGTH,
                 unit_length: int = UNIT_LENGTH, max_text_len: int = MAX_TEXT_LEN, mean=None, std=None,
                 vectorizer=None, limit: int | None = None, strict: bool = True):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError("data-set folder not found", path=self.root)
        self.split = split
        self.motion_dir = self.root / motion_dir
        self.text_dir = self.root / text_dir
        if not self.motion_dir.is_dir():
            raise DatasetError(f"missing the {motion_dir}/ folder", path=self.root)
        if not self.text_dir.is_dir():
            raise DatasetError(f"missing the {text_dir}/ folder", path=self.root)
        split_path = self.root / f"{split}.txt"
        self.split_path = split_path
        ids = read_split(split_path)
        if limit is not None:
            ids = ids[:limit]
        have_stats = (self.root / "Mean.npy").is_file() and (self.root / "Std.npy").is_file()
        if (mean is None or std is None) and have_stats:
            m, s = load_stats(self.root)
            mean = m if mean is None else mean
            std = s if std is None else std
        self.mean = None if mean is None else np.asarray(mean, dtype=np.float32)
        self.std = None if std is None else np.asarray(std, dtype=np.float32)
        self.skeleton = self._pick_skeleton(skeleton, ids)
        self.dim = self.skeleton.feature_dim
        if self.mean is not None and self.mean.shape != (self.dim,):
            raise DatasetError(f"mean has shape {self.mean.shape}, features have {self.dim} dims", path=self.root)
        if self.std is not None and self.std.shape != (self.dim,):
            raise DatasetError(f"std has shape {self.std.shape}, features have {self.dim} dims", path=self.root)
        self.min_motion_len = min_motion_len if min_motion_len is not None else (24 if self.skeleton is KIT else 40)
        self.max_motion_len = max_motion_len
        self.max_motion_length = max_motion_length
        self.unit_length = unit_length
        self.max_text_len = max_text_len
        self.vectorizer = vectorizer
        self.strict = strict
        self.problems: list[str] = []
        self.samples: list[MotionSample] = []
        self.skipped: dict[str, int] = {"clip_length": 0, "segment_length": 0, "no_whole_clip_caption": 0}
        for clip_id, lineno in ids:
            self._add_clip(clip_id, lineno)
        self._by_name = {s.name: i for i, s in enumerate(self.samples)}

    # -- loading
    def _pick_skeleton(self, skeleton, ids) -> Skeleton:
        if skeleton is not None:
            return get_skeleton(skeleton)
        if self.mean is not None:
            return get_skeleton(int(self.mean.shape[0]))
        clip_id, lineno = ids[0]
        return get_skeleton(int(self._load_motion(clip_id, lineno, check_dim=False).shape[1]))

    def _load_motion(self, clip_id: str, lineno: int, check_dim: bool = True) -> np.ndarray:
        path = self.motion_dir / f"{clip_id}.npy"
        where = f"{self.split_path.name} line {lineno}"
        if not path.is_file():
            raise DatasetError(f"split id {clip_id!r} has no {self.motion_dir.name}/{clip_id}.npy",
                               path=self.split_path, line=lineno)
        a = load_array(path, name=f"{path} (listed in {where})")
        if a.ndim != 2:
            raise DatasetError(f"features must be 2-D (T, D), found shape {a.shape} (listed in {where})", path=path)
        if check_dim and a.shape[1] != self.dim:
            raise DatasetError(f"feature rows have {a.shape[1]} values, expected {self.dim} (listed in {where})",
                               path=path)
        if not check_dim and a.shape[1] not in (HUMANML3D.feature_dim, KIT.feature_dim):
            raise DatasetError(f"feature rows have {a.shape[1]} values, expected 263 or 251 (listed in {where})",
                               path=path)
        if not np.all(np.isfinite(a)):
            row = int(np.argwhere(~np.isfinite(a))[0][0])
            raise DatasetError(f"row {row} holds NaN or infinite values (listed in {where})", path=path)
        return a.astype(np.float32, copy=False)

    def _in_range(self, n: int) -> bool:
        return self.min_motion_len <= n < self.max_motion_len

    def _add_clip(self, clip_id: str, lineno: int) -> None:
        motion = self._load_motion(clip_id, lineno)
        if not self._in_range(len(motion)):
            self.skipped["clip_length"] += 1
            return
        text_path = self.text_dir / f"{clip_id}.txt"
        try:
            if not text_path.is_file():
                raise DatasetError(f"split id {clip_id!r} has no {self.text_dir.name}/{clip_id}.txt",
                                   path=self.split_path, line=lineno)
            captions = read_text_file(text_path, None if self.strict else self.problems)
        except DatasetError as exc:
            if self.strict:
                raise
            self.problems.append(str(exc))
            return
        whole: list[Caption] = []
        used: set[str] = set()
        letters = iter(string.ascii_uppercase[:23])  # the official alphabet 'A'..'W'
        for cap in captions:
            if cap.whole_clip:
                whole.append(cap)
                continue
            seg = motion[frame_slice(cap.start, cap.end)]
            if not self._in_range(len(seg)):
                self.skipped["segment_length"] += 1
                continue
            name = self._segment_name(clip_id, letters, used)
            self.samples.append(MotionSample(name, clip_id, seg, [cap], cap.start, cap.end))
        if whole:
            self.samples.append(MotionSample(clip_id, clip_id, motion, whole))
        else:
            self.skipped["no_whole_clip_caption"] += 1

    @staticmethod
    def _segment_name(clip_id, letters, used) -> str:
        for letter in letters:
            name = f"{letter}_{clip_id}"
            if name not in used:
                used.add(name)
                return name
        k = len(used)
        name = f"{k}_{clip_id}"
        used.add(name)
        return name

    def load_joints(self, clip_id: str, joints_dir: str = "new_joints") -> np.ndarray:
        """``new_joints/<id>.npy`` (T, J, 3) float32, in the data set's units (KIT-ML: millimetres)."""
        path = self.root / joints_dir / f"{clip_id}.npy"
        if not path.is_file():
            raise DatasetError(f"no {joints_dir}/{clip_id}.npy", path=self.root)
        a = load_array(path, name=str(path))
        j = self.skeleton.n_joints
        if a.ndim == 2 and a.shape[1] == 3 * j:
            a = a.reshape(len(a), j, 3)
        if a.ndim != 3 or a.shape[1:] != (j, 3):
            raise DatasetError(f"joints must have shape (T, {j}, 3), found {a.shape}", path=path)
        if not np.all(np.isfinite(a)):
            raise DatasetError("joints hold NaN or infinite values", path=path)
        return a.astype(np.float32, copy=False)

    # -- access
    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int | str) -> MotionSample:
        if isinstance(i, str):
            return self.samples[self._by_name[i]]
        return self.samples[i]

    def __iter__(self):
        return iter(self.samples)

    @property
    def lengths(self) -> np.ndarray:
        return np.array([s.length for s in self.samples])

    def normalise(self, motion) -> np.ndarray:
        if self.mean is None or self.std is None:
            raise DatasetError("no statistics: pass mean/std or provide Mean.npy/Std.npy", path=self.root)
        return normalise(motion, self.mean, self.std)

    def eval_item(self, i: int | str, rng: np.random.Generator | None = None, *, caption_index: int | None = None,
                  coin: str | None = None, start: int | None = None) -> EvalItem:
        """The official evaluation crop (Text2MotionDatasetV2.__getitem__): a random caption, text tensors,
        a crop to a multiple of unit_length ('single' twice as likely as 'double', which drops one more
        unit), a random start, normalisation and zero padding to max_motion_length."""
        rng = rng or np.random.default_rng()
        s = self[i]
        cap = s.captions[caption_index if caption_index is not None else int(rng.integers(len(s.captions)))]
        tt = text_tensors(cap.tokens, self.vectorizer, self.max_text_len)
        if coin is None:
            coin = ("single", "single", "double")[int(rng.integers(3))] if self.unit_length < 10 else "single"
        m_length = crop_length(s.length, coin, self.unit_length)
        if start is None:
            start = int(rng.integers(0, s.length - m_length + 1))
        motion = self.normalise(s.motion[start:start + m_length])
        if m_length < self.max_motion_length:
            motion = np.concatenate([motion, np.zeros((self.max_motion_length - m_length, self.dim))], axis=0)
        return EvalItem(tt.get("word_embs"), tt.get("pos_ohot"), cap.caption, tt["sent_len"], motion, m_length,
                        "_".join(tt["tokens"]), s.name, tt["tokens"])
