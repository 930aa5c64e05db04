"""``python -m worker.motion.synth.report [--seeds N] [--figure PATH]``: the measurements in docs/synth.md.

Prints the foot skate of every primitive on its own (``N`` clips each, see :mod:`.metrics` for the
definitions) next to the same measurement on the real HumanML3D clip of the reference folder (when it is
there), and renders the picture of a few clips with their captions.
"""
from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from . import metrics
from .clip import make_clip, make_primitive_clip
from .primitives import PRIMITIVES

README_SEEDS = (13, 16, 23, 27)


def per_primitive(seeds: int = 20) -> dict[str, dict[str, float]]:
    out = {}
    for kind in PRIMITIVES:
        sums = Counter()
        for s in range(seeds):
            sums.update(metrics.foot_skate_sums(make_primitive_clip(kind, s).joints))
        out[kind] = metrics.summarise_skate(sums)
    return out


def main(argv=None) -> int:
    from ..conformance import CLIP, humanml3d_dir
    from .figure import render_clips

    ap = argparse.ArgumentParser(prog="python -m worker.motion.synth.report", description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="clips per primitive (default 20)")
    ap.add_argument("--figure", default="docs/img/synth_clips.png", help="where to render the picture ('' = none)")
    args = ap.parse_args(argv)
    print(f"| primitive ({args.seeds} clips each) | skate cm/s | skating ratio | official-contact skate cm/s |")
    print("|---|---|---|---|")
    for kind, s in per_primitive(args.seeds).items():
        print(f"| {kind} | {s['skate_cm_s']:.2f} | {100 * s['skate_ratio']:.1f} % | {s['skate_official_cm_s']:.2f} |")
    ref = humanml3d_dir() / f"new_joints__{CLIP}.npy"
    if ref.is_file():
        j = np.load(ref, allow_pickle=False)
        s = metrics.foot_skate(j, floor=float(j[..., 1].min()))
        print(f"| real HumanML3D clip {CLIP} (reference folder) | {s['skate_cm_s']:.2f} | {100 * s['skate_ratio']:.1f} % "
              f"| {s['skate_official_cm_s']:.2f} |")
    if args.figure:
        print(render_clips([make_clip(s, name=f"seed {s}") for s in README_SEEDS], args.figure))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
