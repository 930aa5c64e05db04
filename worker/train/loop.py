"""The training machinery every stage shares: seeding, device, one Adam per module, gradient clipping, a
progress bar, one log line per epoch (terminal and ``<out>/train_log.jsonl``), resumable state and saving.

    run = Run(out, stage="m2t", config={"preset": "demo", **asdict(cfg)}, modules={"m2t_transformer": model},
              epochs=args.epochs, seed=args.seed, device=args.device, resume=args.resume,
              save_finest=lambda ep, it: checkpoints.save(out, model, ep=ep, total_it=it, ...))
    for epoch in run.epochs():                 # starts after the last finished epoch when resuming
        model.train()
        for batch in run.progress(batches):    # tqdm bar over this epoch's batches
            run.step(loss_of(batch))           # zero_grad, backward, clip, Adam step; the loss is averaged
        run.end_epoch(val_loss=validate())     # logs, saves finest.tar when val_loss is the best so far,
                                               # always saves model/latest.tar (the resume point)

State: ``<out>/model/latest.tar`` holds, per module key, its state_dict and ``opt_<key>`` (its Adam state, the
official key names), plus ``ep`` (epochs finished), ``total_it``, ``best_val``, the RNG states (torch, CUDA,
the run's NumPy generator ``run.rng``) and ``run`` (a JSON string: the stage and the configuration that must
not change across a resume). ``finest.tar`` is whatever ``save_finest`` writes (for the TM2T models
``worker.tm2t.checkpoints.save``: the official layout, module weights only). Everything is loaded back with
``torch.load(weights_only=True)``.

Rules: a fresh run refuses an ``out`` folder that already holds a run (nothing is overwritten by accident);
``resume=True`` refuses a folder without ``latest.tar`` and one whose stage or configuration differs
(``epochs``, ``device`` and progress options may change: training for longer is what resuming is for).
Errors are ``TrainError`` with the file named; ``cli`` turns them into one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import random
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np
import torch
from torch import nn

from worker.motion.io import MotionFormatError

LR = 2e-4  # the paper's learning rate (Adam) for every stage
GRAD_CLIP = 1.0  # max gradient norm (the official seq2seq trainer uses 0.5; its stage passes that)
LOG_NAME = "train_log.jsonl"
STATE_NAME = "latest.tar"


class TrainError(Exception):
    """Bad input to a training command; the message names the file and what is wrong."""


# --- device and seeds -----------------------------------------------------------------------------------------

def pick_device(name: str | None = "auto") -> torch.device:
    """'auto' (default): CUDA when present, else CPU; or any torch device string ('cpu', 'cuda:1')."""
    if name in (None, "", "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError) as exc:
        raise TrainError(f"--device {name!r}: not a torch device ({exc})") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise TrainError(f"--device {name}: CUDA is not available on this machine (use cpu or auto)")
    return device


def pick_threads(n: int | None = None) -> int:
    """Torch CPU threads: ``n`` when given, else every core on an idle machine and 1 on a busy one (load
    average above half the cores). On a shared box, threads that wait for each other's cores cost far more
    than they gain: measured on the 2-core box under load 10, a demo m2t batch took 15 s with 2 threads and
    2 s with 1."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if n is None:
        n = cpus if os.getloadavg()[0] < cpus / 2 else 1
    torch.set_num_threads(max(1, int(n)))
    return torch.get_num_threads()


def seed_everything(seed: int) -> np.random.Generator:
    """Seed torch (CPU and CUDA) and Python's random; return the NumPy generator the stage draws from."""
    random.seed(seed)
    torch.manual_seed(seed)
    if torch.cuda.is_available():
        torch.cuda.manual_seed_all(seed)
    return np.random.default_rng(seed)


def batches(n: int, batch_size: int, rng: np.random.Generator, *, shuffle: bool = True,
            drop_last: bool = False) -> list[np.ndarray]:
    """Index batches of range(n), shuffled with the run's generator (so a resumed run draws the same)."""
    order = rng.permutation(n) if shuffle else np.arange(n)
    out = [order[i:i + batch_size] for i in range(0, n, batch_size)]
    if drop_last and out and len(out[-1]) < batch_size:
        out.pop()
    return out


# --- loading with clear errors --------------------------------------------------------------------------------

def load_tar(path) -> dict:
    """``torch.load(weights_only=True)`` of a state file; a missing or damaged one is a TrainError naming it."""
    path = Path(path)
    if not path.is_file():
        raise TrainError(f"{path}: not found")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 -- truncated / corrupt file or refused objects
        raise TrainError(f"{path}: corrupted or not a training state ({load_failure(exc)})") from None
    if not isinstance(data, dict):
        raise TrainError(f"{path}: corrupted or not a training state (holds a {type(data).__name__}, not a dict)")
    return data


def load_failure(exc: Exception) -> str:
    """What went wrong in torch.load, in words a user can act on. Torch's own text suggests retrying with
    weights_only=False, which would run whatever the file asks for: that advice is never passed on."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))
    refused = re.search(r"GLOBAL ([\w.]+)", text)
    if refused:
        return f"it asks for {refused.group(1)}, which a checkpoint never needs; refused, nothing was run"
    if "central directory" in text or "PytorchStreamReader" in text:
        return "not a complete torch file: truncated or damaged"
    if "Weights only load failed" in text or "weights_only" in text:
        return "not a torch checkpoint (unreadable pickle data)"
    first = text.splitlines()[0] if text else ""
    return f"{type(exc).__name__}: {first}"[:200]


def _json_safe(config: dict) -> dict:
    return json.loads(json.dumps(config, sort_keys=True, default=str))


def _differences(old: dict, new: dict) -> list[str]:
    keys = sorted(set(old) | set(new))
    return [f"{k}: {old.get(k, '(absent)')!r} in the run, {new.get(k, '(absent)')!r} now" for k in keys
            if old.get(k) != new.get(k)]


def _say(line: str) -> None:
    print(line, flush=True)  # one line per epoch, visible at once when the output is a log file


# --- the run --------------------------------------------------------------------------------------------------

class Run:
    """One training run in ``out`` (see the module docstring).

    ``modules``: checkpoint key → module, each gets its own Adam (lr ``lr``). ``main``: the keys ``step``
    updates when called without ``keys`` (default: all; a GAN discriminator is stepped separately).
    ``config``: what must match on resume (include ``preset`` and the model configuration).
    ``save_finest(ep, total_it)``: writes the official folder; called when ``val_loss`` improves (or every
    epoch when a stage has no validation)."""

    def __init__(self, out, *, stage: str, config: dict, modules: dict[str, nn.Module], epochs: int,
                 save_finest: Callable[[int, int], object], seed: int = 0, device=None, lr: float = LR,
                 grad_clip: float | None = GRAD_CLIP, resume: bool = False, progress: bool = True,
                 main: Iterable[str] | None = None, log=None):
        if epochs < 1:
            raise TrainError(f"--epochs must be at least 1, got {epochs}")
        self.out = Path(out)
        self.stage = stage
        self.config = _json_safe({"stage": stage, **config})
        self.device = device if isinstance(device, torch.device) else pick_device(device)
        self.modules = {k: m.to(self.device) for k, m in modules.items()}
        self.main = list(main) if main is not None else list(self.modules)
        self.n_epochs = int(epochs)
        self.grad_clip = grad_clip
        self.save_finest = save_finest
        self.show_progress = progress
        self.log = log or _say
        self.state_path = self.out / "model" / STATE_NAME
        self.log_path = self.out / LOG_NAME
        self.rng = seed_everything(seed)
        self.optimisers = {k: torch.optim.Adam(m.parameters(), lr=lr) for k, m in self.modules.items()
                           if any(p.requires_grad for p in m.parameters())}
        self.start_epoch = 0
        self.epoch = 0
        self.total_it = 0
        self.best_val = math.inf
        self._sums: dict[str, float] = {}
        self._counts: dict[str, int] = {}
        self._t0 = time.perf_counter()
        if resume:
            self._resume()
        else:
            self._check_fresh()

    # -- set-up
    def _check_fresh(self) -> None:
        if self.state_path.exists() or self.log_path.exists():
            found = self.state_path if self.state_path.exists() else self.log_path
            raise TrainError(f"{self.out}: already holds a training run ({found.relative_to(self.out)}); "
                             f"pass --resume to continue it, or choose another --out")

    def _resume(self) -> None:
        if not self.state_path.is_file():
            raise TrainError(f"{self.state_path}: not found, nothing to resume (train without --resume first)")
        data = load_tar(self.state_path)
        try:
            old = json.loads(data["run"])
        except (KeyError, TypeError, ValueError):
            raise TrainError(f"{self.state_path}: corrupted or not a training state (no run description)") from None
        if old.get("stage") != self.stage:
            raise TrainError(f"{self.state_path}: is a '{old.get('stage')}' run, this command trains '{self.stage}'")
        diffs = _differences(old, self.config)
        if diffs:
            raise TrainError(f"{self.state_path}: --resume needs the options of the run it continues; "
                             + "; ".join(diffs[:6]) + (f" and {len(diffs) - 6} more" if len(diffs) > 6 else ""))
        from worker.tm2t.checkpoints import CheckpointError, load_strict

        for key, module in self.modules.items():
            try:
                load_strict(module, data.get(key), f"{self.state_path} ['{key}']")
                if key in self.optimisers:
                    self.optimisers[key].load_state_dict(data[f"opt_{key}"])
            except (CheckpointError, KeyError, ValueError) as exc:
                raise TrainError(f"{self.state_path}: cannot restore '{key}' ({exc})") from None
        self.start_epoch = self.epoch = int(data.get("ep", 0))
        self.total_it = int(data.get("total_it", 0))
        self.best_val = float(data.get("best_val", math.inf))
        rng = data.get("rng", {})
        with contextlib.suppress(KeyError, TypeError, ValueError, RuntimeError):
            torch.set_rng_state(rng["torch"])
            if torch.cuda.is_available() and "cuda" in rng:
                torch.cuda.set_rng_state_all(list(rng["cuda"]))
            self.rng.bit_generator.state = rng["numpy"]
        self.log(f"resuming {self.out} after epoch {self.start_epoch} (best validation score {self.best_val:.4f})")

    # -- the loop
    def epochs(self) -> Iterator[int]:
        """Epoch indices from the resume point to ``epochs - 1``."""
        if self.start_epoch >= self.n_epochs:
            self.log(f"{self.out}: already trained for {self.start_epoch} epochs (asked for {self.n_epochs}); "
                     f"nothing to do")
        for epoch in range(self.start_epoch, self.n_epochs):
            self.epoch = epoch
            self._sums, self._counts = {}, {}
            self._t0 = time.perf_counter()
            yield epoch

    def progress(self, iterable, total: int | None = None, desc: str | None = None):
        """A tqdm bar over one epoch's batches (shows the running mean loss)."""
        from tqdm import tqdm

        self._bar = tqdm(iterable, total=total, desc=desc or f"{self.stage} {self.epoch + 1}/{self.n_epochs}",
                         disable=not self.show_progress, leave=False, dynamic_ncols=True, unit="batch")
        return self._bar

    def record(self, **values: float) -> None:
        """Add values (e.g. loss terms) to this epoch's means, shown in the log line."""
        for k, v in values.items():
            v = float(v.detach()) if isinstance(v, torch.Tensor) else float(v)
            self._sums[k] = self._sums.get(k, 0.0) + v
            self._counts[k] = self._counts.get(k, 0) + 1

    def step(self, loss: torch.Tensor, keys: Iterable[str] | None = None, name: str = "loss") -> float:
        """Backward ``loss``, clip the gradient norm of the stepped modules, step their optimisers."""
        keys = list(keys) if keys is not None else self.main
        opts = [self.optimisers[k] for k in keys if k in self.optimisers]
        value = float(loss.detach())
        if not math.isfinite(value):
            raise TrainError(f"{self.stage}: the {name} became {value} at iteration {self.total_it} "
                             f"(try a lower --lr)")
        for o in opts:
            o.zero_grad(set_to_none=True)
        loss.backward()
        if self.grad_clip:
            params = [p for k in keys for p in self.modules[k].parameters() if p.grad is not None]
            nn.utils.clip_grad_norm_(params, self.grad_clip)
        for o in opts:
            o.step()
        if name == "loss":
            self.total_it += 1
        self.record(**{name: value})
        bar = getattr(self, "_bar", None)
        if bar is not None and name == "loss":
            bar.set_postfix(loss=f"{self._sums['loss'] / self._counts['loss']:.4f}", refresh=False)
        return value

    def means(self) -> dict[str, float]:
        return {k: self._sums[k] / self._counts[k] for k in self._sums}

    def end_epoch(self, val_loss: float | None = None, *, select: float | None = None, **extra) -> dict:
        """Log the epoch, save finest (when the selection value -- ``select``, else ``val_loss``; lower is
        better -- is the best so far, or with no validation) and latest. Returns the log record."""
        key = val_loss if select is None else select
        best = key is None or key < self.best_val
        if key is not None and best:
            self.best_val = float(key)
        ep = self.epoch + 1
        if best:
            self.save_finest(ep, self.total_it)
        record = {"epoch": ep, "epochs": self.n_epochs, **{k: round(v, 6) for k, v in self.means().items()}}
        if val_loss is not None:
            record["val_loss"] = round(float(val_loss), 6)
        record.update({k: (round(v, 6) if isinstance(v, float) else v) for k, v in extra.items()})
        record.update(best=bool(best), iterations=self.total_it, seconds=round(time.perf_counter() - self._t0, 2))
        self._save_state(ep)
        with open(self.log_path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(record) + "\n")
        shown = "  ".join(f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in record.items()
                          if k not in ("epoch", "epochs", "best", "iterations", "seconds"))
        self.log(f"{self.stage} epoch {ep}/{self.n_epochs}  {shown}  {record['seconds']:.1f} s"
                 + ("  (best, saved)" if best else ""))
        return record

    def _save_state(self, ep: int) -> None:
        data: dict = {k: m.state_dict() for k, m in self.modules.items()}
        data.update({f"opt_{k}": o.state_dict() for k, o in self.optimisers.items()})
        rng = {"torch": torch.get_rng_state(), "numpy": self.rng.bit_generator.state}
        if torch.cuda.is_available():
            rng["cuda"] = torch.cuda.get_rng_state_all()
        data.update(ep=ep, total_it=self.total_it, best_val=self.best_val, rng=rng,
                    run=json.dumps(self.config, sort_keys=True))
        self.state_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.state_path.with_suffix(".tmp")
        torch.save(data, tmp)
        os.replace(tmp, self.state_path)  # a crash mid-save keeps the previous state


# --- command lines ---------------------------------------------------------------------------------------------

def add_common_args(ap: argparse.ArgumentParser, *, data: bool = True, epochs: int = 10,
                    batch_size: int = 64) -> argparse.ArgumentParser:
    """The options every stage takes: --data --out --preset --epochs --seed --resume --device --lr
    --batch-size --no-progress."""
    if data:
        ap.add_argument("--data", required=True, help="data-set folder in the official HumanML3D layout")
    ap.add_argument("--out", required=True, help="checkpoint folder to write (official layout)")
    ap.add_argument("--preset", choices=("demo", "paper"), default="demo",
                    help="model sizes: 'paper' (the released models) or 'demo' (small, trains on a CPU)")
    ap.add_argument("--epochs", type=int, default=epochs,
                    help=f"epochs in all, counting resumed ones (default {epochs})")
    ap.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ap.add_argument("--resume", action="store_true", help="continue the run in --out from its latest state")
    ap.add_argument("--device", default="auto", help="'auto' (CUDA when present, else CPU), 'cpu', 'cuda', …")
    ap.add_argument("--lr", type=float, default=LR, help=f"Adam learning rate (default {LR})")
    ap.add_argument("--batch-size", type=int, default=batch_size, help=f"batch size (default {batch_size})")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    return ap


def add_threads_arg(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """--threads (see ``pick_threads``); the stage calls ``pick_threads(args.threads)`` before training."""
    ap.add_argument("--threads", type=int, help="torch CPU threads (default: all cores when the machine is idle, "
                                                "1 when it is busy)")
    return ap


def cli(main: Callable[[list[str] | None], int]) -> Callable[[list[str] | None], int]:
    """Wrap a stage's main: bad input (TrainError, data-set and checkpoint errors) becomes one line on stderr
    and exit status 2, with no traceback."""
    from worker.tm2t.checkpoints import CheckpointError

    def wrapped(argv: list[str] | None = None) -> int:
        try:
            return main(argv)
        except (TrainError, CheckpointError, MotionFormatError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    wrapped.__doc__ = main.__doc__
    wrapped.__wrapped__ = main
    return wrapped
