"""T2M-GPT checkpoints, read and written: the release's files and the project's own folders.

The release (``VQTrans_pretrained.zip``):

    VQVAE/net_last.pth                          {'net': HumanVQVAE state_dict}   → MotionVQVAE (paper preset)
    VQTransformer_corruption05/net_best_fid.pth {'trans': Text2Motion_Transformer state_dict}
                                                                                  → TextToMotionGPT (paper)

Both are read the way the TM2T checkpoints are (``worker.tm2t.checkpoints``): ``torch.load(weights_only=True)``
(nothing in the file is run; a file that asks for anything but tensors and containers is refused with the
global it names) and ``load_strict``, which names every missing, unexpected or mis-shaped key. The release
has no feature statistics of its own: its evaluation normalises with TM2T's tokenizer meta
(``checkpoints/t2m/VQVAEV3_CB1024_CMT_H1024_NRES3/meta``), so ``meta/mean.npy`` and ``meta/std.npy`` are
looked for in the VQVAE folder, the transformer's, the release folder, and then in that TM2T folder in the
registry; the message says where to put them when none is found. The data set (HumanML3D or KIT-ML) is
read from the first convolution's input width (263 or 251).

Our folders are the project's layout (``opt.txt`` with ``model_kind`` and every config field,
``model/finest.tar``, ``meta/``): ``t2mgpt_vqvae`` keeps its state_dict under ``net`` as the release does;
``t2mgpt`` keeps ``trans`` and, for the corpus text encoder of the demo models, ``text_encoder`` (opt.txt
``text_encoder: corpus`` and its ``text_*`` fields; ``clip`` means the CLIP file is looked up at load time).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from worker.motion.dataset import load_checkpoint_meta
from worker.motion.io import MotionFormatError
from worker.tm2t.checkpoints import CheckpointError, _torch_load, load_strict, read_opt, write_opt

from . import family
from .gpt import GPTConfig, TextToMotionGPT
from .text import CorpusTextConfig, CorpusTextEncoder
from .vqvae import MotionVQVAE, VQVAEConfig

TM2T_META = "t2m/VQVAEV3_CB1024_CMT_H1024_NRES3"  # the statistics the release's evaluation normalises with


@dataclass
class VQCheckpoint:
    model: MotionVQVAE
    mean: np.ndarray
    std: np.ndarray
    path: Path
    official: bool


@dataclass
class GPTCheckpoint:
    model: TextToMotionGPT
    text_encoder: str  # 'clip' or 'corpus'
    corpus_encoder: CorpusTextEncoder | None
    opt: dict
    path: Path
    official: bool


def _read(path: Path, key: str) -> dict:
    if not path.is_file():
        raise CheckpointError(f"{path}: not found")
    data = _torch_load(path)
    if key not in data:
        raise CheckpointError(f"{path}: has no '{key}' entry (found {', '.join(repr(k) for k in list(data)[:8])}); "
                              f"{'a VQVAE file holds net' if key == 'net' else 'a transformer file holds trans'}")
    return data


def _config(cls, opt: dict, where: Path, prefix: str = ""):
    values = {}
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        if name not in opt:
            raise CheckpointError(f"{where}: '{name}' is missing (a T2M-GPT folder lists every field of "
                                  f"{cls.__name__})")
        value, want = opt[name], type(f.default)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if type(value) is not want:
            raise CheckpointError(f"{where}: '{name}' should be {want.__name__}, found {value!r}")
        values[f.name] = value
    return cls(**values)


def _dataset_of(state: dict) -> str:
    w = state.get("vqvae.encoder.model.0.weight")
    return "kit" if w is not None and w.ndim == 3 and w.shape[1] == 251 else "t2m"


def _meta(folders: list[Path], dim_pose: int, where: Path, extra: Path | None) -> tuple[np.ndarray, np.ndarray]:
    tried = [f / "meta" for f in folders] + ([extra / "meta"] if extra is not None else [])
    for d in tried:
        if (d / "mean.npy").is_file():
            try:
                mean, std = load_checkpoint_meta(d.parent)
            except MotionFormatError as exc:
                raise CheckpointError(str(exc)) from None
            if mean.shape[0] != dim_pose:
                raise CheckpointError(f"{d}: statistics have {mean.shape[0]} entries but {where} works on "
                                      f"{dim_pose}-dim features")
            if np.any(std <= 0):
                raise CheckpointError(f"{d / 'std.npy'}: has entries <= 0")
            return mean, std
    raise CheckpointError(f"{where}: no feature statistics (meta/mean.npy, meta/std.npy) found; looked in "
                          + ", ".join(str(d) for d in tried) + ". The release normalises with TM2T's tokenizer meta: "
                          f"copy checkpoints/t2m/VQVAEV3_CB1024_CMT_H1024_NRES3/meta into {folders[0] / 'meta'}")


def load_vqvae(folder, *, weights: Path | None = None, tm2t_meta: Path | None = None, device=None) -> VQCheckpoint:
    """A T2M-GPT tokenizer: a release ``VQVAE*`` folder (``weights`` = its .pth) or one of our folders."""
    folder = Path(folder)
    opt = read_opt(folder / "opt.txt") if (folder / "opt.txt").is_file() else None
    if opt is None:
        release = family.official(folder) if weights is None else (family.VQVAE, weights)
        if release is None or release[0] != family.VQVAE:
            raise CheckpointError(f"{folder}: neither a T2M-GPT VQVAE release folder (net_last.pth) nor a folder "
                                  f"with opt.txt")
        path = release[1]
        state = _read(path, "net")["net"]
        cfg = VQVAEConfig.paper(_dataset_of(state))
    else:
        if opt.get("model_kind") != family.VQVAE:
            raise CheckpointError(f"{folder}: is a {opt.get('model_kind', 'TM2T')} checkpoint, not a T2M-GPT VQVAE")
        path = folder / "model" / "finest.tar"
        state = _read(path, "net")["net"]
        cfg = _config(VQVAEConfig, opt, folder / "opt.txt")
    model = MotionVQVAE(cfg)
    load_strict(model, state, f"{path} ['net']")
    mean, std = _meta([folder, folder.parent], cfg.dim_pose, folder, tm2t_meta)
    return VQCheckpoint(model.eval().to(device or "cpu"), mean, std, folder, opt is None)


def load_gpt(folder, *, weights: Path | None = None, device=None) -> GPTCheckpoint:
    """A T2M-GPT transformer: a release ``VQTransformer*`` folder or one of our folders."""
    folder = Path(folder)
    opt = read_opt(folder / "opt.txt") if (folder / "opt.txt").is_file() else None
    corpus = None
    if opt is None:
        release = family.official(folder) if weights is None else (family.GPT, weights)
        if release is None or release[0] != family.GPT:
            raise CheckpointError(f"{folder}: neither a T2M-GPT transformer release folder (net_best_fid.pth) nor "
                                  f"a folder with opt.txt")
        path = release[1]
        data = _read(path, "trans")
        cfg, encoder = GPTConfig.paper(), "clip"
    else:
        if opt.get("model_kind") != family.GPT:
            raise CheckpointError(f"{folder}: is a {opt.get('model_kind', 'TM2T')} checkpoint, not a T2M-GPT "
                                  f"transformer")
        path = folder / "model" / "finest.tar"
        data = _read(path, "trans")
        cfg = _config(GPTConfig, opt, folder / "opt.txt")
        encoder = str(opt.get("text_encoder", "clip"))
        if encoder not in ("clip", "corpus"):
            raise CheckpointError(f"{folder / 'opt.txt'}: text_encoder must be clip or corpus, found {encoder!r}")
    model = TextToMotionGPT(cfg)
    load_strict(model, data["trans"], f"{path} ['trans']")
    if encoder == "corpus":
        tcfg = _config(CorpusTextConfig, opt, folder / "opt.txt", "text_")
        if tcfg.dim_text != cfg.dim_text:
            raise CheckpointError(f"{folder / 'opt.txt'}: text_dim_text {tcfg.dim_text} but dim_text {cfg.dim_text}")
        if "text_encoder" not in data:
            raise CheckpointError(f"{path}: has no 'text_encoder' entry (opt.txt says text_encoder: corpus)")
        corpus = CorpusTextEncoder(tcfg)
        load_strict(corpus, data["text_encoder"], f"{path} ['text_encoder']")
        corpus = corpus.eval().to(device or "cpu")
    return GPTCheckpoint(model.eval().to(device or "cpu"), encoder, corpus, opt or {}, folder, opt is None)


# --- saving ---------------------------------------------------------------------------------------------------

def _save(folder: Path, opt: dict, data: dict) -> Path:
    (folder / "model").mkdir(parents=True, exist_ok=True)
    write_opt(folder / "opt.txt", opt)
    torch.save(data, folder / "model" / "finest.tar")
    return folder


def save_vqvae(folder, model: MotionVQVAE, mean, std, *, dataset: str = "t2m", opt: dict | None = None,
               ep: int = 0, total_it: int = 0) -> Path:
    folder = Path(folder)
    full = {"name": folder.name, "dataset_name": dataset, **(opt or {}), "model_kind": family.VQVAE,
            **dataclasses.asdict(model.cfg)}
    _save(folder, full, {"net": model.state_dict(), "ep": int(ep), "total_it": int(total_it)})
    (folder / "meta").mkdir(exist_ok=True)
    np.save(folder / "meta" / "mean.npy", np.asarray(mean, np.float32), allow_pickle=False)
    np.save(folder / "meta" / "std.npy", np.asarray(std, np.float32), allow_pickle=False)
    return folder


def save_gpt(folder, model: TextToMotionGPT, *, corpus_encoder: nn.Module | None = None, dataset: str = "t2m",
             opt: dict | None = None, ep: int = 0, total_it: int = 0) -> Path:
    """``tokenizer_name`` in ``opt`` names the VQVAE folder (else the only one beside it is used)."""
    folder = Path(folder)
    full = {"name": folder.name, "dataset_name": dataset, **(opt or {}), "model_kind": family.GPT,
            "text_encoder": "corpus" if corpus_encoder is not None else "clip", **dataclasses.asdict(model.cfg)}
    data = {"trans": model.state_dict(), "ep": int(ep), "total_it": int(total_it)}
    if corpus_encoder is not None:
        full.update(corpus_encoder.cfg.fields())
        data["text_encoder"] = corpus_encoder.state_dict()
    return _save(folder, full, data)
