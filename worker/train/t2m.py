"""``python -m worker.train.t2m``: train the text→motion GRU seq2seq (the released TM2T model) on captions
and motion tokens.

Protocol: input = the caption's word vectors (22, with sos/eos, 'unk' vectors past its length) and its
length; target = [sos] + motion tokens + [eos] + pad (one tokenisation pass at random each time, at most 55
ids); cross-entropy over the motion vocabulary ignoring pads; Adam 2e-4, gradient norm clipped at 0.5, as
the official trainer.

Teacher forcing: each batch is teacher-forced with probability ``--tf-ratio`` (default 0.4, the value the
paper's appendix states), otherwise the decoder is fed its own argmax. ``--tf-schedule`` uses what the
official trainer actually does instead: the probability falls linearly from 0.9 to 0.1 over the first 35
epochs and stays at 0.1. ``--cycle M2T_FOLDER`` adds the cycle loss: the decoder's logits become hard
Gumbel-softmax one-hots (tau 1), go through the frozen motion→text model's token embedding, encoder and
(teacher-forced) decoder, and the caption's cross-entropy is added with weight ``--cycle-weight``; only the
text→motion model learns from it. The finest checkpoint is the lowest teacher-forced validation loss.
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch
import torch.nn.functional as F

from worker.tm2t import checkpoints
from worker.tm2t.motion2text import pad_mask, subsequent_mask
from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig, length_mask

from .data import motion_ids, open_split, text_token_samples, vectorizer_for
from .loop import Run, TrainError, add_common_args, add_threads_arg, batches, cli, pick_threads, seed_everything
from .m2t import MAX_MOTION_TOKENS, load_tokenizer, token_dir_for

T2M_GRAD_CLIP = 0.5


def tf_probability(epoch: int, ratio: float, schedule: bool) -> float:
    """Teacher-forcing probability of an epoch: fixed ``ratio``, or the official 0.9 → 0.1 over 35 epochs."""
    if not schedule:
        return ratio
    return max(0.1, 0.9 - 0.8 * epoch / 35)


def batch_tensors(samples, idx, rng, n_codes: int, device):
    """(word vectors (B, 22, dim), caption lengths (B,), target ids (B, longest + 2))."""
    lines = [samples[i].token_lines[int(rng.integers(len(samples[i].token_lines)))] for i in idx]
    width = min(MAX_MOTION_TOKENS, max(len(t) for t in lines) + 2)
    tgt = np.stack([motion_ids(t, n_codes, width) for t in lines])
    embs = np.stack([samples[i].word_embs for i in idx])
    lens = torch.tensor([samples[i].sent_len for i in idx])
    return torch.from_numpy(embs).to(device), lens, torch.from_numpy(tgt).to(device)


def seq2seq_logits(model: TextToMotion, embs, lens, tgt, teacher_forcing: bool) -> torch.Tensor:
    """Logits (B, T-1, vocab) predicting tgt[:, 1:]; fed tgt[:, :-1] or, without teacher forcing, the
    decoder's own argmax after the sos."""
    enc_seq, enc_last = model.text_encoder(embs, lens)
    mask = None if model.cfg.official_quirks else length_mask(lens.to(enc_seq.device), enc_seq.shape[1])
    state = model.motion_decoder_step.start(enc_seq, enc_last, mask)
    tokens, out = tgt[:, 0], []
    for t in range(tgt.shape[1] - 1):
        logits = model.motion_decoder_step.step(tokens, state)
        out.append(logits)
        tokens = tgt[:, t + 1] if teacher_forcing else logits.argmax(-1).detach()
    return torch.stack(out, 1)


def token_loss(logits, gold, pad: int) -> torch.Tensor:
    return F.cross_entropy(logits.reshape(-1, logits.shape[-1]), gold.reshape(-1), ignore_index=pad)


def cycle_loss(m2t, logits: torch.Tensor, tgt: torch.Tensor, word_ids: torch.Tensor) -> torch.Tensor:
    """Caption cross-entropy of the frozen m2t fed hard Gumbel-softmax samples of ``logits`` (straight-through,
    so the gradient reaches the text→motion model); positions past each target's eos are masked as pad."""
    pad = m2t.cfg.src_pad
    onehot = F.gumbel_softmax(logits, tau=1.0, hard=True)
    sos = F.one_hot(tgt[:, :1], logits.shape[-1]).to(onehot.dtype)
    src_onehot = torch.cat([sos, onehot], 1)  # (B, T, vocab)
    enc = m2t.encoder
    x = enc.position_enc((src_onehot @ enc.src_word_emb.weight) * enc.d_model ** 0.5)
    src_mask = pad_mask(tgt, pad)
    for layer in enc.layer_stack:
        x = layer(x, src_mask)
    trg = word_ids[:, :-1]
    trg_mask = pad_mask(trg, m2t.cfg.trg_pad) & subsequent_mask(trg)
    out = m2t.trg_word_prj(m2t.decoder(trg, trg_mask, x, src_mask))
    return token_loss(out, word_ids[:, 1:], m2t.cfg.trg_pad)


def load_data(args):
    tok = load_tokenizer(args.tokenizer)
    n_codes = tok.model.cfg.n_codes
    vec = vectorizer_for(args.data, args.glove)
    token_dir = token_dir_for(args, tok)
    train = text_token_samples(open_split(args.data, "train", vectorizer=vec), token_dir, n_codes)
    val = text_token_samples(open_split(args.data, "val", vectorizer=vec), token_dir, n_codes)
    return tok, vec, train, val


def common_parser(prog: str, doc: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=doc.split("\n\n")[0])
    add_common_args(ap, epochs=30, batch_size=64)
    add_threads_arg(ap)
    ap.add_argument("--tokenizer", required=True, help="tokenizer checkpoint folder (its name goes into opt.txt)")
    ap.add_argument("--tokens", help="motion-token folder (default <data>/<tokenizer folder name>)")
    ap.add_argument("--glove", help="word-vector folder (default <data>/glove)")
    return ap


def build_parser() -> argparse.ArgumentParser:
    ap = common_parser("python -m worker.train.t2m", __doc__)
    ap.add_argument("--tf-ratio", type=float, default=0.4, help="teacher-forcing probability per batch (default 0.4)")
    ap.add_argument("--tf-schedule", action="store_true", help="the official 0.9 -> 0.1 schedule over 35 epochs")
    ap.add_argument("--cycle", metavar="M2T_FOLDER", help="add the cycle loss through this frozen m2t checkpoint")
    ap.add_argument("--cycle-weight", type=float, default=1.0)
    return ap


@cli
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pick_threads(args.threads)
    seed_everything(args.seed)  # before the models are built: their initial weights come from it
    if not 0.0 <= args.tf_ratio <= 1.0:
        raise TrainError(f"--tf-ratio must be between 0 and 1, got {args.tf_ratio}")
    tok, vec, train, val = load_data(args)
    n_codes = tok.model.cfg.n_codes
    cfg = dataclasses.replace(getattr(TextToMotionConfig, args.preset)(tok.dataset), n_codes=n_codes,
                              dim_word=vec.dim)
    model = TextToMotion(cfg)
    m2t = None
    if args.cycle:
        m2t = checkpoints.load(args.cycle, kind="motion2text").model
        if m2t.cfg.n_codes != n_codes or m2t.cfg.n_words != len(vec.words):
            raise TrainError(f"{args.cycle}: its vocabularies ({m2t.cfg.n_codes} codes, {m2t.cfg.n_words} words) "
                             f"differ from this run's ({n_codes} codes, {len(vec.words)} words)")
        m2t.requires_grad_(False)
    options = {"preset": args.preset, "model": dataclasses.asdict(cfg), "tf_ratio": args.tf_ratio,
               "tf_schedule": args.tf_schedule, "cycle": bool(args.cycle), "cycle_weight": args.cycle_weight,
               "lr": args.lr, "batch_size": args.batch_size, "seed": args.seed, "tokenizer": tok.path.name}

    def save_finest(ep: int, it: int) -> None:
        checkpoints.save(args.out, model, dataset=tok.dataset, ep=ep, total_it=it,
                         opt={"stage": "t2m", "preset": args.preset, "tokenizer_name": tok.path.name})

    run = Run(args.out, stage="t2m", config=options, modules={"t2m_model": model}, epochs=args.epochs,
              seed=args.seed, device=args.device, lr=args.lr, grad_clip=T2M_GRAD_CLIP, resume=args.resume,
              progress=not args.no_progress, save_finest=save_finest)
    if m2t is not None:
        m2t.to(run.device).eval()
    pad = cfg.vocab_size - 1
    val_rng = np.random.default_rng(1234)
    val_batches = [batch_tensors(val, idx, val_rng, n_codes, run.device)
                   for idx in batches(len(val), 256, val_rng, shuffle=False)]
    for epoch in run.epochs():
        model.train()
        p_tf = tf_probability(epoch, args.tf_ratio, args.tf_schedule)
        for idx in run.progress(batches(len(train), args.batch_size, run.rng)):
            embs, lens, tgt = batch_tensors(train, idx, run.rng, n_codes, run.device)
            logits = seq2seq_logits(model, embs, lens, tgt, bool(run.rng.random() < p_tf))
            loss = token_loss(logits, tgt[:, 1:], pad)
            if m2t is not None:
                words = torch.from_numpy(np.stack([train[i].word_ids for i in idx])).to(run.device)
                cyc = cycle_loss(m2t, logits, tgt, words)
                run.record(cycle=cyc)
                loss = loss + args.cycle_weight * cyc
            run.step(loss)
        model.eval()
        with torch.no_grad():
            val_loss = float(np.mean([float(token_loss(seq2seq_logits(model, e, ln, t, True), t[:, 1:], pad))
                                      for e, ln, t in val_batches]))
        run.end_epoch(val_loss=val_loss, tf_probability=p_tf)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
