"""``python -m worker.motion.synth --out DIR --clips N [--seed S] [--jobs J]``: write MotionEval-Synth."""
from __future__ import annotations

import argparse
import json
import os
import sys

from .corpus import DEFAULT_CLIPS, write_corpus


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m worker.motion.synth",
                                 description="Write the MotionEval-Synth corpus in the official HumanML3D layout.")
    ap.add_argument("--out", required=True, help="output folder (created; use a fresh one: files of an earlier, larger corpus there would stay, unlisted)")
    ap.add_argument("--clips", type=int, default=DEFAULT_CLIPS, help=f"number of clips (default {DEFAULT_CLIPS})")
    ap.add_argument("--seed", type=int, default=0, help="corpus seed (default 0)")
    ap.add_argument("--jobs", type=int, default=_cpus(), help="worker processes (default: the CPUs available)")
    ap.add_argument("--splits", type=float, nargs=3, default=(0.8, 0.1, 0.1), metavar=("TRAIN", "VAL", "TEST"))
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    if args.clips < 1:
        ap.error("--clips must be at least 1")
    if args.jobs < 1:
        ap.error("--jobs must be at least 1")
    stats = write_corpus(args.out, args.clips, seed=args.seed, progress=not args.no_progress,
                         splits=tuple(args.splits), jobs=args.jobs)
    phys, caps, tm = stats["physical"], stats["captions"], stats["timing"]
    print(f"wrote {stats['clips']} clips ({stats['hours']} h, {stats['frames']['mean'] / 20:.1f} s mean) to {args.out}")
    print(f"splits {json.dumps(stats['splits'])}")
    print(f"foot skate {phys['skate_cm_s']:.2f} cm/s, skating ratio {100 * phys['skate_ratio']:.2f} %, "
          f"bone-length std {phys['bone_length_std_max_m']:.1e} m, min joint height {phys['min_joint_height_m']:.4f} m")
    print(f"captions: {caps['distinct']}/{caps['total']} distinct, vocabulary {caps['vocabulary_corpus']} words, "
          f"{caps['templates_distinct']} templates")
    print(f"time: {tm['seconds']:.1f} s for {stats['clips']} clips with {tm['jobs']} job(s) "
          f"({tm['cpu_seconds']:.1f} CPU-s; load average {tm['load_average']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
