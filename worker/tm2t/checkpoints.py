"""Checkpoint folders in the official TM2T layout, read and written.

    <folder>/opt.txt            options, "key: value" lines between the official header and footer lines
    <folder>/model/finest.tar   torch.save dict: one state_dict per module key, plus 'ep', 'total_it', …
    <folder>/meta/mean.npy      feature statistics the model is fed with (the tokenizer: required)
    <folder>/meta/std.npy

Module keys: tokenizer ``vq_encoder``, ``quantizer``, ``vq_decoder`` (the official file also holds a
discriminator and optimiser states, which inference ignores); motion2text ``m2t_transformer``; text2motion
seq2seq ``t2m_model``; text2motion transformer ``t2m_transformer``; evaluator (``text_mot_match``)
``text_encoder``, ``motion_encoder``, ``movement_encoder`` (its file counts epochs as 'epoch' and 'iter', not
'ep' and 'total_it').

Official folders carry no model description, so their configuration is the ``paper`` preset of their
``dataset_name`` (t2m or kit), with ``official_quirks`` on. Our own folders add ``model_kind`` and every
config field to opt.txt, so they read back to the same model. Files are loaded with
``torch.load(weights_only=True)`` (nothing in them is executed) and state_dicts strictly: a missing,
unexpected or mis-shaped key is a ``CheckpointError`` that names it. A file weights-only loading refuses is
reported with the global it asks for (e.g. ``builtins.open``): such a file is not a plain checkpoint and
is never loaded any other way.
"""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from worker.motion.dataset import load_checkpoint_meta
from worker.motion.io import MotionFormatError

from .evaluator import EvaluatorConfig, TextMotionEvaluator
from .motion2text import MotionToText, MotionToTextConfig
from .text2motion import TextToMotion, TextToMotionConfig
from .text2motion_transformer import TextToMotionTransformer, TextToMotionTransformerConfig
from .vq import VQConfig, VQTokenizer

OPT_HEADER = "------------ Options -------------"
OPT_FOOTER = "-------------- End ----------------"


class CheckpointError(Exception):
    """A checkpoint folder that cannot be used; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Kind:
    name: str
    config: type
    model: type
    modules: tuple[str, ...]  # checkpoint keys, each an attribute of the model ('' = the model itself)
    official_prefix: str  # how the official folder names start
    counters: tuple[str, str] = ("ep", "total_it")  # how the file names its epoch and iteration counts


KINDS = {k.name: k for k in (
    Kind("tokenizer", VQConfig, VQTokenizer, ("vq_encoder", "quantizer", "vq_decoder"), "VQVAE"),
    Kind("motion2text", MotionToTextConfig, MotionToText, ("m2t_transformer",), "M2T"),
    Kind("text2motion", TextToMotionConfig, TextToMotion, ("t2m_model",), "T2M_Seq2Seq"),
    Kind("text2motion_transformer", TextToMotionTransformerConfig, TextToMotionTransformer,
         ("t2m_transformer",), "T2M_Trans"),
    Kind("evaluator", EvaluatorConfig, TextMotionEvaluator, ("text_encoder", "motion_encoder", "movement_encoder"),
         "text_mot_match", ("epoch", "iter")),
)}


RETRIEVAL = "retrieval"  # nearest-neighbour baselines (worker.tm2t.retrieval): no network of their own


def _module(model: nn.Module, kind: Kind, key: str) -> nn.Module:
    return getattr(model, key) if len(kind.modules) > 1 else model


@dataclass
class Checkpoint:
    kind: str
    model: nn.Module  # in eval mode, on the requested device
    opt: dict
    path: Path
    official: bool  # an official folder (configured from the paper preset)
    mean: np.ndarray | None = None
    std: np.ndarray | None = None

    @property
    def dataset(self) -> str:
        return str(self.opt.get("dataset_name", "t2m"))


# --- opt.txt ----------------------------------------------------------------------------------------------

def _parse_value(text: str):
    if text in ("True", "False"):
        return text == "True"
    if text == "None":
        return None
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def read_opt(path) -> dict:
    """The official ``get_opt`` parser: ``key: value`` lines, values as bool / int / float / str."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise CheckpointError(f"{path}: not found (a checkpoint folder needs opt.txt)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path}: cannot be read ({exc})") from None
    opt = {}
    for n, line in enumerate(lines, 1):
        line = line.strip()
        if not line or line in (OPT_HEADER, OPT_FOOTER) or line.startswith("---"):
            continue
        key, sep, value = line.partition(":")
        if not sep or not key.strip():
            raise CheckpointError(f"{path}, line {n}: expected 'key: value', found {line[:80]!r}")
        opt[key.strip()] = _parse_value(value.strip())
    return opt


def write_opt(path, opt: dict) -> None:
    lines = [OPT_HEADER, *(f"{k}: {v}" for k, v in opt.items()), OPT_FOOTER]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


# --- kinds and configurations ---------------------------------------------------------------------------

def detect_kind(folder, opt: dict) -> str | None:
    """From opt.txt's ``model_kind`` (ours) or the official folder name; None when neither tells."""
    if opt.get("model_kind") in KINDS or opt.get("model_kind") == RETRIEVAL:
        return opt["model_kind"]
    name = Path(folder).name
    for kind in sorted(KINDS.values(), key=lambda k: -len(k.official_prefix)):
        if name.startswith(kind.official_prefix):
            return kind.name
    return None


def dataset_of(folder, opt: dict) -> str:
    """'t2m' or 'kit': opt.txt's dataset_name, else the parent folder's name (checkpoints/<dataset>/<name>)."""
    for candidate in (opt.get("dataset_name"), Path(folder).resolve().parent.name):
        if candidate in ("t2m", "kit"):
            return candidate
    return "t2m"


def config_from_opt(kind: Kind, folder, opt: dict):
    if "model_kind" not in opt:  # official folder
        return kind.config.paper(dataset_of(folder, opt))
    fields = {f.name: f for f in dataclasses.fields(kind.config)}
    values = {}
    for name, f in fields.items():
        if name not in opt:
            raise CheckpointError(f"{Path(folder) / 'opt.txt'}: '{name}' is missing (a {kind.name} needs every "
                                  f"field of {kind.config.__name__})")
        value, want = opt[name], type(f.default)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not want:
            raise CheckpointError(f"{Path(folder) / 'opt.txt'}: '{name}' should be {want.__name__}, "
                                  f"found {value!r}")
        values[name] = value
    return kind.config(**values)


# --- loading ----------------------------------------------------------------------------------------------

_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
_GLOBAL = re.compile(r"Unsupported global: GLOBAL ([\w.]+)")
_OPCODE = re.compile(r"Unsupported operand (\d+)")


def load_error_message(path, exc: BaseException) -> str:
    """What to tell a user about a file ``torch.load(weights_only=True)`` refused: the global the file asks
    for, or that it is not a torch checkpoint. Torch's own advice to retry with ``weights_only=False`` is
    never passed on (that would run whatever the file holds); terminal colour codes are stripped."""
    text = _ANSI.sub("", str(exc))
    glob = _GLOBAL.search(text)
    if glob:
        name = glob.group(1) if "." in glob.group(1) else f"builtins.{glob.group(1)}"  # torch drops 'builtins.'
        return (f"{path}: asks for {name}, which a checkpoint of tensors and plain containers never "
                f"needs; it was not loaded (nothing in it was run). Re-save the weights as state_dicts.")
    op = _OPCODE.search(text)
    if op:
        return f"{path}: is not a torch checkpoint or is corrupted (unsupported pickle opcode {op.group(1)})"
    kept = [line.strip() for line in text.splitlines()
            if line.strip() and "weights_only" not in line and "trusted source" not in line
            and "torch.load" not in line and "add_safe_globals" not in line]
    detail = "; ".join(kept)[:300] or type(exc).__name__
    return f"{path}: is not a readable torch checkpoint ({type(exc).__name__}: {detail})"


def _torch_load(path: Path) -> dict:
    if not path.is_file():
        raise CheckpointError(f"{path}: not found (a checkpoint folder needs model/finest.tar)")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 -- corrupt file, or objects weights_only loading refuses to build
        raise CheckpointError(load_error_message(path, exc)) from None
    if not isinstance(data, dict):
        raise CheckpointError(f"{path}: expected a dict of state_dicts, found {type(data).__name__}")
    return data


def _list(keys, limit: int = 8) -> str:
    keys = list(keys)
    shown = ", ".join(f"'{k}'" for k in keys[:limit])
    return shown + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def load_strict(module: nn.Module, state: dict, where: str) -> None:
    """load_state_dict(strict=True), after checking names and shapes so the error names every bad key."""
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise CheckpointError(f"{where}: expected a state_dict (names → tensors)")
    expected = module.state_dict()
    missing = [k for k in expected if k not in state]
    unexpected = [k for k in state if k not in expected]
    shapes = [f"'{k}' is {tuple(state[k].shape)} in the file but {tuple(v.shape)} in the model"
              for k, v in expected.items() if k in state and state[k].shape != v.shape]
    problems = []
    if missing:
        problems.append(f"missing keys {_list(missing)}")
    if unexpected:
        problems.append(f"unexpected keys {_list(unexpected)}")
    if shapes:
        problems.append("wrong shapes: " + "; ".join(shapes[:8]) + (f" and {len(shapes) - 8} more"
                                                                    if len(shapes) > 8 else ""))
    if problems:
        raise CheckpointError(f"{where} does not match the model: " + "; ".join(problems))
    module.load_state_dict(state, strict=True)


def load(folder, *, kind: str | None = None, device=None) -> Checkpoint:
    """Load a checkpoint folder (official or ours). ``kind`` is checked against the folder's when given."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CheckpointError(f"{folder}: not a folder")
    opt = read_opt(folder / "opt.txt")
    tar = folder / "model" / "finest.tar"
    found = detect_kind(folder, opt)
    data = None
    if found is None:  # an unfamiliar name: tell by the module keys in the file
        data = _torch_load(tar)
        found = next((k.name for k in KINDS.values() if all(m in data for m in k.modules)), None)
        if found is None:
            raise CheckpointError(f"{tar}: holds none of the known module keys "
                                  f"({_list(m for k in KINDS.values() for m in k.modules)}); found {_list(data)}")
    if kind is not None and found != kind:
        raise CheckpointError(f"{folder}: is a {found} checkpoint, not {'an' if kind[0] in 'aeiou' else 'a'} {kind}")
    if found == RETRIEVAL:
        raise CheckpointError(f"{folder}: is a retrieval baseline (load it with worker.tm2t.retrieval.load)")
    spec = KINDS[found]
    cfg = config_from_opt(spec, folder, opt)
    model = spec.model(cfg)
    data = _torch_load(tar) if data is None else data
    for key in spec.modules:
        if key not in data:
            raise CheckpointError(f"{tar}: has no '{key}' entry (found {_list(data)})")
        load_strict(_module(model, spec, key), data[key], f"{tar} ['{key}']")

    mean = std = None
    if (folder / "meta").is_dir() or found == "tokenizer":
        try:
            mean, std = load_checkpoint_meta(folder)
        except MotionFormatError as exc:
            raise CheckpointError(str(exc)) from None
        if found == "tokenizer" and mean.shape[0] != cfg.dim_pose:
            raise CheckpointError(f"{folder / 'meta'}: statistics have {mean.shape[0]} entries but the tokenizer "
                                  f"works on {cfg.dim_pose}-dim features")
        if np.any(std <= 0):
            raise CheckpointError(f"{folder / 'meta' / 'std.npy'}: has entries <= 0")
    model.eval().to(device if device is not None else "cpu")
    return Checkpoint(found, model, opt, folder, "model_kind" not in opt, mean, std)


# --- saving -----------------------------------------------------------------------------------------------

def kind_of(model: nn.Module) -> Kind:
    for kind in KINDS.values():
        if type(model) is kind.model:
            return kind
    raise TypeError(f"not a TM2T model: {type(model).__name__}")


def save(folder, model: nn.Module, *, dataset: str = "t2m", mean=None, std=None, opt: dict | None = None,
         ep: int = 0, total_it: int = 0) -> Path:
    """Write ``model`` as a checkpoint folder in the official layout, readable by :func:`load` (and, for the
    paper-sized models, by the official code). ``opt`` adds entries to opt.txt (e.g. ``tokenizer_name``)."""
    kind = kind_of(model)
    if (mean is None) != (std is None):
        raise ValueError("give both mean and std, or neither")
    if kind.name == "tokenizer" and mean is None:
        raise ValueError("a tokenizer checkpoint needs the mean and std it was trained with")
    folder = Path(folder)
    (folder / "model").mkdir(parents=True, exist_ok=True)
    full = {"name": folder.name, "dataset_name": dataset, **(opt or {}), "model_kind": kind.name,
            **dataclasses.asdict(model.cfg)}
    write_opt(folder / "opt.txt", full)
    data = {key: _module(model, kind, key).state_dict() for key in kind.modules}
    epoch_key, iter_key = kind.counters
    torch.save({**data, epoch_key: int(ep), iter_key: int(total_it)}, folder / "model" / "finest.tar")
    if mean is not None:
        (folder / "meta").mkdir(exist_ok=True)
        np.save(folder / "meta" / "mean.npy", np.asarray(mean, np.float32), allow_pickle=False)
        np.save(folder / "meta" / "std.npy", np.asarray(std, np.float32), allow_pickle=False)
    return folder
