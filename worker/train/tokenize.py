"""``python -m worker.train.tokenize``: turn a data set into motion-token files with a trained tokenizer.

Official layout (TM2T ``tokenize_script.py``): for every clip of ``all.txt`` with 40 <= frames < 200 (KIT
24), ``--crops`` passes (5), each cropping (frames // 4) * 4 frames at a random offset, normalising with the
tokenizer's meta statistics and encoding; each pass is one line of space-separated code ids in
``<out>/<id>.txt`` (no sos/eos). ``--out`` defaults to ``<data>/<tokenizer folder name>``, where the m2t and
t2m stages look. Seeded; ``--resume`` keeps files that already have all their lines.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from worker.motion.dataset import read_token_file
from worker.tm2t import checkpoints, decoding

from .data import open_split
from .loop import TrainError, cli, pick_device, pick_threads, seed_everything


def crops(motion: np.ndarray, n: int, unit: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` crops of (len // unit) * unit frames at random offsets."""
    m = (len(motion) // unit) * unit
    return [motion[s:s + m] for s in rng.integers(0, len(motion) - m + 1, size=n)]


def _complete(path: Path, n: int, n_codes: int) -> bool:
    try:
        return len(read_token_file(path, n_codes)) == n
    except Exception:  # noqa: BLE001 -- a partial or damaged file is simply redone
        return False


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m worker.train.tokenize", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="data-set folder in the official HumanML3D layout")
    ap.add_argument("--tokenizer", required=True, help="tokenizer checkpoint folder")
    ap.add_argument("--out", help="token folder (default <data>/<tokenizer folder name>)")
    ap.add_argument("--split", default="all", help="split whose clips are tokenised (default all)")
    ap.add_argument("--crops", type=int, default=5, help="tokenisation passes per clip (default 5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", action="store_true", help="keep the files already complete")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--threads", type=int, help="torch CPU threads (default: by machine load)")
    ap.add_argument("--no-progress", action="store_true")
    return ap


@cli
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.crops < 1:
        raise TrainError(f"--crops must be at least 1, got {args.crops}")
    device = pick_device(args.device)
    pick_threads(args.threads)
    tok = checkpoints.load(args.tokenizer, kind="tokenizer", device=device)
    vq, unit, n_codes = tok.model, tok.model.cfg.unit_length, tok.model.cfg.n_codes
    out = Path(args.out) if args.out else Path(args.data) / tok.path.name
    stamp = out / "tokenizer.json"
    meta = {"tokenizer": str(Path(args.tokenizer).resolve()), "crops": args.crops, "seed": args.seed}
    if out.is_dir() and any(out.glob("*.txt")):
        if not args.resume:
            raise TrainError(f"{out}: already holds token files; pass --resume to complete them, or choose another "
                             f"--out")
        if stamp.is_file() and json.loads(stamp.read_text(encoding="utf-8")) != meta:
            raise TrainError(f"{stamp}: these token files were made with other options ({stamp.read_text().strip()}); "
                             f"choose another --out")
    ds = open_split(args.data, args.split, mean=tok.mean, std=tok.std)
    clips = {s.clip_id: s.motion for s in ds if s.name == s.clip_id}
    # segments whose clip has no whole-clip caption still need the clip's tokens
    for s in ds:
        if s.clip_id not in clips:
            clips[s.clip_id] = np.load(ds.motion_dir / f"{s.clip_id}.npy", allow_pickle=False)
    out.mkdir(parents=True, exist_ok=True)
    stamp.write_text(json.dumps(meta) + "\n", encoding="utf-8")
    rng = seed_everything(args.seed)
    names = sorted(clips)
    todo = []
    for name in names:  # the crops are drawn for every clip, so a resumed run writes what a fresh one would
        pieces = crops(clips[name], args.crops, unit, rng)
        if not (args.resume and _complete(out / f"{name}.txt", args.crops, n_codes)):
            todo.append((name, pieces))
    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="clip", desc="tokenize", disable=args.no_progress)
    with torch.inference_mode():
        for i in range(0, len(todo), args.batch_size):
            chunk = todo[i:i + args.batch_size]
            feats = [p for _, pieces in chunk for p in pieces]
            ids = decoding.features_to_tokens(vq, feats, tok.mean, tok.std, batch_size=256)
            for j, (name, _) in enumerate(chunk):
                rows = ids[j * args.crops:(j + 1) * args.crops]
                tmp = out / f"{name}.txt.tmp"
                tmp.write_text("".join(" ".join(map(str, r)) + "\n" for r in rows), encoding="utf-8")
                tmp.replace(out / f"{name}.txt")
            bar.update(len(chunk))
    bar.close()
    print(f"tokenized {len(todo)} clips ({len(names) - len(todo)} already complete) x {args.crops} crops into {out}",
          flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
