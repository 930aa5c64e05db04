"""Checkpoints by name.

Every folder under the checkpoints root (``MOTIONEVAL_CHECKPOINTS``, default ``var/checkpoints``) that has the
official layout (``opt.txt`` and ``model/finest.tar``), up to three levels down, is offered by its path
relative to the root: the official release unpacked there gives ``t2m/VQVAEV3_CB1024_CMT_H1024_NRES3``,
``t2m/M2T_EL4_DL4_NH8_PS``, ``t2m/T2M_Seq2Seq_NML1_Ear_SME0_N`` (and ``kit/…``); the project's own trained
folders are found the same way. A name may also be given as its last part when only one folder has it.

The demo models shipped in the repository (``worker/tm2t/demo_checkpoints``, trained on MotionEval-Synth by
``python -m worker.train.starter``) are always offered too, under the prefix ``demo/``: ``demo/tokenizer``,
``demo/m2t``, ``demo/t2m`` and ``demo/evaluator`` (these names are stable; a folder of the same name under the
root takes precedence). The default motion2text / text2motion checkpoints are the official ones when they are
installed under the root, else the demo ones (``default_name``), so a fresh clone describes and generates
with no set-up. ``discover(root)`` with an explicit root lists that tree alone.

A motion2text or text2motion folder needs a tokenizer: opt.txt's ``tokenizer_name`` (a sibling folder's name
or a registry name), else the only tokenizer beside it. Word vectors (the official ``glove/`` folder,
``our_vab_*``) are looked for in ``<folder>/glove``, ``$MOTIONEVAL_GLOVE``, ``<root>/glove`` and
``<root>/../glove`` (the official layout keeps ``glove/`` next to ``checkpoints/``), in that order.

Model families. The registry knows several families of models (``FAMILIES``): TM2T (this package) and
T2M-GPT (``worker.t2mgpt``). Each says which kinds its checkpoints hold, how it recognises one of our
folders (opt.txt's ``model_kind``) and its release's own layout (e.g. T2M-GPT's ``VQVAE/net_last.pth``, with
no opt.txt), and which kind its generators decode with. Every entry carries its ``family``; the callers
(``worker.tm2t.api``, ``worker.model_batches``, ``worker.train.systems``) route by it. A new family (say
MoMask's residual VQ) is a new ``Family`` here and a module of its own, not a new path through the code.
The shipped starter models of every family are offered under ``demo/`` (``STARTER_ROOT``, ``T2MGPT_STARTER_ROOT``).
"""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from worker.t2mgpt import family as t2mgpt_family

from .checkpoints import KINDS as TM2T_KINDS
from .checkpoints import RETRIEVAL, CheckpointError, dataset_of, detect_kind, read_opt

ROOT_ENV = "MOTIONEVAL_CHECKPOINTS"
GLOVE_ENV = "MOTIONEVAL_GLOVE"
DEFAULT_ROOT = Path(__file__).resolve().parents[2] / "var" / "checkpoints"
OFFICIAL_MOTION2TEXT = "t2m/M2T_EL4_DL4_NH8_PS"
OFFICIAL_TEXT2MOTION = "t2m/T2M_Seq2Seq_NML1_Ear_SME0_N"
STARTER_ROOT = Path(__file__).resolve().parent / "demo_checkpoints"
STARTER_PREFIX = "demo"
STARTER_TOKENIZER = "demo/tokenizer"
STARTER_MOTION2TEXT = "demo/m2t"
STARTER_TEXT2MOTION = "demo/t2m"
STARTER_EVALUATOR = "demo/evaluator"
STARTER_T2MGPT = "demo/t2mgpt"
T2MGPT_STARTER_ROOT = Path(__file__).resolve().parents[1] / "t2mgpt" / "demo_checkpoints"
_DEFAULTS = {"motion2text": (OFFICIAL_MOTION2TEXT, STARTER_MOTION2TEXT),
             "text2motion": (OFFICIAL_TEXT2MOTION, STARTER_TEXT2MOTION)}
_MAX_DEPTH = 3


@dataclass(frozen=True)
class Family:
    """A model family: the kinds its checkpoints hold and how its folders are recognised."""
    name: str
    kinds: tuple[str, ...]
    generators: tuple[str, ...]  # kinds that generate or describe (listed in the worker inventory)
    tokenizer_kind: str  # the kind its generators decode motion tokens with
    detect: Callable[[Path, dict], str | None]  # kind of one of our folders (opt.txt + model/finest.tar)
    official: Callable[[Path], tuple[str, Path] | None] | None = None  # a release folder without opt.txt


def _tm2t_detect(folder: Path, opt: dict) -> str | None:
    kind = detect_kind(folder, opt)
    return None if kind is None and opt.get("model_kind") else kind  # another family's model_kind


FAMILIES = {f.name: f for f in (
    Family("tm2t", (*TM2T_KINDS, RETRIEVAL), ("motion2text", "text2motion", "text2motion_transformer", RETRIEVAL),
           "tokenizer", _tm2t_detect),
    Family(t2mgpt_family.FAMILY, t2mgpt_family.KINDS, t2mgpt_family.GENERATORS, t2mgpt_family.VQVAE,
           t2mgpt_family.detect, t2mgpt_family.official),
)}


def family_of(kind: str | None) -> str:
    """The family a kind belongs to ('tm2t' for an unknown kind)."""
    return next((f.name for f in FAMILIES.values() if kind in f.kinds), "tm2t")


def generator_kinds() -> tuple[str, ...]:
    """Every kind that generates or describes, all families."""
    return tuple(k for f in FAMILIES.values() for k in f.generators)


@dataclass(frozen=True)
class Entry:
    name: str  # path relative to the root, '/'-separated
    path: Path
    kind: str | None  # tokenizer, motion2text, text2motion, …, t2mgpt, t2mgpt_vqvae; None if unknown
    official: bool
    dataset: str
    opt: dict = field(compare=False, hash=False, repr=False)
    root: Path | None = field(default=None, compare=False, hash=False, repr=False)  # the tree it was found in
    family: str = "tm2t"
    weights_file: Path | None = field(default=None, compare=False, hash=False, repr=False)  # release layouts

    @property
    def weights(self) -> Path:
        """The file that holds the weights (its modification time tells a changed checkpoint)."""
        return self.weights_file or self.path / "model" / "finest.tar"

    def describe(self) -> str:
        return f"{self.name} ({self.kind or 'unknown kind'}{', official' if self.official else ''})"


def checkpoints_root() -> Path:
    return Path(os.environ.get(ROOT_ENV) or DEFAULT_ROOT)


def discover(root=None) -> dict[str, Entry]:
    """All checkpoint folders by name: under ``root`` alone when given, else under the configured root plus
    the shipped starter models (``demo/…``)."""
    if root is not None:
        return _discover_tree(Path(root))
    found = _discover_tree(checkpoints_root())
    for starter_root in (STARTER_ROOT, T2MGPT_STARTER_ROOT):  # each family's shipped starter models
        for name, entry in _discover_tree(starter_root, STARTER_PREFIX).items():
            found.setdefault(name, entry)
    return found


def default_name(task: str, family: str = "tm2t") -> str:
    """The checkpoint ``describe`` (task 'motion2text') or ``generate`` ('text2motion') use by default: the
    official one when installed, else the shipped starter model. ``family='t2mgpt'`` (text2motion only): the
    first T2M-GPT release folder under the root, else ``demo/t2mgpt``."""
    if family == t2mgpt_family.FAMILY:
        if task != "text2motion":
            raise ValueError("T2M-GPT has text→motion models only")
        released = sorted(n for n, e in _discover_tree(checkpoints_root()).items()
                          if e.kind == t2mgpt_family.GPT and e.official)
        return released[0] if released else STARTER_T2MGPT
    official, demo = _DEFAULTS[task]
    return official if official in _discover_tree(checkpoints_root()) else demo


def __getattr__(name: str) -> str:
    """``DEFAULT_MOTION2TEXT`` / ``DEFAULT_TEXT2MOTION``: ``default_name`` of that task, looked up on each
    access (installing the official models changes them without a restart)."""
    task = {"DEFAULT_MOTION2TEXT": "motion2text", "DEFAULT_TEXT2MOTION": "text2motion"}.get(name)
    if task is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return default_name(task)


def _discover_tree(root: Path, prefix: str = "") -> dict[str, Entry]:
    found: dict[str, Entry] = {}
    if not root.is_dir():
        return found
    level = [root]
    for _ in range(_MAX_DEPTH):
        nxt = []
        for d in level:
            for sub in sorted(p for p in d.iterdir() if p.is_dir() and not p.name.startswith(".")):
                name = "/".join(p for p in (prefix, sub.relative_to(root).as_posix()) if p)
                if (sub / "opt.txt").is_file() and (sub / "model" / "finest.tar").is_file():
                    try:
                        opt = read_opt(sub / "opt.txt")
                    except CheckpointError:
                        opt = {}
                    kind = next((k for f in FAMILIES.values() if (k := f.detect(sub, opt)) is not None), None)
                    found[name] = Entry(name, sub, kind, "model_kind" not in opt, dataset_of(sub, opt), opt, root,
                                        family_of(kind))
                    continue
                release = next((r for f in FAMILIES.values() if f.official and (r := f.official(sub))), None)
                if release is not None:  # a release layout of its own (no opt.txt): built from the paper preset
                    kind, weights = release
                    found[name] = Entry(name, sub, kind, True, dataset_of(sub, {}), {}, root, family_of(kind),
                                        weights)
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
    kinds = (kind,) if isinstance(kind, str) else kind
    entries = discover(root)
    root = Path(root) if root is not None else checkpoints_root()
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
    """The tokenizer a generator decodes with, of its own family (TM2T: ``tokenizer``; T2M-GPT:
    ``t2mgpt_vqvae``): opt.txt's ``tokenizer_name``, else the only one beside it."""
    entries = discover(root)
    root = Path(root) if root is not None else checkpoints_root()
    want_kind = FAMILIES[entry.family].tokenizer_kind if entry.family in FAMILIES else "tokenizer"
    tokenizers = [e for e in entries.values() if e.kind == want_kind]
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
    root = Path(root) if root is not None else entry.root if entry.root is not None else checkpoints_root()
    candidates = [entry.path / "glove"]
    if os.environ.get(GLOVE_ENV):
        candidates.append(Path(os.environ[GLOVE_ENV]))
    candidates += [root / "glove", root.parent / "glove"]
    for c in candidates:
        if (c / f"{prefix}_data.npy").is_file():
            return c
    raise CheckpointError(f"{entry.name}: no word vectors ({prefix}_data.npy, _words.pkl, _idx.pkl) found; looked in "
                          + ", ".join(str(c) for c in candidates) + f" (set {GLOVE_ENV} to the glove folder)")
