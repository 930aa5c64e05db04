"""How the registry recognises T2M-GPT checkpoints (path logic only: nothing is loaded here).

Two layouts:

- **the release** (``VQTrans_pretrained.zip`` unpacked anywhere under the checkpoints root, e.g.
  ``<root>/t2mgpt/pretrained/``): a folder ``VQVAE*`` holding ``net_last.pth`` (the tokenizer, kind
  ``t2mgpt_vqvae``) and a folder ``VQTransformer*`` holding ``net_best_fid.pth`` (the text→motion model, kind
  ``t2mgpt``; ``net_last.pth`` when that is all there is). Neither has an ``opt.txt``: they are built from the
  ``paper`` presets. The transformer takes the only ``VQVAE*`` folder beside it.
- **ours** (the demo models, and what ``python -m worker.train.t2mgpt`` writes): the project's folder layout,
  ``opt.txt`` with ``model_kind: t2mgpt`` or ``t2mgpt_vqvae`` and ``model/finest.tar``.
"""
from __future__ import annotations

from pathlib import Path

FAMILY = "t2mgpt"
GPT = "t2mgpt"
VQVAE = "t2mgpt_vqvae"
KINDS = (GPT, VQVAE)
GENERATORS = (GPT,)  # kinds offered as text→motion systems
OFFICIAL_FILES = {GPT: ("net_best_fid.pth", "net_last.pth"), VQVAE: ("net_last.pth", "net_best_fid.pth")}


def detect(folder: Path, opt: dict) -> str | None:
    """The kind of one of our folders (opt.txt's model_kind), or None."""
    kind = opt.get("model_kind")
    return kind if kind in KINDS else None


def _official_kind(name: str) -> str | None:
    if name.startswith("VQVAE"):
        return VQVAE
    if name.startswith("VQTransformer") or "GPT" in name:
        return GPT
    return None


def official(folder: Path) -> tuple[str, Path] | None:
    """(kind, weights file) of a release folder (no opt.txt), or None when ``folder`` is not one."""
    if (folder / "opt.txt").is_file():
        return None
    kind = _official_kind(folder.name)
    if kind is None:
        return None
    for name in OFFICIAL_FILES[kind]:
        if (folder / name).is_file():
            return kind, folder / name
    return None
