"""``python -m worker.train.t2mgpt``: the T2M-GPT demo models, from scratch, by one command — the
MotionEval-Synth corpus (the TM2T demo's: 1000 clips, seed 0, unless ``--data`` names one), the VQ-VAE, the
tokenisation, the transformer with its corpus text encoder, then the shipped folder and its metrics.

    python -m worker.train.t2mgpt --out worker/t2mgpt/demo_checkpoints            # a few CPU-minutes

Stages (a bar each, counting iterations; ``--work`` keeps the corpus, the token files and the log):

1. **vqvae** — random 64-frame windows of the training clips, normalised with the data set's Mean and the
   checkpoint std (root and foot contacts ÷ 5, TM2T's tokenizer meta, which the release's own data loaders
   read too); loss = smooth-L1 reconstruction of all dims + 0.5 × smooth-L1 of the joint positions (dims
   4…66, the release's "velocity" loss) + 0.02 × commitment; the EMA-reset codebook moves without gradients.
   AdamW; the release's options are 2e-4 for 300k iterations of batch 256 — the demo takes 1e-3, a few
   hundred iterations of batch 64.
2. **tokenize** — every clip of the corpus (train, val and test), 5 crops of (frames // 4)·4 frames at
   random offsets, one line of codes each in ``<work>/tokens/<id>.txt`` (the TM2T token-file format).
3. **gpt** — each caption (sub-segment captions with their slice of the codes) with one of its clip's lines;
   as the release: with probability 1/3 the first or the last code is dropped, the target is the codes + end
   (pad after it), the input is the target shifted right with half of its ids replaced by random codes
   (``pkeep`` 0.5, the release's ``corruption05``), cross-entropy over the codes and the end, per caption
   then averaged. In CLIP's place (it cannot be fetched here) a small text encoder over the corpus's word
   vectors (``worker.t2mgpt.text.CorpusTextEncoder``) trains together with the transformer.
4. **ship** — ``<out>/t2mgpt_vqvae`` (opt.txt, model/finest.tar, meta/), ``<out>/t2mgpt`` (with the text
   encoder), ``<out>/glove`` (the corpus's word vectors), ``training.json`` and ``README.md``; each model is
   its lowest-validation-loss iteration.
5. **evaluate** — ``python -m worker.train.evaluate`` with ``demo/evaluator`` on the test split, T2M-GPT
   beside TM2T's ``demo/t2m`` in the same run (``--no-evaluate`` skips it).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from worker.motion.dataset import checkpoint_std, load_stats, normalise
from worker.t2mgpt import checkpoints as t2mgpt_checkpoints
from worker.t2mgpt import pipeline as t2mgpt_pipeline
from worker.t2mgpt.gpt import GPTConfig, TextToMotionGPT
from worker.t2mgpt.text import CorpusTextConfig, CorpusTextEncoder
from worker.t2mgpt.vqvae import MotionVQVAE, VQVAEConfig

from .data import open_split, text_token_samples, vectorizer_for
from .loop import TrainError, cli, pick_device, pick_threads, seed_everything

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "t2mgpt" / "demo_checkpoints"
WINDOW = 64


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _bar(total: int, desc: str, disable: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{desc:<9}", unit="it", disable=disable, dynamic_ncols=True)


# --- 1. the VQ-VAE --------------------------------------------------------------------------------------------

def _windows(motions: list[np.ndarray], n: int, rng: np.random.Generator) -> np.ndarray:
    picks = rng.integers(0, len(motions), n)
    out = np.empty((n, WINDOW, motions[0].shape[1]), np.float32)
    for j, i in enumerate(picks):
        m = motions[i]
        s = rng.integers(0, len(m) - WINDOW + 1)
        out[j] = m[s:s + WINDOW]
    return out


def vq_loss(model: MotionVQVAE, x: torch.Tensor, commit: float = 0.02, vel: float = 0.5):
    rec, commit_loss, perplexity = model(x)
    n_joints = 22 if model.cfg.dim_pose == 263 else 21
    pos = slice(4, 4 + (n_joints - 1) * 3)
    loss = F.smooth_l1_loss(rec, x) + vel * F.smooth_l1_loss(rec[..., pos], x[..., pos]) + commit * commit_loss
    return loss, F.l1_loss(rec, x), perplexity


def train_vqvae(cfg: VQVAEConfig, train: list[np.ndarray], val: list[np.ndarray], args, rng, device, log):
    model = MotionVQVAE(cfg).to(device)
    model.vqvae.quantizer.generator = torch.Generator().manual_seed(args.seed)
    opt = torch.optim.AdamW(model.parameters(), lr=args.vq_lr, betas=(0.9, 0.99), weight_decay=0.0)
    val_x = torch.from_numpy(_windows(val, 128, np.random.default_rng(args.seed + 1))).to(device)
    best, best_state, bar = float("inf"), None, _bar(args.vq_iters, "vqvae", args.no_progress)
    warm = max(1, args.vq_iters // 10)
    for it in range(1, args.vq_iters + 1):
        for g in opt.param_groups:
            g["lr"] = args.vq_lr * min(1.0, it / warm)
        model.train()
        x = torch.from_numpy(_windows(train, args.batch_size, rng)).to(device)
        loss, l1, ppl = vq_loss(model, x)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        bar.update(1)
        bar.set_postfix(loss=f"{loss.item():.3f}", ppl=f"{ppl.item():.0f}")
        if it % args.eval_every == 0 or it == args.vq_iters:
            model.eval()
            with torch.no_grad():
                _, val_l1, val_ppl = vq_loss(model, val_x)
            record = {"stage": "vqvae", "iter": it, "loss": round(loss.item(), 5), "train_l1": round(l1.item(), 5),
                      "val_l1": round(val_l1.item(), 5), "val_perplexity": round(val_ppl.item(), 1),
                      "best": val_l1.item() < best}
            log(record)
            if val_l1.item() < best:
                best = val_l1.item()
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    bar.close()
    model.load_state_dict(best_state)
    return model.eval(), best


# --- 2. tokenisation ------------------------------------------------------------------------------------------

def tokenize_corpus(vq: t2mgpt_checkpoints.VQCheckpoint, data: Path, out: Path, rng, crops: int = 5,
                    progress: bool = True) -> int:
    from .tokenize import crops as crop_list

    out.mkdir(parents=True, exist_ok=True)
    unit = vq.model.cfg.unit_length
    clips: dict[str, np.ndarray] = {}
    for split in ("train", "val", "test"):
        ds = open_split(data, split)
        clips.update({s.clip_id: s.motion for s in ds if s.name == s.clip_id})
        for s in ds:  # segments whose clip has no whole-clip caption still need the clip's codes
            if s.clip_id not in clips:
                clips[s.clip_id] = np.load(ds.motion_dir / f"{s.clip_id}.npy", allow_pickle=False)
    bar = _bar(len(clips), "tokenize", not progress)
    for cid, motion in sorted(clips.items()):
        lines = t2mgpt_pipeline.encode(vq, crop_list(motion, crops, unit, rng))
        (out / f"{cid}.txt").write_text("\n".join(" ".join(map(str, li)) for li in lines) + "\n", encoding="utf-8")
        bar.update(1)
    bar.close()
    return len(clips)


# --- 3. the transformer ---------------------------------------------------------------------------------------

def gpt_batch(samples, idx, cfg: GPTConfig, rng, train: bool, pkeep: float):
    """(input ids (B, L), target ids (B, L+1), lengths, word vectors, caption lengths)."""
    rows, lens = [], []
    for i in idx:
        s = samples[i]
        codes = list(s.token_lines[rng.integers(len(s.token_lines))])[: cfg.max_tokens]
        if train and len(codes) > 1 and rng.random() < 1 / 3:
            codes = codes[:-1] if rng.random() < 0.5 else codes[1:]
        rows.append(codes)
        lens.append(len(codes))
    width = max(lens) + 1
    target = np.full((len(idx), width), cfg.pad, np.int64)
    for j, codes in enumerate(rows):
        target[j, : len(codes)] = codes
        target[j, len(codes)] = cfg.end
    inp = target[:, :-1].copy()
    if train and pkeep < 1:
        noise = rng.integers(0, cfg.n_codes, inp.shape)
        inp = np.where(rng.random(inp.shape) < pkeep, inp, noise)
    embs = torch.from_numpy(np.stack([samples[i].word_embs for i in idx])).float()
    cap = torch.tensor([samples[i].sent_len for i in idx])
    return torch.from_numpy(inp), torch.from_numpy(target), torch.tensor(lens), embs, cap


def gpt_loss(gpt, enc, batch, device):
    inp, target, lens, embs, cap = batch
    logits = gpt(inp.to(device), enc(embs.to(device), cap))
    target = target.to(device)
    keep = torch.arange(target.shape[1], device=device)[None, :] <= lens.to(device)[:, None]  # codes + end
    ce = F.cross_entropy(logits.transpose(1, 2), target.clamp(max=logits.shape[-1] - 1), reduction="none")
    per_caption = (ce * keep).sum(1) / keep.sum(1)
    correct = ((logits.argmax(-1) == target) & keep).sum().item() / keep.sum().item()
    return per_caption.mean(), correct


def train_gpt(cfg: GPTConfig, tcfg: CorpusTextConfig, train, val, args, rng, device, log):
    gpt, enc = TextToMotionGPT(cfg).to(device), CorpusTextEncoder(tcfg).to(device)
    params = [p for p in [*gpt.parameters(), *enc.parameters()] if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=args.gpt_lr, betas=(0.5, 0.9), weight_decay=1e-6)
    val_rng = np.random.default_rng(args.seed + 2)
    val_batches = [gpt_batch(val, val_rng.permutation(len(val))[:256], cfg, val_rng, False, 1.0)]
    best, best_state, bar = float("inf"), None, _bar(args.gpt_iters, "gpt", args.no_progress)
    warm = max(1, args.gpt_iters // 10)
    for it in range(1, args.gpt_iters + 1):
        for g in opt.param_groups:
            g["lr"] = args.gpt_lr * min(1.0, it / warm)
        gpt.train()
        enc.train()
        batch = gpt_batch(train, rng.integers(0, len(train), args.batch_size), cfg, rng, True, args.pkeep)
        loss, acc = gpt_loss(gpt, enc, batch, device)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        bar.update(1)
        bar.set_postfix(loss=f"{loss.item():.3f}", acc=f"{acc:.2f}")
        if it % args.eval_every == 0 or it == args.gpt_iters:
            gpt.eval()
            enc.eval()
            with torch.no_grad():
                vl, vacc = gpt_loss(gpt, enc, val_batches[0], device)
            log({"stage": "gpt", "iter": it, "loss": round(loss.item(), 5), "train_acc": round(acc, 4),
                 "val_loss": round(vl.item(), 5), "val_acc": round(vacc, 4), "best": vl.item() < best})
            if vl.item() < best:
                best = vl.item()
                best_state = ({k: v.detach().clone() for k, v in gpt.state_dict().items()},
                              {k: v.detach().clone() for k, v in enc.state_dict().items()})
    bar.close()
    gpt.load_state_dict(best_state[0])
    enc.load_state_dict(best_state[1])
    return gpt.eval(), enc.eval(), best


# --- the command ----------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m worker.train.t2mgpt", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help=f"where the demo models go (default {DEFAULT_OUT})")
    ap.add_argument("--work", default="var/t2mgpt_training", help="corpus, token files, log (must not hold a run)")
    ap.add_argument("--data", help="an existing data-set folder (default: make MotionEval-Synth in --work)")
    ap.add_argument("--clips", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vq-iters", type=int, default=400)
    ap.add_argument("--gpt-iters", type=int, default=550)
    ap.add_argument("--vq-lr", type=float, default=1e-3)
    ap.add_argument("--gpt-lr", type=float, default=2e-3)
    ap.add_argument("--pkeep", type=float, default=0.5, help="share of input codes kept (the release: 0.5)")
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--eval-every", type=int, default=50)
    ap.add_argument("--replications", type=int, default=20)
    ap.add_argument("--mm-texts", type=int, default=32)
    ap.add_argument("--no-evaluate", action="store_true")
    ap.add_argument("--only-evaluate", action="store_true",
                    help="score the models already in --out (trained into --work) and add the metrics to training.json")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--no-progress", action="store_true")
    return ap


@cli
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    work, out = Path(args.work), Path(args.out)
    if args.only_evaluate:
        summary = json.loads((out / "training.json").read_text(encoding="utf-8"))
        summary["metrics"] = evaluate(Path(args.data or summary["data"]), out, work, args)
        summary["size_bytes"] = sum(p.stat().st_size for p in out.rglob("*") if p.is_file() and p.name != "README.md")
        (out / "training.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        (out / "README.md").write_text(readme_text(summary), encoding="utf-8")
        return 0
    if (work / "train_log.jsonl").exists():
        raise TrainError(f"{work}: already holds a run; pass a new --work folder")
    work.mkdir(parents=True, exist_ok=True)
    device = pick_device(args.device)
    threads = pick_threads(args.threads)
    rng = seed_everything(args.seed)
    load = [round(os.getloadavg()[0], 2)]
    seconds: dict[str, float] = {}
    logf = open(work / "train_log.jsonl", "w", encoding="utf-8")  # noqa: SIM115 -- closed below

    def log(record):
        logf.write(json.dumps(record) + "\n")
        logf.flush()

    try:
        if args.data:
            data = Path(args.data)
        else:
            from worker.motion.synth import write_corpus

            data = work / "synth"
            t = time.perf_counter()
            write_corpus(data, args.clips, seed=args.seed, progress=not args.no_progress, jobs=2)
            seconds["corpus"] = round(time.perf_counter() - t, 1)
        t_train, cpu_train = time.perf_counter(), _cpu()
        mean, std = load_stats(data)
        std = checkpoint_std(std)
        dim = len(mean)
        dataset = "t2m" if dim == 263 else "kit"
        vq_cfg, gpt_cfg = VQVAEConfig.demo(dataset), GPTConfig.demo(dataset)
        tcfg = CorpusTextConfig(dim_text=gpt_cfg.dim_text)

        def norm_clips(split):
            clips = [normalise(s.motion, mean, std).astype(np.float32) for s in open_split(data, split)
                     if s.name == s.clip_id and len(s.motion) >= WINDOW]
            if not clips:
                raise TrainError(f"{data}/{split}.txt: no clip of at least {WINDOW} frames")
            return clips

        t = time.perf_counter()
        vq, vq_val = train_vqvae(vq_cfg, norm_clips("train"), norm_clips("val"), args, rng, device, log)
        seconds["vqvae"] = round(time.perf_counter() - t, 1)
        staging = work / "models"
        vq_dir = t2mgpt_checkpoints.save_vqvae(staging / "t2mgpt_vqvae", vq, mean, std, dataset=dataset,
                                               opt={"train_iters": args.vq_iters, "val_l1": round(vq_val, 5)})
        vq_ck = t2mgpt_checkpoints.load_vqvae(vq_dir, device=device)
        t = time.perf_counter()
        tokenize_corpus(vq_ck, data, work / "tokens", np.random.default_rng(args.seed), progress=not args.no_progress)
        seconds["tokenize"] = round(time.perf_counter() - t, 1)
        vec = vectorizer_for(data)
        train = text_token_samples(open_split(data, "train", vectorizer=vec), work / "tokens", vq_cfg.n_codes)
        val = text_token_samples(open_split(data, "val", vectorizer=vec), work / "tokens", vq_cfg.n_codes)
        t = time.perf_counter()
        gpt, enc, gpt_val = train_gpt(gpt_cfg, tcfg, train, val, args, rng, device, log)
        seconds["gpt"] = round(time.perf_counter() - t, 1)
        t2mgpt_checkpoints.save_gpt(staging / "t2mgpt", gpt, corpus_encoder=enc, dataset=dataset,
                                    opt={"tokenizer_name": "t2mgpt_vqvae", "train_iters": args.gpt_iters,
                                         "pkeep": args.pkeep, "val_loss": round(gpt_val, 5)})
        train_s, train_cpu = round(time.perf_counter() - t_train, 1), round(_cpu() - cpu_train, 1)
        load.append(round(os.getloadavg()[0], 2))
    finally:
        logf.close()

    out.mkdir(parents=True, exist_ok=True)
    for name in ("t2mgpt_vqvae", "t2mgpt"):
        if (out / name).exists():
            shutil.rmtree(out / name)
        shutil.copytree(staging / name, out / name)
    if (out / "glove").exists():
        shutil.rmtree(out / "glove")
    shutil.copytree(data / "glove", out / "glove")
    shutil.copy2(work / "train_log.jsonl", out / "train_log.jsonl")
    summary = {"data": str(data), "clips": args.clips if not args.data else None, "seed": args.seed,
               "threads": threads, "iterations": {"vqvae": args.vq_iters, "gpt": args.gpt_iters},
               "batch_size": args.batch_size, "lr": {"vqvae": args.vq_lr, "gpt": args.gpt_lr}, "pkeep": args.pkeep,
               "training_seconds": train_s, "training_cpu_seconds": train_cpu, "stage_seconds": seconds,
               "load_average": load, "val": {"vqvae_l1": round(vq_val, 5), "gpt_loss": round(gpt_val, 5)},
               "parameters": {"vqvae": sum(p.numel() for p in vq.parameters()),
                              "gpt": sum(p.numel() for p in gpt.parameters()),
                              "text_encoder": sum(p.numel() for p in enc.parameters())}}
    print(f"trained in {train_s:.0f} s ({train_cpu / 60:.1f} CPU-min, {threads} thread(s)); models in {out}",
          flush=True)
    if not args.no_evaluate:
        summary["metrics"] = evaluate(data, out, work, args)
    summary["size_bytes"] = sum(p.stat().st_size for p in out.rglob("*") if p.is_file() and p.name != "README.md")
    (out / "training.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    (out / "README.md").write_text(readme_text(summary), encoding="utf-8")
    return 0


def readme_text(summary: dict) -> str:
    """The demo folder's README.md, from its training.json."""
    m = summary.get("metrics") or {}
    params = summary.get("parameters", {})
    lines = [
        "# T2M-GPT demo models (MotionEval-Synth)",
        "",
        "Small T2M-GPT models trained from scratch on the project's synthetic corpus, so that a fresh clone",
        "generates with the second model family with no download. The registry offers them as `demo/t2mgpt`",
        "(the transformer, with its text encoder) and `demo/t2mgpt_vqvae` (the tokenizer); folders in the",
        "project's layout (`opt.txt`, `model/finest.tar`, `meta/`); `glove/` holds the corpus's word vectors.",
        "",
        "**No CLIP here.** The release conditions its transformer on CLIP ViT-B/32 text features; CLIP's weights",
        "cannot be fetched on this machine, so these models use a small text encoder trained on the corpus in",
        "CLIP's place (the caption's word vectors → bidirectional GRU → a 128-dim feature, trained together with",
        "the transformer; `worker/t2mgpt/text.py`, `CorpusTextEncoder`). It knows only the corpus's vocabulary.",
        "The official checkpoints, put under `MOTIONEVAL_CHECKPOINTS`, use CLIP from a local file.",
        "",
        "## How they were made",
        "",
        "```",
        "python -m worker.train.t2mgpt --out worker/t2mgpt/demo_checkpoints",
        "```",
        "",
        (f"The TM2T demo's corpus (1000 MotionEval-Synth clips, seed {summary.get('seed', 0)}, 80/10/10 split); "
        f"VQ-VAE {params.get('vqvae', 0):,} parameters ({summary['iterations']['vqvae']} iterations of batch "
        f"{summary['batch_size']}, lr {summary['lr']['vqvae']:g}), transformer {params.get('gpt', 0):,} and text "
        f"encoder {params.get('text_encoder', 0):,} ({summary['iterations']['gpt']} iterations, lr "
        f"{summary['lr']['gpt']:g}, pkeep {summary['pkeep']:g}). Training {summary['training_seconds']:.0f} s wall, "
        f"**{summary['training_cpu_seconds'] / 60:.1f} CPU-min** on {summary.get('threads', 1)} thread(s) of the "
        f"2-core box (load average {summary.get('load_average')}: the machine was shared); stage seconds "
        f"{json.dumps(summary.get('stage_seconds', {}))}. Validation: VQ-VAE L1 {summary['val']['vqvae_l1']:.3f} "
        f"(normalised features), transformer cross-entropy {summary['val']['gpt_loss']:.3f}. Size "
        f"{summary.get('size_bytes', 0) / 2 ** 20:.1f} MB."),
        "",
    ]
    if m:
        lines += [
            "## Metrics on the synthetic test split",
            "",
            "Scored with TM2T's `demo/evaluator`, T2M-GPT beside TM2T's `demo/t2m` in the same run (the release's",
            "sampling: the whole distribution, a motion ends when the end token is drawn), by",
            "",
            "```",
            "python -m worker.train.evaluate --data <corpus> --split test --evaluator demo/evaluator \\",
            (f"    --t2m demo/t2mgpt demo/t2m --random-tokens demo/tokenizer --replications "
             f"{m['settings']['replications']} --mm-texts {m['settings']['mm_texts']}"),
            "```",
            "",
            "```",
            m.get("table", ""),
            "```",
            "",
            "Numbers are on synthetic data with the project's own evaluator, not comparable with the paper's",
            "HumanML3D table (T2M-GPT reports top-3 0.775, FID 0.116 there).",
            "",
        ]
    return "\n".join(lines)


def evaluate(data: Path, out: Path, work: Path, args) -> dict:
    """The test-split metrics, T2M-GPT beside TM2T's demo text→motion model, with the TM2T demo evaluator."""
    metrics_path = work / "metrics.json"
    cmd = [sys.executable, "-m", "worker.train.evaluate", "--data", str(data), "--split", "test",
           "--evaluator", "demo/evaluator",
           "--t2m", "demo/t2mgpt" if out.resolve() == DEFAULT_OUT.resolve() else str(out / "t2mgpt"), "demo/t2m",
           "--random-tokens", "demo/tokenizer", "--replications", str(args.replications),
           "--mm-texts", str(args.mm_texts), "--seed", str(args.seed), "--json", str(metrics_path)]
    if args.no_progress:
        cmd.append("--no-progress")
    t, cpu = time.perf_counter(), _cpu()
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True)
    (work / "evaluate.log").write_text(proc.stdout + proc.stderr, encoding="utf-8")
    if proc.returncode != 0:
        raise TrainError(f"{work / 'evaluate.log'}: the evaluation failed:\n" + "\n".join(
            (proc.stdout + proc.stderr).strip().splitlines()[-8:]))
    print(proc.stdout, flush=True)
    result = json.loads(metrics_path.read_text(encoding="utf-8"))
    result["seconds"] = round(time.perf_counter() - t, 1)
    result["cpu_seconds"] = round(_cpu() - cpu, 1)
    result["table"] = "\n".join(line for line in proc.stdout.splitlines() if not line.startswith("results written"))
    return result


if __name__ == "__main__":
    raise SystemExit(main())
