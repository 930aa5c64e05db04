"""``python -m worker.train.starter --out worker/tm2t/demo_checkpoints``: make the shipped starter models from
scratch — the MotionEval-Synth corpus, then tokenizer, motion→text, text→motion and the evaluator with the
``demo`` presets, then their metrics on the synthetic test split.

Steps (``--work`` keeps the corpus, the training folders and one log per stage):

    1. corpus      python -m worker.motion.synth (``--clips`` clips, seed ``--seed``)
    2. vq + evaluator          (independent, run side by side, one torch thread each)
    3. tokenize                (5 crops per clip)
    4. m2t + t2m               (side by side)
    5. evaluate                (``python -m worker.train.evaluate``; skipped with a message where missing)
    6. ship        copy opt.txt, model/finest.tar, meta/ and train_log.jsonl of each model, plus the corpus's
                   glove/, into ``--out`` (no optimiser states: they would triple the size), and write
                   ``metrics.json`` and ``README.md`` there.

Each stage runs as its own process; a progress bar per running stage counts its finished epochs (from its
train_log.jsonl) and every stage's own output is in ``<work>/<stage>.log``. The names in ``--out`` are the
registry's: ``tokenizer``, ``m2t``, ``t2m``, ``evaluator`` (offered as ``demo/<name>``).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from .loop import TrainError, cli

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "tm2t" / "demo_checkpoints"
NAMES = ("tokenizer", "m2t", "t2m", "evaluator")


@dataclass
class Job:
    name: str
    module: str
    args: list[str]
    epochs: int = 0  # 0: no epoch bar (e.g. tokenize)
    out: Path | None = None  # folder whose train_log.jsonl counts the epochs
    proc: subprocess.Popen | None = field(default=None, repr=False)


def _epochs_done(out: Path | None) -> int:
    if out is None or not (out / "train_log.jsonl").is_file():
        return 0
    return sum(1 for line in (out / "train_log.jsonl").read_text(encoding="utf-8").splitlines() if line.strip())


def run_jobs(jobs: list[Job], work: Path, progress: bool = True) -> dict[str, float]:
    """Run the jobs side by side (each its own process, output in ``<work>/<name>.log``) with one bar each;
    returns each job's wall seconds. A failing job stops the others and is a TrainError quoting its log."""
    from tqdm import tqdm

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    bars, started, seconds = {}, {}, {}
    for i, job in enumerate(jobs):
        log = open(work / f"{job.name}.log", "w", encoding="utf-8")  # noqa: SIM115 -- closed with the process
        job.proc = subprocess.Popen([sys.executable, "-m", job.module, *job.args, "--no-progress"],
                                    stdout=log, stderr=subprocess.STDOUT, env=env)
        log.close()
        started[job.name] = time.perf_counter()
        bars[job.name] = tqdm(total=job.epochs or None, desc=f"{job.name:<10}", unit="epoch", position=i,
                              disable=not progress, dynamic_ncols=True)
    pending = list(jobs)
    try:
        while pending:
            time.sleep(1.0)
            for job in list(pending):
                bar = bars[job.name]
                done = _epochs_done(job.out)
                if done > bar.n:
                    bar.update(done - bar.n)
                code = job.proc.poll()
                if code is None:
                    continue
                pending.remove(job)
                seconds[job.name] = round(time.perf_counter() - started[job.name], 1)
                bar.close()
                if code != 0:
                    tail = (work / f"{job.name}.log").read_text(encoding="utf-8").strip().splitlines()[-8:]
                    raise TrainError(f"{work / (job.name + '.log')}: the {job.name} stage failed (exit {code}):\n"
                                     + "\n".join(tail))
    finally:
        for job in pending:
            job.proc.terminate()
            job.proc.wait()
    return seconds


def _copy_model(src: Path, dst: Path) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "model").mkdir(parents=True)
    shutil.copy2(src / "opt.txt", dst / "opt.txt")
    shutil.copy2(src / "model" / "finest.tar", dst / "model" / "finest.tar")
    for extra in ("train_log.jsonl",):
        if (src / extra).is_file():
            shutil.copy2(src / extra, dst / extra)
    if (src / "meta").is_dir():
        shutil.copytree(src / "meta", dst / "meta")


def _timed(fn):
    t = time.perf_counter()
    value = fn()
    return round(time.perf_counter() - t, 1), value


def tokenizer_error(folder: Path, data: Path, split: str = "test") -> dict:
    """Mean joint position error (cm) of the split's whole clips through the tokenizer."""
    from worker.tm2t import checkpoints

    from .data import open_split
    from .vq import reconstruction_error

    ck = checkpoints.load(folder, kind="tokenizer")
    clips = [s.motion for s in open_split(data, split) if s.name == s.clip_id]
    return {"split": split, "clips": len(clips), **{k: round(v, 2) for k, v in
                                                     reconstruction_error(ck.model, clips, ck.mean, ck.std).items()}}


def _table_of(log: str) -> str:
    """The tables ``worker.train.evaluate`` printed (its log without the progress and file lines)."""
    keep = [line for line in log.splitlines() if line.strip() and not line.startswith("results written")]
    return "\n".join(keep)


def folder_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m worker.train.starter", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help=f"where the starter models go (default {DEFAULT_OUT})")
    ap.add_argument("--work", default="var/demo_training", help="corpus, training folders and logs "
                                                                "(default var/demo_training; must not exist yet)")
    ap.add_argument("--clips", type=int, default=1000, help="MotionEval-Synth clips (default 1000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vq-epochs", type=int, default=12)
    ap.add_argument("--m2t-epochs", type=int, default=20)
    ap.add_argument("--t2m-epochs", type=int, default=8)
    ap.add_argument("--evaluator-epochs", type=int, default=20)
    ap.add_argument("--evaluator-movement-epochs", type=int, default=4)
    ap.add_argument("--replications", type=int, default=20, help="text→motion replications (official 20)")
    ap.add_argument("--mm-texts", type=int, default=32, help="captions for MultiModality (default 32)")
    ap.add_argument("--figure", help="also render generated motions with their prompts into this PNG")
    ap.add_argument("--only-ship", action="store_true",
                    help="skip the training: ship and score the models an earlier run left in --work")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--no-progress", action="store_true")
    return ap


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def train_all(args, work: Path) -> dict:
    """Steps 1-4; returns (and keeps in ``<work>/training_run.json``) their seconds, CPU time and load."""
    data, ck = work / "synth", work / "checkpoints"
    t0, cpu0 = time.perf_counter(), _cpu()
    load = [round(os.getloadavg()[0], 2)]
    from worker.motion.synth import write_corpus

    timings = {"corpus": _timed(lambda: write_corpus(data, args.clips, seed=args.seed,
                                                     progress=not args.no_progress, jobs=2))[0]}
    common = ["--data", str(data), "--preset", "demo", "--seed", str(args.seed), "--device", args.device]
    one = ["--threads", "1"]
    tok = str(ck / "tokenizer")
    stages = [
        [Job("vq", "worker.train.vq", [*common, *one, "--out", tok, "--epochs", str(args.vq_epochs), "--lr", "1e-3",
                                       "--reset-dead", "20"], args.vq_epochs, ck / "tokenizer"),
         Job("evaluator", "worker.train.evaluator",
             [*common, *one, "--out", str(ck / "evaluator"), "--epochs", str(args.evaluator_epochs),
              "--movement-epochs", str(args.evaluator_movement_epochs)],
             args.evaluator_epochs + args.evaluator_movement_epochs, ck / "evaluator")],
        [Job("tokenize", "worker.train.tokenize", ["--data", str(data), "--tokenizer", tok, *one,
                                                   "--seed", str(args.seed), "--device", args.device])],
        [Job("m2t", "worker.train.m2t", [*common, *one, "--tokenizer", tok, "--out", str(ck / "m2t"),
                                         "--epochs", str(args.m2t_epochs), "--lr", "1e-3",
                                         "--dropout", "0.2"],
             args.m2t_epochs, ck / "m2t"),
         Job("t2m", "worker.train.t2m", [*common, *one, "--tokenizer", tok, "--out", str(ck / "t2m"),
                                         "--epochs", str(args.t2m_epochs), "--lr", "1e-3"],
             args.t2m_epochs, ck / "t2m")],
    ]
    for group in stages:
        timings.update(run_jobs(group, work, not args.no_progress))
        load.append(round(os.getloadavg()[0], 2))
    run = {"clips": args.clips, "seed": args.seed,
           "epochs": {"vq": args.vq_epochs, "m2t": args.m2t_epochs, "t2m": args.t2m_epochs,
                      "evaluator": [args.evaluator_movement_epochs, args.evaluator_epochs]},
           "seconds": round(time.perf_counter() - t0, 1), "cpu_seconds": round(_cpu() - cpu0, 1),
           "stage_seconds": timings, "load_average": load, "cpus": os.cpu_count()}
    (work / "training_run.json").write_text(json.dumps(run, indent=2) + "\n", encoding="utf-8")
    return run


def ship(args, work: Path, out: Path, run: dict) -> dict:
    """Steps 5-6: copy the models into ``out``, score them, write training.json and README.md."""
    data, ck = work / "synth", work / "checkpoints"
    cpu0 = _cpu()
    out.mkdir(parents=True, exist_ok=True)
    for name in NAMES:
        _copy_model(ck / name, out / name)
    if (out / "glove").exists():
        shutil.rmtree(out / "glove")
    shutil.copytree(data / "glove", out / "glove")
    timings = dict(run.get("stage_seconds", {}))
    timings["vq_test_error"], vq_error = _timed(lambda: tokenizer_error(out / "tokenizer", data))
    metrics: dict = {"tokenizer": vq_error}
    if importlib.util.find_spec("worker.train.evaluate") is not None:
        metrics_path = work / "metrics.json"
        timings.update(run_jobs([Job("evaluate", "worker.train.evaluate", [
            "--data", str(data), "--split", "test", "--evaluator", str(out / "evaluator"), "--t2m", str(out / "t2m"),
            "--random-tokens", str(out / "tokenizer"), "--m2t", str(out / "m2t"),
            "--replications", str(args.replications), "--mm-texts", str(args.mm_texts),
            "--json", str(metrics_path), "--seed", str(args.seed), "--threads", "1", "--device", args.device])],
            work, not args.no_progress))
        metrics.update(json.loads(metrics_path.read_text(encoding="utf-8")))
        metrics["table"] = _table_of((work / "evaluate.log").read_text(encoding="utf-8"))
    else:
        print("worker.train.evaluate is not available: text/motion metrics skipped", flush=True)
    summary = {**run, "stage_seconds": timings, "evaluation_cpu_seconds": round(_cpu() - cpu0, 1),
               "size_bytes": folder_size(out), "metrics": metrics}
    (out / "training.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    from .starter_report import readme_text, render_samples

    (out / "README.md").write_text(readme_text(summary), encoding="utf-8")
    if args.figure:
        render_samples(out, Path(args.figure))
    return summary


@cli
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    work, out = Path(args.work), Path(args.out)
    if args.only_ship:
        if not (work / "checkpoints").is_dir():
            raise TrainError(f"{work}: holds no trained models (run without --only-ship first)")
        path = work / "training_run.json"
        run = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {"clips": args.clips,
                                                                                    "seed": args.seed}
    else:
        if work.exists() and any(work.iterdir()):
            raise TrainError(f"{work}: already exists; the demo trains from scratch into a new --work folder "
                             f"(or pass --only-ship to ship and score what it holds)")
        work.mkdir(parents=True, exist_ok=True)
        run = train_all(args, work)
    summary = ship(args, work, out, run)
    print(f"starter models in {out}: {summary['size_bytes'] / 2 ** 20:.1f} MB; training "
          f"{summary.get('seconds', 0) / 60:.1f} min ({summary.get('cpu_seconds', 0) / 60:.1f} CPU-min; load average "
          f"{summary.get('load_average')})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
