"""The generation service's overhead: Celery round trip (queue → model worker → web worker → stored) against the
bare model time of the same batch, measured in one run on this machine.

    .venv/bin/python bench/service.py                 # the installed demo models
    .venv/bin/python bench/service.py --models demo   # random weights, demo configuration (same model cost)
    .venv/bin/python bench/service.py --quick         # sizes 1 and 32 only

Starts a private redis-server, a SQLite database in a temporary folder, one web-queue worker and one (then two)
model worker processes, all with one torch thread each. For captions (motion → text, beam 2) and motions
(text → motion) and batches of 1, 32 and 300 items it prints:
- bare: the model alone in this process (tm2t.api, the same chunks of 32 the worker uses, warm);
- in worker: the time the model worker spent inside its batches (the results' model_seconds, summed), i.e.
  the same model work measured where it ran, under whatever else the machine was doing meanwhile;
- round trip: from the researcher's request (jobs.start_for_study) until every candidate is stored, with
  clips encoded, sent, decoded and written (preview renders off: they would compete for the cores); and the ratio round trip / bare;
- request ms: how long jobs.start_for_study took (checks, job rows, reading and encoding inputs, sending);
- service ms: round trip minus in worker, i.e. everything but the model work (request, messages, the result's
  trip, decoding and storing), and that as a share of the model work in the worker;
- the empty batch: queue → worker → result for a batch of nothing (the fixed cost of a message), in ms;
- throughput for 300 items with 1 and with 2 model worker processes (each single-threaded).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
TMP = Path(tempfile.mkdtemp(prefix="bench-service-"))
os.environ.update(MOTIONEVAL_VAR=str(TMP), MEDIA_ROOT=str(TMP / "media"), DJANGO_SETTINGS_MODULE="backend.settings",
                  OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MOTIONEVAL_PREVIEWS="0")
os.environ.pop("DATABASE_URL", None)


def checkpoints(args) -> tuple[Path | None, str, str, str]:
    """(root for the workers, m2t name, t2m name, what they are): the shipped demo models, else random-weight
    checkpoints of the demo configuration (or --models tiny / paper)."""
    from tests.fixtures import tiny_models
    from worker.tm2t import registry

    if args.models in ("demo", "paper"):
        root, m2t, t2m = tiny_models.build_sized(TMP / "checkpoints", args.models)
        return root, m2t, t2m, f"random-weight checkpoints of the {args.models} configuration"
    found = registry.discover()
    m2t = args.m2t or next((n for n, e in found.items() if n.startswith("demo/") and e.kind == "motion2text"), None)
    t2m = args.t2m or next((n for n, e in found.items() if n.startswith("demo/") and e.kind == "text2motion"), None)
    if m2t and t2m and args.models == "installed":
        return None, m2t, t2m, "the installed demo models"
    if args.models == "installed":
        raise SystemExit("no installed demo models (demo/…) found; use --models demo, paper or tiny")
    return tiny_models.build(TMP / "checkpoints"), tiny_models.M2T, tiny_models.T2M, "tiny test checkpoints"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--models", choices=("installed", "demo", "paper", "tiny"), default="installed",
                   help="installed demo models (default), or random weights of the demo / paper configuration, or tiny")
    p.add_argument("--m2t")
    p.add_argument("--t2m")
    args = p.parse_args()
    sizes = [1, 32] if args.quick else [1, 32, 300]

    import django

    django.setup()
    import torch
    from django.core.management import call_command

    torch.set_num_threads(1)
    call_command("migrate", verbosity=0)
    root, m2t, t2m, what = checkpoints(args)
    if root:
        os.environ["MOTIONEVAL_CHECKPOINTS"] = str(root)

    from django.db import connection

    from backend.celery import app as web_app
    from tests.fixtures.services import database_url, start_models_worker, start_redis, start_web_worker, stop

    rproc, url = start_redis(TMP)
    procs = [start_web_worker(url, database_url(connection), TMP / "media", TMP / "web.log")]
    try:
        procs.append(start_models_worker(url, root, TMP / "media", TMP / "models-a.log", name="a"))
        print(f"bench/service.py — {what}: {m2t}, {t2m}; one torch thread per process; "
              f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
        run(web_app, m2t, t2m, sizes, url, root, procs)
    finally:
        for proc in procs:
            stop(proc)
        stop(rproc, timeout=10)


def _study(kind: str, n: int, tag: str):
    from backend.studies.models import Item, Study
    from tests.fixtures.accounts import researcher
    from tests.fixtures.clips import clip_joints, make_clip
    from tests.fixtures.studies import make_study

    study = make_study(owner=researcher("bench"), slug=f"{tag}-{kind[:3]}-{n}-{time.monotonic_ns()}", title=tag, kind=kind)
    texts, clips = [], []
    for i in range(n):
        if kind == Study.Kind.CAPTION_RANKING:
            joints = clip_joints(i, frames=80)
            Item.objects.create(study=study, external_id=f"m{i}", motion=make_clip(joints=joints, source="bench"))
            clips.append(joints)
        else:
            text = ["a person walks forward", "a man turns left and jumps", "the person waves a hand",
                    "a person runs in a circle"][i % 4]
            Item.objects.create(study=study, external_id=f"d{i}", text=text)
            texts.append(text)
    return study, texts, clips


def _system(generator: str, checkpoint: str):
    from backend.studies.models import System

    decoding = {"method": "beam", "beam_size": 2} if generator == "motion2text" else {"top_k": 100}
    return System.objects.get_or_create(name=f"bench {generator} {checkpoint}", defaults={
        "kind": System.Kind.BUILTIN, "generator": generator, "checkpoint": checkpoint, "decoding": decoding})[0]


def round_trip(study, system) -> tuple[float, float, float]:
    """(seconds from the request until every candidate is stored, seconds the worker spent in its batches,
    seconds jobs.start_for_study took: checks, rows, sending)."""
    from backend.generation import jobs
    from backend.generation.models import GenerationJob

    t0 = time.perf_counter()
    job = jobs.start_for_study(study, system)
    request = time.perf_counter() - t0
    while True:
        state = GenerationJob.objects.filter(pk=job.pk).values_list("state", flat=True)[0]
        if state in ("done", "failed"):
            break
        time.sleep(0.005)  # the poll interval bounds what the round trip can resolve
    elapsed = time.perf_counter() - t0
    job.refresh_from_db()
    if job.state != "done" or job.stored != job.total:
        raise SystemExit(f"job failed: {job.error or job.item_errors[:3]}")
    return elapsed, job.model_seconds, request


def bare(kind: str, checkpoint: str, texts, clips, seed: int) -> float:
    from worker.model_batches import CHUNK
    from worker.tm2t import api

    t0 = time.perf_counter()
    n = len(texts) or len(clips)
    for s in range(0, n, CHUNK):
        if kind == "caption_ranking":
            api.describe(clips[s:s + CHUNK], checkpoint=checkpoint, method="beam", beam_size=2)
        else:
            api.generate(texts[s:s + CHUNK], 1, checkpoint=checkpoint, top_k=100, seed=seed + s // CHUNK)
    return time.perf_counter() - t0


def run(web_app, m2t, t2m, sizes, url, root, procs):
    from backend.studies.models import Study
    from tests.fixtures.services import start_models_worker

    cases = [(Study.Kind.CAPTION_RANKING, "motion2text", m2t, "captions"),
             (Study.Kind.MOTION_RANKING, "text2motion", t2m, "motions")]
    t0 = time.perf_counter()
    for _ in range(5):
        web_app.send_task("worker.describe", kwargs={"checkpoint": m2t, "clips": []}).get(timeout=120)
    empties = []
    for _ in range(20):
        t = time.perf_counter()
        web_app.send_task("worker.describe", kwargs={"checkpoint": m2t, "clips": []}).get(timeout=60)
        empties.append(time.perf_counter() - t)
    empties.sort()
    print(f"empty batch, queue → worker → result: median {1000 * empties[10]:.1f} ms "
          f"(best {1000 * empties[0]:.1f} ms, 20 runs; warm-up {time.perf_counter() - t0:.1f} s)")
    print(f"{'inputs':<10}{'n':>5}{'bare s':>10}{'in worker s':>13}{'round trip s':>14}{'ratio':>8}{'overhead':>10}{'request ms':>11}"
          f"{'service ms':>12}{'service':>10}")
    for kind, gen, ckpt, label in cases:
        system = _system(gen, ckpt)
        warm, texts, clips = _study(kind, 2, "warm")
        round_trip(warm, system)  # loads the checkpoint in the worker
        bare(kind, ckpt, texts, clips, 0)
        for n in sizes:
            # Best of 5 (1 for 300), bare and round trip interleaved: the same model work moves ±10-20 % between
            # processes on this VM, so single runs say more about the moment than about the service.
            runs = []
            for _ in range(5 if n < 300 else 1):
                study, texts, clips = _study(kind, n, "bench")
                runs.append((bare(kind, ckpt, texts, clips, int(study.seed)), *round_trip(study, system)))
            b = min(r[0] for r in runs)
            _, rt, inside, req = min(runs, key=lambda r: r[1])  # the fastest round trip and its own parts
            service = rt - inside  # request, messages, result, storing: everything but the model work
            print(f"{label:<10}{n:>5}{b:>10.3f}{inside:>13.3f}{rt:>14.3f}{rt / b:>8.2f}{100 * (rt / b - 1):>9.1f}%"
                  f"{1000 * req:>11.1f}{1000 * service:>12.1f}{100 * service / inside:>9.1f}%")
    if 300 in sizes:
        one = {}
        for kind, gen, ckpt, label in cases:
            study, *_ = _study(kind, 300, "one")
            one[label] = 300 / round_trip(study, _system(gen, ckpt))[0]
        procs.append(start_models_worker(url, root, Path(os.environ["MEDIA_ROOT"]), TMP / "models-b.log", name="b"))
        for kind, gen, ckpt, label in cases:
            warm, *_ = _study(kind, 64, "warm2")  # both workers load the checkpoint
            round_trip(warm, _system(gen, ckpt))
            study, *_ = _study(kind, 300, "two")
            two = 300 / round_trip(study, _system(gen, ckpt))[0]
            print(f"throughput, 300 {label}: 1 worker {one[label]:.1f}/s, 2 workers {two:.1f}/s "
                  f"(×{two / one[label]:.2f})")


if __name__ == "__main__":
    main()
