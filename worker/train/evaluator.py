"""``python -m worker.train.evaluator --data <data set> --out <folder> [--preset demo|paper]``: train the
text-motion evaluator (``text_mot_match``) whose embedding space every metric uses.

Two phases in one resumable run, as the official code's two trainers:

1. ``--movement-epochs`` (official: the separate ``Decomp`` stage): the movement encoder is trained as an
   autoencoder with a transposed-convolution decoder on random 40-frame windows — L1 reconstruction of all
   features, plus 0.001 × mean |latent| (sparsity) and 0.001 × L1 between successive latents (smoothness).
2. ``--epochs``: the movement encoder is frozen; the text and motion encoders learn the co-embedding with the
   contrastive loss (margin 10): each batch pairs every caption with its own motion (pulled together) and
   with the motion ``shift`` places on (pushed beyond the margin), ``shift`` drawn per batch in 1..B-1 (the
   official draw includes 0, which makes the "negative" pairs the positive ones; we leave that out).
   Samples are drawn as the official evaluation loader draws them: a random caption, a crop to a multiple
   of 4 frames at a random offset, z-normalised, zero-padded to 196 frames.

Validation after each phase-2 epoch: the contrastive loss and R-precision (batches of 32) on the ``val``
split with fixed draws; ``finest.tar`` keeps the epoch with the lowest validation loss. Motions are
normalised with the data set's Mean and Std whose root and contact entries are divided by 5 (the official
evaluator's ``Comp_v6`` statistics); they are saved as the folder's ``meta/`` and the word vectors used are
copied to ``<out>/glove`` so the folder is self-contained.
"""
from __future__ import annotations

import argparse
import dataclasses
import shutil
import sys
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from worker.motion.dataset import MotionTextDataset, checkpoint_std, load_stats, normalise
from worker.motion.text import WordVectorizer
from worker.tm2t import checkpoints
from worker.tm2t.evaluator import (
    EvaluatorConfig,
    MovementConvDecoder,
    TextMotionEvaluator,
    contrastive_loss,
)

from . import metrics
from .loop import Run, TrainError, add_common_args, batches, cli

WINDOW = 40  # autoencoder windows (frames); every kept clip has at least 40
SPARSITY = SMOOTHNESS = 0.001  # official lambda_sparsity / lambda_smooth
MARGIN = 10.0


@dataclasses.dataclass
class Corpus:
    train: MotionTextDataset
    val: MotionTextDataset | None
    vectorizer: WordVectorizer
    glove: Path
    mean: np.ndarray
    std: np.ndarray  # the checkpoint statistics (Std with root and contacts / 5)


def load_corpus(data, glove=None) -> Corpus:
    data = Path(data)
    glove = Path(glove) if glove else data / "glove"
    vec = WordVectorizer(glove)
    mean, std = load_stats(data)
    std = checkpoint_std(std)
    train = MotionTextDataset(data, "train", mean=mean, std=std, vectorizer=vec)
    if len(train) < 2:
        raise TrainError(f"{data / 'train.txt'}: {len(train)} usable samples (clips of 40–199 frames with a caption); "
                         f"the evaluator needs at least 2")
    val = MotionTextDataset(data, "val", mean=mean, std=std, vectorizer=vec) if (data / "val.txt").is_file() else None
    if val is not None and len(val) < 2:
        raise TrainError(f"{data / 'val.txt'}: {len(val)} usable samples; validation needs at least 2")
    return Corpus(train, val, vec, glove, mean, std)


def pair_batch(ds: MotionTextDataset, idx, rng: np.random.Generator, device) -> tuple[torch.Tensor, ...]:
    """(word_embs, pos_ohot, sent_lens, motions, m_lens) of the official evaluation draw for samples idx."""
    items = [ds.eval_item(int(i), rng) for i in idx]
    as_t = lambda xs, dt=torch.float32: torch.from_numpy(np.stack(xs)).to(device=device, dtype=dt)
    return (as_t([it.word_embs for it in items]), as_t([it.pos_ohot for it in items]),
            torch.tensor([it.sent_len for it in items]), as_t([it.motion for it in items]),
            torch.tensor([it.m_length for it in items], device=device))


def window_batch(ds: MotionTextDataset, idx, rng: np.random.Generator, device) -> torch.Tensor:
    out = []
    for i in idx:
        m = ds[int(i)].motion
        s = int(rng.integers(0, len(m) - WINDOW + 1))
        out.append(normalise(m[s:s + WINDOW], ds.mean, ds.std))
    return torch.from_numpy(np.stack(out)).to(device=device, dtype=torch.float32)


def autoencoder_loss(model: TextMotionEvaluator, decoder, x: torch.Tensor) -> torch.Tensor:
    z = model.movements(x)
    recon = decoder(z)
    return (F.l1_loss(recon, x) + SPARSITY * z.abs().mean()
            + SMOOTHNESS * F.l1_loss(z[:, 1:], z[:, :-1]))


def pair_loss(model: TextMotionEvaluator, batch, rng: np.random.Generator, margin: float):
    words, pos, lens, motions, m_lens = batch
    with torch.no_grad():
        movements = model.movements(motions)  # frozen after phase 1
    text = model.encode_text(words, pos, lens)
    motion = model.encode_motion(motions, m_lens, movements)
    shift = int(rng.integers(1, len(lens)))
    return contrastive_loss(text, motion, shift, margin), text, motion


@torch.no_grad()
def validate(model: TextMotionEvaluator, ds: MotionTextDataset, batch_size: int, margin: float, device,
             seed: int = 0) -> dict:
    """Contrastive loss and R-precision on ``ds`` with draws fixed by ``seed`` (comparable across epochs)."""
    model.eval()
    rng = np.random.default_rng(seed)
    losses, texts, motions = [], [], []
    for idx in batches(len(ds), batch_size, rng, shuffle=False):
        if len(idx) < 2:
            continue
        (loss, _, _), t, m = pair_loss(model, pair_batch(ds, idx, rng, device), rng, margin)
        losses.append(float(loss) * len(idx))
        texts.append(t.cpu().numpy())
        motions.append(m.cpu().numpy())
    texts, motions = np.concatenate(texts), np.concatenate(motions)
    out = {"val_loss": sum(losses) / len(texts), "val_mm_dist": metrics.matching_score(texts, motions)}
    if len(texts) >= metrics.R_PRECISION_BATCH:
        r, _ = metrics.r_precision(texts, motions, rng=np.random.default_rng(seed))
        out.update(val_top1=float(r[0]), val_top3=float(r[2]))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m worker.train.evaluator", description=__doc__.split("\n\n")[0])
    add_common_args(ap, epochs=25, batch_size=32)
    ap.set_defaults(lr=None)
    next(a for a in ap._actions if a.dest == "lr").help = "Adam learning rate (default 1e-3 for demo, 2e-4 for paper)"
    ap.add_argument("--movement-epochs", type=int, default=3,
                    help="autoencoder epochs that pre-train the movement encoder (default 3)")
    ap.add_argument("--margin", type=float, default=MARGIN, help=f"contrastive margin (default {MARGIN:g})")
    ap.add_argument("--glove", default=None, help="word-vector folder (default <data>/glove)")
    ap.add_argument("--threads", type=int, default=1,
                    help="CPU threads for torch (default 1: these small GRUs gain little from more, and several "
                         "threads on a busy machine spin far longer than they compute)")
    args = ap.parse_args(argv)
    if args.lr is None:  # the paper's 2e-4; the small demo model learns as well and faster with 1e-3
        args.lr = 1e-3 if args.preset == "demo" else 2e-4
    if args.movement_epochs < 0:
        ap.error("--movement-epochs must be >= 0")
    if args.batch_size < 2:
        ap.error("--batch-size must be at least 2 (the loss pairs captions with other motions)")
    if args.threads < 1:
        ap.error("--threads must be at least 1")
    torch.set_num_threads(args.threads)
    corpus = load_corpus(args.data, args.glove)
    dataset = "t2m" if corpus.train.dim == 263 else "kit"
    preset = getattr(EvaluatorConfig, args.preset)(dataset)
    cfg = dataclasses.replace(preset, dim_word=corpus.vectorizer.dim)
    model = TextMotionEvaluator(cfg)
    decoder = MovementConvDecoder(cfg.dim_movement_latent, cfg.dim_movement_enc_hidden, cfg.dim_pose)
    out = Path(args.out)

    def save_finest(ep: int, it: int) -> None:
        checkpoints.save(out, model, dataset=dataset, mean=corpus.mean, std=corpus.std, ep=ep, total_it=it,
                         opt={"preset": args.preset, "margin": args.margin, "train_data": str(Path(args.data))})

    run = Run(out, stage="evaluator", modules={"movement_encoder": model.movement_encoder,
                                               "text_encoder": model.text_encoder,
                                               "motion_encoder": model.motion_encoder, "movement_decoder": decoder},
              config={"preset": args.preset, "movement_epochs": args.movement_epochs, "margin": args.margin,
                      "batch_size": args.batch_size, **dataclasses.asdict(cfg)},
              epochs=args.movement_epochs + args.epochs, save_finest=save_finest, seed=args.seed,
              device=args.device, lr=args.lr, resume=args.resume, progress=not args.no_progress)
    if not (out / "glove").is_dir():
        shutil.copytree(corpus.glove, out / "glove")
    train, device = corpus.train, run.device
    for epoch in run.epochs():
        if epoch < args.movement_epochs:
            model.movement_encoder.train()
            decoder.train()
            for idx in run.progress(batches(len(train), args.batch_size, run.rng, drop_last=True),
                                    desc=f"movement autoencoder {epoch + 1}/{args.movement_epochs}"):
                run.step(autoencoder_loss(model, decoder, window_batch(train, idx, run.rng, device)),
                         keys=["movement_encoder", "movement_decoder"])
            run.end_epoch(phase="movement")
            continue
        model.movement_encoder.eval()  # frozen
        model.text_encoder.train()
        model.motion_encoder.train()
        for idx in run.progress(batches(len(train), args.batch_size, run.rng, drop_last=True)):
            (loss, pos, neg), _, _ = pair_loss(model, pair_batch(train, idx, run.rng, device), run.rng, args.margin)
            run.record(pos=pos, neg=neg)
            run.step(loss, keys=["text_encoder", "motion_encoder"])
        val = validate(model, corpus.val, args.batch_size, args.margin, device) if corpus.val else {}
        run.end_epoch(val_loss=val.pop("val_loss", None), phase="co-embedding", **val)
    print(f"evaluator written to {out} (finest: lowest validation loss)")
    return 0


main = cli(main)

if __name__ == "__main__":
    sys.exit(main())
