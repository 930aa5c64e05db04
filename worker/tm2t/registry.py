"""Checkpoints by name.

Every folder under the checkpoints root (``MOTIONEVAL_CHECKPOINTS``, default ``var/checkpoints``) that has the
official layout (``opt.txt`` and ``model/finest.tar``), up to three levels down, is offered by its path
relative to the root: the official release unpacked there gives ``t2m/VQVAEV3_CB1024_CMT_H1024_NRES3``,
``t2m/M2T_EL4_DL4_NH8_PS``, ``t2m/T2M_Seq2Seq_NML1_Ear_SME0_N`` (and ``kit/…``); the project's own trained
folders are found the same way. A name may also be given as its last part when only one folder has it.

A motion2text or text2motion folder needs a tokenizer: opt.txt's ``tokenizer_name`` (a sibling folder's name
or a registry name), else the only tokenizer beside it. Word vectors (the official ``glove/`` folder,
``our_vab_*``) are looked for in ``<folder>/glove``, ``$MOTIONEVAL_GLOVE``, ``<root>/glove`` and
``<root>/../glove`` (the official layout keeps ``glove/`` next to ``checkpoints/``), in that order.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from .checkpoints import CheckpointError, dataset_of, detect_kind, read_opt

ROOT_ENV = "MOTIONEVAL_CHECKPOINTS"
GLOVE_ENV = "MOTIONEVAL_GLOVE"
DEFAULT_ROOT = Path(__file__).resolve().parents[2] / "var" / "checkpoints"
DEFAULT_MOTION2TEXT = "t2m/M2T_EL4_DL4_NH8_PS"
DEFAULT_TEXT2MOTION = "t2m/T2M_Seq2Seq_NML1_Ear_SME0_N"
_MAX_DEPTH = 3


@dataclass(frozen=True)
class Entry:
    name: str  # path relative to the root, '/'-separated
    path: Path
    kind: str | None  # tokenizer, motion2text, text2motion, text2motion_transformer; None if unknown
    official: bool
    dataset: str
    opt: dict = field(compare=False, hash=False, repr=False)

    def describe(self) -> str:
        return f"{self.name} ({self.kind or 'unknown kind'}{', official' if self.official else ''})"


def checkpoints_root() -> Path:
    return Path(os.environ.get(ROOT_ENV) or DEFAULT_ROOT)


def discover(root=None) -> dict[str, Entry]:
    """All checkpoint folders under ``root``, by name."""
    root = Path(root) if root is not None else checkpoints_root()
    found: dict[str, Entry] = {}
    if not root.is_dir():
        return found
    level = [root]
    for _ in range(_MAX_DEPTH):
        nxt = []
        for d in level:
            for sub in sorted(p for p in d.iterdir() if p.is_dir() and not p.name.startswith(".")):
                if (sub / "opt.txt").is_file() and (sub / "model" / "finest.tar").is_file():
                    try:
                        opt = read_opt(sub / "opt.txt")
                    except CheckpointError:
                        opt = {}
                    name = sub.relative_to(root).as_posix()
                    found[name] = Entry(name, sub, detect_kind(sub, opt), "model_kind" not in opt,
                                        dataset_of(sub, opt), opt)
                else:
                    nxt.append(sub)
        level = nxt
    return found


def _listing(entries: dict[str, Entry], kinds: tuple[str, ...] | None = None) -> str:
    shown = [e.describe() for e in entries.values() if kinds is None or e.kind in kinds]
    return ", ".join(shown) if shown else "none"


def find(name: str, *, kind: str | tuple[str, ...] | None = None, root=None) -> Entry:
    """The entry called ``name`` (its relative path, or its last part if unique); ``kind`` (one or several)
    is checked when the folder tells its kind."""
    root = Path(root) if root is not None else checkpoints_root()
    kinds = (kind,) if isinstance(kind, str) else kind
    entries = discover(root)
    entry = entries.get(str(name).strip("/"))
    if entry is None:
        matches = [e for e in entries.values() if e.path.name == name]
        if len(matches) > 1:
            raise CheckpointError(f"checkpoint name {name!r} is ambiguous under {root}: "
                                  + ", ".join(e.name for e in matches))
        entry = matches[0] if matches else None
    if entry is None:
        raise CheckpointError(f"no checkpoint called {name!r} under {root} (set {ROOT_ENV} to look elsewhere); "
                              f"available: {_listing(entries)}")
    if kinds is not None and entry.kind is not None and entry.kind not in kinds:
        raise CheckpointError(f"checkpoint {entry.name!r} is a {entry.kind}, not a {' or '.join(kinds)}; "
                              f"{' or '.join(kinds)} checkpoints available: {_listing(entries, kinds)}")
    return entry


def tokenizer_for(entry: Entry, root=None) -> Entry:
    root = Path(root) if root is not None else checkpoints_root()
    entries = discover(root)
    tokenizers = [e for e in entries.values() if e.kind == "tokenizer"]
    wanted = entry.opt.get("tokenizer_name")
    if wanted:
        for e in tokenizers:
            if e.name == wanted or (e.path.name == wanted and e.path.parent == entry.path.parent):
                return e
        raise CheckpointError(f"{entry.name}: its tokenizer {wanted!r} (opt.txt tokenizer_name) is not under "
                              f"{root}; tokenizers available: {', '.join(e.name for e in tokenizers) or 'none'}")
    siblings = [e for e in tokenizers if e.path.parent == entry.path.parent]
    if len(siblings) == 1:
        return siblings[0]
    raise CheckpointError(f"{entry.name}: cannot tell which tokenizer it uses ("
                          f"{'several' if siblings else 'no'} tokenizer folders beside it and no tokenizer_name "
                          f"in its opt.txt); tokenizers available: {', '.join(e.name for e in tokenizers) or 'none'}")


def glove_dir_for(entry: Entry, root=None, prefix: str = "our_vab") -> Path:
    root = Path(root) if root is not None else checkpoints_root()
    candidates = [entry.path / "glove"]
    if os.environ.get(GLOVE_ENV):
        candidates.append(Path(os.environ[GLOVE_ENV]))
    candidates += [root / "glove", root.parent / "glove"]
    for c in candidates:
        if (c / f"{prefix}_data.npy").is_file():
            return c
    raise CheckpointError(f"{entry.name}: no word vectors ({prefix}_data.npy, _words.pkl, _idx.pkl) found; looked in "
                          + ", ".join(str(c) for c in candidates) + f" (set {GLOVE_ENV} to the glove folder)")
