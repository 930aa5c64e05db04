"""N concurrent simulated raters through the real rater flow against gunicorn + PostgreSQL + Redis on this
machine (loopback only), then what they were told against what the database holds.

    .venv/bin/python bench/load.py                      # 200 raters, 4 tasks each, 3 ratings per item
    .venv/bin/python bench/load.py --raters 50 --workers 2 --threads 8
    .venv/bin/python bench/load.py --baseline-rev a06b19e   # the same load on an older commit's code first

Each rater opens the Prolific-style link, consents, and for each task loads the page, holds it for the
study's minimum time (1 s, real waiting) and posts a ranking, then opens the completion page. Bounded: at
most --max-seconds, and each rater makes at most 4 + 3 x tasks requests (plus retries). The baseline in
the same run is a single rater on the same stack: the ratio says what the concurrency costs. See
docs/load.md for the figures.
"""
from __future__ import annotations

import argparse
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.fixtures.stack import Stack, ledger, run_raters


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q / 100 * len(s)) - 1))] if s else float("nan")


def play(stack: Stack, slug: str, raters: int, per: int, k: int, hold: float, max_seconds: float, min_seconds: int,
         ramp: float = 0.0, jitter: float = 0.0) -> dict:
    stack.seed(slug, items=max(per, math.ceil(raters * per / k)), k=k, per=per, min_seconds=min_seconds)
    load_before = os.getloadavg()[0]
    cpu0 = stack.cpu_seconds()
    own0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    sims = run_raters(stack.port, slug, raters, hold=hold, max_seconds=max_seconds, ramp=ramp, jitter=jitter)
    wall = time.perf_counter() - t0
    cpu1 = stack.cpu_seconds()
    own1 = resource.getrusage(resource.RUSAGE_SELF)
    lat = [ms for r in sims for ms in r.submit_ms]
    book = ledger(stack, slug, sims, k)
    outcomes: dict[str, int] = {}
    for r in sims:
        for kind, n in r.outcomes.items():
            outcomes[kind] = outcomes.get(kind, 0) + n
    cycles = max(1, len(lat))
    cpu = {k: 1000 * (cpu1[k] - cpu0[k]) / cycles for k in cpu0}  # ms of server CPU per task cycle
    # The load generator (this process: the raters' threads) on the same cores, reported apart.
    cpu["load generator"] = 1000 * (own1.ru_utime + own1.ru_stime - own0.ru_utime - own0.ru_stime) / cycles
    requests = sum(r.requests for r in sims)
    return {"cpu_ms": cpu, "requests_per_task": requests / cycles, "raters": raters, "wall_s": wall, "submissions": len(lat), "per_s": len(lat) / wall,
            "p50": pct(lat, 50), "p95": pct(lat, 95), "p99": pct(lat, 99), "mean": statistics.fmean(lat) if lat else 0,
            "outcomes": outcomes, "load_before": load_before, "load_after": os.getloadavg()[0], **book}


def server_ms(r: dict) -> float:
    """Server CPU per task cycle: gunicorn + PostgreSQL + Redis (the sessions), not the load generator."""
    return sum(v for k, v in r["cpu_ms"].items() if k != "load generator")


def show(name: str, r: dict):
    print(f"{name}: {r['raters']} raters, {r['submissions']} submissions in {r['wall_s']:.1f} s = {r['per_s']:.1f}/s; "
          f"submit p50 {r['p50']:.0f} ms, p95 {r['p95']:.0f} ms, p99 {r['p99']:.0f} ms; "
          f"load average {r['load_before']:.1f} -> {r['load_after']:.1f}")
    print(f"    sent {r['sent']} = stored {r['stored']}: lost {r['lost']}, stored unacknowledged {r['unacknowledged']}, "
          f"over-filled items {r['over_filled_items']}, duplicate rows {r['duplicate_rows']}, same rater twice "
          f"{r['same_rater_twice']}; completed {r['completed']}/{r['raters']}; retries {r['retries']}; outcomes {r['outcomes']}")
    cpu = r["cpu_ms"]
    per_task = server_ms(r)
    print(f"    server CPU per task cycle ({r['requests_per_task']:.2f} requests per submission, the rater's whole "
          f"session included): gunicorn {cpu['gunicorn']:.1f} ms + PostgreSQL {cpu['postgres']:.1f} ms + Redis "
          f"{cpu.get('redis', 0):.1f} ms = {per_task:.1f} ms; "
          f"{os.cpu_count()} dedicated cores would sustain about {1000 * (os.cpu_count() or 1) / max(per_task, 1e-3):.0f} "
          f"submissions/s; the load generator itself used {cpu['load generator']:.1f} ms per task on the same cores")


def run_rev(args, hold: float) -> dict:
    """The same load against `args.baseline_rev`'s code: a detached git worktree (with this tree's built
    frontend), its own stack and database; this bench's raters and counting."""
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory(prefix="motioneval-load-rev-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), args.baseline_rev], cwd=root, check=True,
                       capture_output=True)
        try:
            built = root / "backend" / "static" / "frontend"
            if built.exists() and not (tree / "backend" / "static" / "frontend").exists():
                (tree / "backend" / "static" / "frontend").symlink_to(built)
            stack = Stack(Path(tmp) / "stack", workers=args.workers, threads=args.threads, root=tree).start()
            try:
                play(stack, "load-warm", 1, args.tasks, args.k, 1.05, args.max_seconds, 1)  # the workers' first requests
                return play(stack, "load", args.raters, args.tasks, args.k, hold, args.max_seconds, args.min_seconds,
                            args.ramp, args.jitter)
            finally:
                stack.stop()
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=root, check=False, capture_output=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--raters", type=int, default=200)
    ap.add_argument("--tasks", type=int, default=4, help="tasks per rater (items_per_assignment)")
    ap.add_argument("--k", type=int, default=3, help="ratings per item")
    ap.add_argument("--min-seconds", type=int, default=1, help="the study's minimum seconds per task")
    ap.add_argument("--hold", type=float, default=None, help="seconds each task page is held (default: the minimum + 0.05)")
    ap.add_argument("--ramp", type=float, default=0.0, help="raters arrive evenly over this many seconds (0: all at once)")
    ap.add_argument("--jitter", type=float, default=0.0, help="each task is held up to this many seconds longer")
    ap.add_argument("--workers", type=int, default=2, help="gunicorn worker processes (scripts/run.sh: 2)")
    ap.add_argument("--threads", type=int, default=4, help="threads per gunicorn worker (scripts/run.sh: 4)")
    ap.add_argument("--max-seconds", type=float, default=300)
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--baseline-rev", help="also run the same load on this commit's code (a git worktree), before this tree's")
    args = ap.parse_args()
    hold = args.hold if args.hold is not None else args.min_seconds + 0.05
    before = None
    if args.baseline_rev:
        before = run_rev(args, hold)
    with tempfile.TemporaryDirectory(prefix="motioneval-load-") as tmp:
        stack = Stack(Path(tmp), workers=args.workers, threads=args.threads).start()
        try:
            print(f"gunicorn {args.workers}x{args.threads} (production profile) + PostgreSQL + Redis on 127.0.0.1:{stack.port}, "
                  f"{os.cpu_count()} CPUs; study minimum {args.min_seconds} s, pages held {hold:.2f} s (+ up to {args.jitter:g} s), "
                  f"arrivals over {args.ramp:g} s")
            base = None
            if not args.no_baseline:
                # One rater alone (1 s minimum, whatever the run's): the per-request cost without contention.
                base = play(stack, "load-baseline", 1, args.tasks, args.k, 1.05, args.max_seconds, 1)
                show("baseline", base)
            run = play(stack, "load", args.raters, args.tasks, args.k, hold, args.max_seconds, args.min_seconds, args.ramp,
                       args.jitter)
            show("load", run)
            if before:
                show(f"load on {args.baseline_rev} (run first)", before)
                cpu_b, cpu_a = server_ms(before), server_ms(run)
                print(f"this tree vs {args.baseline_rev}: server CPU per task {cpu_a:.1f} vs {cpu_b:.1f} ms ({cpu_b / cpu_a:.2f}x), "
                      f"{run['per_s']:.1f} vs {before['per_s']:.1f} submissions/s, requests per task "
                      f"{run['requests_per_task']:.2f} vs {before['requests_per_task']:.2f}")
            if base:
                print(f"ratio p95(load) / p50(single rater): {run['p95'] / base['p50']:.1f}x")
            ok = run["lost"] == 0 and run["unacknowledged"] == 0 and run["over_filled_items"] == 0 and \
                run["duplicate_rows"] == 0 and run["same_rater_twice"] == 0 and run["completed"] == run["raters"]
            print("sent = stored, nothing lost or double-counted" if ok else "MISMATCH: see the counts above")
            return 0 if ok else 1
        finally:
            stack.stop()


if __name__ == "__main__":
    sys.exit(main())
