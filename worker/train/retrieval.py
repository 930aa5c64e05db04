"""``python -m worker.train.retrieval --data <data set> --evaluator <name|folder> --tokenizer <name|folder>
--out <folder>``: build a nearest-neighbour retrieval baseline (``worker.tm2t.retrieval``) from the training
split — one folder that serves both directions (motion→text: the caption of the closest training motion;
text→motion: the motion of the closest training caption), registered like any model.

The evaluator and the tokenizer are recorded by name: give folders beside ``--out`` (recorded as their folder
names) or registry names.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from worker.motion.dataset import MotionTextDataset
from worker.tm2t import checkpoints, retrieval

from . import systems
from .evaluate import load_evaluator
from .loop import TrainError, cli, pick_device


def _recorded_name(given: str, out: Path) -> str:
    path = Path(given)
    if (path / "opt.txt").is_file():
        if path.resolve().parent != out.resolve().parent:
            raise TrainError(f"{path}: a folder given by path must sit beside --out ({out.resolve().parent}) so the "
                             f"baseline finds it again; otherwise give its registry name")
        return path.name
    return given


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m worker.train.retrieval", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="data-set folder in the official HumanML3D layout")
    ap.add_argument("--evaluator", required=True, help="evaluator checkpoint (registry name or folder)")
    ap.add_argument("--tokenizer", required=True, help="tokenizer that encodes / decodes the retrieved motions")
    ap.add_argument("--out", required=True, help="folder to write")
    ap.add_argument("--split", default="train", help="split to retrieve from (default train)")
    ap.add_argument("--device", default="auto")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if (out / "model" / "finest.tar").exists():
        raise TrainError(f"{out}: already holds a checkpoint; choose another --out or remove it")
    ev_name, tok_name = _recorded_name(args.evaluator, out), _recorded_name(args.tokenizer, out)
    device = pick_device(args.device)
    torch.set_num_threads(1)
    ev, mean, std, vec, _ = load_evaluator(args.evaluator, Path(args.data), device)
    if ev.mean is None:
        ev.mean, ev.std = mean, std
    tok_entry, _ = systems.entry_for(args.tokenizer)
    tok = checkpoints.load(tok_entry.path, kind="tokenizer", device=device)
    ds = MotionTextDataset(args.data, args.split, mean=ev.mean, std=ev.std, vectorizer=vec)
    if len(ds) == 0:
        raise TrainError(f"{Path(args.data) / (args.split + '.txt')}: no usable samples to retrieve from")
    retrieval.build(out, evaluator=ev, evaluator_name=ev_name, tokenizer=tok, tokenizer_name=tok_name,
                    samples=list(ds), vectorizer=vec, dataset="t2m" if ds.dim == 263 else "kit")
    size = (out / "model" / "finest.tar").stat().st_size
    print(f"retrieval baseline over {len(ds)} {args.split} samples written to {out} ({size / 1e6:.2f} MB)")
    return 0


main = cli(main)

if __name__ == "__main__":
    sys.exit(main())
