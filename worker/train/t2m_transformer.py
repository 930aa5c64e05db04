"""``python -m worker.train.t2m_transformer``: train the transformer text→motion variant (official
``TransformerV1``, no released checkpoint) on captions and motion tokens.

Same data as ``worker.train.t2m`` (word vectors in, [sos] + tokens + [eos] + pad out); the official trainer
teacher-forces every batch, cross-entropy ignoring pads, Adam 2e-4. The finest checkpoint is the lowest
validation loss.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from worker.tm2t import checkpoints
from worker.tm2t.text2motion_transformer import TextToMotionTransformer, TextToMotionTransformerConfig

from .loop import Run, batches, cli, pick_threads, seed_everything
from .t2m import batch_tensors, common_parser, load_data, token_loss


def logits_of(model: TextToMotionTransformer, embs, lens, tgt) -> torch.Tensor:
    return model(embs, lens, tgt[:, :-1])


def build_parser():
    return common_parser("python -m worker.train.t2m_transformer", __doc__)


@cli
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pick_threads(args.threads)
    seed_everything(args.seed)  # before the models are built: their initial weights come from it
    tok, vec, train, val = load_data(args)
    n_codes = tok.model.cfg.n_codes
    cfg = dataclasses.replace(getattr(TextToMotionTransformerConfig, args.preset)(tok.dataset), n_codes=n_codes,
                              dim_word=vec.dim)
    model = TextToMotionTransformer(cfg)
    options = {"preset": args.preset, "model": dataclasses.asdict(cfg), "lr": args.lr, "batch_size": args.batch_size,
               "seed": args.seed, "tokenizer": tok.path.name}

    def save_finest(ep: int, it: int) -> None:
        checkpoints.save(args.out, model, dataset=tok.dataset, ep=ep, total_it=it,
                         opt={"stage": "t2m_transformer", "preset": args.preset, "tokenizer_name": tok.path.name})

    run = Run(args.out, stage="t2m_transformer", config=options, modules={"t2m_transformer": model},
              epochs=args.epochs, seed=args.seed, device=args.device, lr=args.lr, resume=args.resume,
              progress=not args.no_progress, save_finest=save_finest)
    val_rng = np.random.default_rng(1234)
    val_batches = [batch_tensors(val, idx, val_rng, n_codes, run.device)
                   for idx in batches(len(val), 256, val_rng, shuffle=False)]
    for _ in run.epochs():
        model.train()
        for idx in run.progress(batches(len(train), args.batch_size, run.rng)):
            embs, lens, tgt = batch_tensors(train, idx, run.rng, n_codes, run.device)
            run.step(token_loss(logits_of(model, embs, lens, tgt), tgt[:, 1:], cfg.pad))
        model.eval()
        with torch.no_grad():
            val_loss = float(np.mean([float(token_loss(logits_of(model, e, ln, t), t[:, 1:], cfg.pad))
                                      for e, ln, t in val_batches]))
        run.end_epoch(val_loss=val_loss)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
