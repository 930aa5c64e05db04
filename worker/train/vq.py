"""``python -m worker.train.vq``: train the motion tokenizer (VQ-VAE) on a HumanML3D-layout folder.

Official protocol (TM2T ``train_vq_tokenizer_v3``): random 64-frame windows of the training clips, features
normalised with the data set's Mean and the *checkpoint* std (Std with the 4 root and 4 contact entries
divided by 5, so those dims weigh 5x in the loss), L1 reconstruction of all dims plus the quantizer's
embedding + commitment loss (beta 1.0), Adam. ``--gan`` adds the hinge GAN term (weight 0.5) from epoch
``--gan-start`` (10), with the official discriminator. The official trainer counts every window position
of every clip as one sample per epoch; here an epoch draws ``--windows`` random windows per clip (default
8), which is what makes epochs comparable across corpora of different clip lengths.

Validation: L1 on fixed windows of the val split (the finest checkpoint is the lowest), and the mean joint
position error in cm of whole val clips passed through the tokenizer (``reconstruction_error``).
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from worker.motion.dataset import checkpoint_std, normalise
from worker.motion.features import features_to_joints
from worker.motion.skeleton import get_skeleton
from worker.tm2t import checkpoints, decoding
from worker.tm2t.vq import VQConfig, VQTokenizer

from .data import data_stats, dataset_name, open_split
from .loop import Run, TrainError, add_common_args, add_threads_arg, batches, cli, pick_threads, seed_everything

WINDOW = 64
GAN_WEIGHT = 0.5


class Discriminator(nn.Module):
    """The official VQDiscriminator(dim_pose, 512, 2): two strided convolutions with batch norm, a score
    per time step."""

    def __init__(self, dim_pose: int, hidden: int = 512):
        super().__init__()
        self.main = nn.Sequential(
            nn.Conv1d(dim_pose, hidden, 4, 2, 1), nn.BatchNorm1d(hidden), nn.LeakyReLU(0.2, inplace=True),
            nn.Conv1d(hidden, hidden // 2, 4, 2, 1), nn.BatchNorm1d(hidden // 2), nn.LeakyReLU(0.2, inplace=True))
        self.out_net = nn.Conv1d(hidden // 2, 1, 3, 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out_net(self.main(x.transpose(1, 2)))


def clip_windows(clips: list[np.ndarray], per_clip: int, rng: np.random.Generator, window: int = WINDOW) -> np.ndarray:
    """``per_clip`` random ``window``-frame crops of each (normalised) clip → (N, window, D) float32."""
    out = []
    for c in clips:
        for s in rng.integers(0, len(c) - window + 1, size=per_clip):
            out.append(c[s:s + window])
    return np.stack(out).astype(np.float32)


def reconstruction_error(vq: VQTokenizer, clips: list[np.ndarray], mean, std, skeleton=None) -> dict[str, float]:
    """Mean joint position error (cm) of raw feature clips after tokenise → decode, both sides recovered to
    joints with ``features_to_joints`` over the first multiple of 4 frames: ``mpjpe_cm`` in world space
    (root drift included, as recovered from the integrated root velocities) and ``mpjpe_local_cm`` with each
    frame's root joint subtracted (the pose alone)."""
    skeleton = skeleton or get_skeleton(vq.cfg.dim_pose)
    unit = vq.cfg.unit_length
    was_training = vq.training
    vq.eval()
    tokens = decoding.features_to_tokens(vq, clips, mean, std)
    recon = decoding.tokens_to_features(vq, tokens, mean, std)
    vq.train(was_training)
    world, local = [], []
    for raw, rec in zip(clips, recon):
        n = (len(raw) // unit) * unit
        a, b = features_to_joints(raw[:n], skeleton), features_to_joints(rec[:n], skeleton)
        world.append(np.linalg.norm(a - b, axis=-1).mean())
        local.append(np.linalg.norm((a - a[:, :1]) - (b - b[:, :1]), axis=-1).mean())
    return {"mpjpe_cm": float(np.mean(world) * 100), "mpjpe_local_cm": float(np.mean(local) * 100)}


def reset_dead_codes(quantizer, usage: torch.Tensor, z: torch.Tensor, rng: np.random.Generator) -> int:
    """Move codes no window chose since the last reset onto random encoder outputs of the current batch
    (not in the official trainer: it keeps small codebooks from collapsing onto a few codes in a short
    run). Returns how many were moved."""
    dead = (usage == 0).nonzero()[:, 0]
    if len(dead) == 0:
        return 0
    flat = z.detach().reshape(-1, z.shape[-1])
    pick = torch.from_numpy(rng.integers(0, len(flat), size=len(dead))).to(flat.device)
    with torch.no_grad():
        quantizer.embedding.weight[dead] = flat[pick]
    return len(dead)


def _clips(ds, mean, std) -> tuple[list[np.ndarray], list[np.ndarray]]:
    raw = [s.motion for s in ds if s.name == s.clip_id and s.length >= WINDOW]
    if not raw:
        raise TrainError(f"{ds.split_path}: no clip has {WINDOW} frames or more (the training window)")
    return raw, [normalise(m, mean, std).astype(np.float32) for m in raw]


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m worker.train.vq", description=__doc__.split("\n\n")[0])
    add_common_args(ap, epochs=30, batch_size=128)
    add_threads_arg(ap)
    ap.add_argument("--windows", type=int, default=8, help="random 64-frame windows per clip per epoch (default 8)")
    ap.add_argument("--reset-dead", type=int, default=0, metavar="N",
                    help="every N iterations, move unused codes onto encoder outputs (0 = never, the official "
                         "behaviour; the demo uses 20)")
    ap.add_argument("--gan", action="store_true", help="add the hinge GAN term from --gan-start on")
    ap.add_argument("--gan-start", type=int, default=10, help="first epoch (0-based) with the GAN term (default 10)")
    return ap


@cli
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    pick_threads(args.threads)
    seed_everything(args.seed)  # before the models are built: their initial weights come from it
    mean, data_std = data_stats(args.data)
    std = checkpoint_std(data_std)
    dataset = dataset_name(mean.shape[0])
    cfg = getattr(VQConfig, args.preset)(dataset)
    _, train = _clips(open_split(args.data, "train", mean=mean, std=std), mean, std)
    raw_val, val = _clips(open_split(args.data, "val", mean=mean, std=std), mean, std)
    val_windows = clip_windows(val, 2, np.random.default_rng(1234))

    model = VQTokenizer(cfg)
    modules = {"vq_encoder": model.vq_encoder, "quantizer": model.quantizer, "vq_decoder": model.vq_decoder}
    if args.gan:
        modules["discriminator"] = Discriminator(cfg.dim_pose)
    options = {"preset": args.preset, "model": dataclasses.asdict(cfg), "windows": args.windows,
               "reset_dead": args.reset_dead, "gan": args.gan,
               "gan_start": args.gan_start if args.gan else None, "lr": args.lr, "batch_size": args.batch_size,
               "seed": args.seed}

    def save_finest(ep: int, it: int) -> None:
        checkpoints.save(args.out, model, dataset=dataset, mean=mean, std=std, ep=ep, total_it=it,
                         opt={"stage": "vq", "preset": args.preset, "feat_bias": 5.0})

    run = Run(args.out, stage="vq", config=options, modules=modules, epochs=args.epochs, seed=args.seed,
              device=args.device, lr=args.lr, resume=args.resume, progress=not args.no_progress,
              main=["vq_encoder", "quantizer", "vq_decoder"], save_finest=save_finest)
    dev = run.device
    usage = torch.zeros(cfg.n_codes, device=dev)
    for epoch in run.epochs():
        model.train()
        resets = 0
        windows = clip_windows(train, args.windows, run.rng)
        gan_on = args.gan and epoch >= args.gan_start
        for idx in run.progress(batches(len(windows), args.batch_size, run.rng)):
            x = torch.from_numpy(windows[idx]).to(dev)
            z = model.vq_encoder(x[..., : cfg.dim_pose - cfg.n_contacts])
            emb_loss, z_q, ids = model.quantizer(z)
            recon = model.vq_decoder(z_q)
            rec_loss = F.l1_loss(recon, x)
            loss = rec_loss + emb_loss
            if gan_on:
                g_adv = -modules["discriminator"](recon).mean()
                loss = loss + GAN_WEIGHT * g_adv
            run.record(rec=rec_loss, emb=emb_loss)
            run.step(loss)
            if gan_on:
                d = modules["discriminator"]
                d_loss = F.relu(1 - d(x)).mean() + F.relu(1 + d(recon.detach())).mean()
                run.step(d_loss, keys=["discriminator"], name="d_loss")
            if args.reset_dead:
                usage += torch.bincount(ids.flatten(), minlength=cfg.n_codes)
                if run.total_it % args.reset_dead == 0:
                    resets += reset_dead_codes(model.quantizer, usage, z, run.rng)
                    usage.zero_()
        model.eval()
        with torch.no_grad():
            v = torch.from_numpy(val_windows).to(dev)
            val_loss = float(sum(F.l1_loss(model(v[i:i + 256])[0], v[i:i + 256], reduction="sum")
                                 for i in range(0, len(v), 256)) / v.numel())
            used = len(torch.unique(model(v[:512])[2]))
        errors = reconstruction_error(model, raw_val, mean, std)
        run.end_epoch(val_loss=val_loss, **{f"val_{k}": v for k, v in errors.items()}, codes_used=used,
                      codes_reset=resets)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
