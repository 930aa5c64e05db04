"""``python -m worker.train.m2t``: train the motion→text transformer on motion tokens and captions.

Official protocol (TM2T ``train_m2t_transformer``): source = [sos] + motion tokens + [eos], padded to 55
(one of the clip's tokenisation passes at random each time it is drawn); target = the caption's word ids
with sos/eos (22, pad = vocabulary size); teacher-forced cross-entropy ignoring pads; Adam 2e-4, batch 64.
Augmentation as the official data set: with probability 1/3 the first token is dropped and with 1/3 the
last (a 4-frame head or tail cut of the motion; ``--no-aug`` turns it off).

The finest checkpoint is the epoch with the highest validation BLEU-4 (each validation motion captioned by
beam search 2, as the evaluation does, against its own captions); ``--select loss`` picks the lowest
validation cross-entropy instead, as the official trainer. Cross-entropy keeps falling after the captions
stop improving: on the 1000-clip demo corpus the two picks differ by several epochs.
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from worker.tm2t import checkpoints, decoding
from worker.tm2t.motion2text import MotionToText, MotionToTextConfig

from .caption_metrics import nlg_scores
from .data import motion_ids, motion_references, open_split, text_token_samples, vectorizer_for
from .loop import Run, TrainError, add_common_args, add_threads_arg, batches, cli, pick_threads, seed_everything

MAX_MOTION_TOKENS = 55  # incl. sos/eos, as the official data set


def token_dir_for(args, tokenizer: checkpoints.Checkpoint) -> Path:
    """``--tokens``, else ``<data>/<tokenizer folder name>`` (where ``worker.train.tokenize`` writes)."""
    return Path(args.tokens) if args.tokens else Path(args.data) / tokenizer.path.name


def load_tokenizer(path) -> checkpoints.Checkpoint:
    if not path:
        raise TrainError("--tokenizer: give the tokenizer checkpoint folder the motion tokens were made with")
    return checkpoints.load(path, kind="tokenizer")


def pick_tokens(sample, rng: np.random.Generator, augment: bool) -> list[int]:
    line = sample.token_lines[int(rng.integers(len(sample.token_lines)))]
    if augment and len(line) > 1:
        coin = int(rng.integers(3))
        line = line[1:] if coin == 1 else line[:-1] if coin == 2 else line
    return line


def batch_tensors(samples, idx, rng, n_codes: int, augment: bool, device):
    src = np.stack([motion_ids(pick_tokens(samples[i], rng, augment), n_codes, MAX_MOTION_TOKENS) for i in idx])
    trg = np.stack([samples[i].word_ids for i in idx])
    return torch.from_numpy(src).to(device), torch.from_numpy(trg).to(device)


def caption_loss(model: MotionToText, src: torch.Tensor, trg: torch.Tensor) -> torch.Tensor:
    logits = model(src, trg[:, :-1])
    return F.cross_entropy(logits.reshape(-1, logits.shape[-1]), trg[:, 1:].reshape(-1),
                           ignore_index=model.cfg.trg_pad)


def validation_bleu4(model: MotionToText, motions: list[tuple[list[int], list[str]]], vec) -> float:
    """Corpus BLEU-4 of beam-2 captions of the validation motions against their own references."""
    ids = decoding.captions(model, [tokens for tokens, _ in motions], method="beam")
    return nlg_scores([" ".join(vec.itos(w) for w in row) for row in ids], [refs for _, refs in motions])["Bleu_4"]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m worker.train.m2t", description=__doc__.split("\n\n")[0])
    add_common_args(ap, epochs=30, batch_size=64)
    add_threads_arg(ap)
    ap.add_argument("--tokenizer", required=True, help="tokenizer checkpoint folder (its name goes into opt.txt)")
    ap.add_argument("--tokens", help="motion-token folder (default <data>/<tokenizer folder name>)")
    ap.add_argument("--glove", help="word-vector folder (default <data>/glove)")
    ap.add_argument("--no-aug", action="store_true", help="no first/last token drop")
    ap.add_argument("--dropout", type=float, help="transformer dropout (default: the preset's, 0.1; the small "
                                                  "demo corpus over-fits with it)")
    ap.add_argument("--select", choices=("bleu4", "loss"), default="bleu4",
                    help="what picks finest.tar: validation BLEU-4 (default) or validation cross-entropy")
    return ap


@cli
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pick_threads(args.threads)
    seed_everything(args.seed)  # before the models are built: their initial weights come from it
    tok = load_tokenizer(args.tokenizer)
    n_codes = tok.model.cfg.n_codes
    vec = vectorizer_for(args.data, args.glove)
    token_dir = token_dir_for(args, tok)
    train = text_token_samples(open_split(args.data, "train", vectorizer=vec), token_dir, n_codes)
    val_split = open_split(args.data, "val", vectorizer=vec)
    val = text_token_samples(val_split, token_dir, n_codes)
    val_motions = motion_references(val_split, token_dir, n_codes) if args.select == "bleu4" else []
    dataset = tok.dataset
    cfg = (MotionToTextConfig.paper(dataset) if args.preset == "paper"
           else MotionToTextConfig.demo(dataset, n_words=len(vec.words)))
    cfg = dataclasses.replace(cfg, n_codes=n_codes, n_words=len(vec.words))
    if args.dropout is not None:
        if not 0 <= args.dropout < 1:
            raise TrainError(f"--dropout {args.dropout}: must be in [0, 1)")
        cfg = dataclasses.replace(cfg, dropout=args.dropout)
    model = MotionToText(cfg)
    options = {"preset": args.preset, "model": dataclasses.asdict(cfg), "augment": not args.no_aug, "lr": args.lr,
               "batch_size": args.batch_size, "seed": args.seed, "tokenizer": tok.path.name,
               "select": args.select}

    def save_finest(ep: int, it: int) -> None:
        checkpoints.save(args.out, model, dataset=dataset, ep=ep, total_it=it,
                         opt={"stage": "m2t", "preset": args.preset, "tokenizer_name": tok.path.name})

    run = Run(args.out, stage="m2t", config=options, modules={"m2t_transformer": model}, epochs=args.epochs,
              seed=args.seed, device=args.device, lr=args.lr, resume=args.resume, progress=not args.no_progress,
              save_finest=save_finest)
    val_rng = np.random.default_rng(1234)
    val_batches = [batch_tensors(val, idx, val_rng, n_codes, False, run.device)
                   for idx in batches(len(val), 256, val_rng, shuffle=False)]
    for _ in run.epochs():
        model.train()
        for idx in run.progress(batches(len(train), args.batch_size, run.rng)):
            run.step(caption_loss(model, *batch_tensors(train, idx, run.rng, n_codes, not args.no_aug, run.device)))
        model.eval()
        with torch.no_grad():
            val_loss = float(np.mean([float(caption_loss(model, s, t)) for s, t in val_batches]))
            if args.select == "bleu4":
                bleu4 = validation_bleu4(model, val_motions, vec)
                run.end_epoch(val_loss=val_loss, select=-bleu4, val_bleu4=bleu4)
            else:
                run.end_epoch(val_loss=val_loss)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
