#!/usr/bin/env python
"""Writes examples/demo_captions.csv: six caption "systems" for the first synth clips, the example study's
candidates. They are simple, clearly-defined baselines built from the synth grammar's own captions, so the
example study has a known best (ground truth) and known failure modes to rank:

  ground_truth       the clip's first caption
  paraphrase         its second caption (another reference from the grammar)
  first_part_only    a grammar caption of the clip's first action only (misses any later actions)
  wrong_detail       the third caption with one detail swapped: left/right, forward/backward, a body part
                     or a count (a near-miss that only careful raters catch)
  other_clip         the first caption of the next clip (a retrieval system that picked the wrong clip)
  generic            one constant caption for every clip (a mode-collapsed captioner)

Run:  .venv/bin/python scripts/make_example_captions.py [--items 12]
"""
import argparse
import csv
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from worker.motion.synth import make_clip  # noqa: E402
from worker.motion.synth.captions import describe  # noqa: E402

SWAPS = [
    [("left", "right"), ("forward", "backward"), ("forwards", "backwards")],
    [("hands", "feet"), ("hand", "foot"), ("arms", "legs"), ("arm", "leg")],
    [("two", "four"), ("three", "five"), ("six", "eight"), ("once", "twice")],
]


def swap_detail(text: str) -> str:
    """Swap the first kind of detail the caption has (directions first, then body parts, then counts)."""
    for group in SWAPS:
        table = {}
        for a, b in group:
            table[a], table[b] = b, a
        pattern = re.compile(r"\b(" + "|".join(map(re.escape, table)) + r")\b")
        swapped = pattern.sub(lambda m: table[m.group(1)], text)
        if swapped != text:
            return swapped
    return text + " while crouching"


def first_part(clip) -> str:
    rng = np.random.default_rng(10_000 + clip.seed)
    return describe(clip.primitives[:1], rng, 1)[0][0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--items", type=int, default=12)
    ap.add_argument("--out", type=Path, default=ROOT / "examples" / "demo_captions.csv")
    args = ap.parse_args()
    clips = [make_clip(seed) for seed in range(args.items)]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["item_id", "system", "caption"])
        for i, clip in enumerate(clips):
            item = f"synth_{i}"
            rows = {
                "ground_truth": clip.captions[0],
                "paraphrase": clip.captions[1],
                "first_part_only": first_part(clip),
                "wrong_detail": swap_detail(clip.captions[2]),
                "other_clip": clips[(i + 1) % len(clips)].captions[0],
                "generic": "a person stands and moves their arms",
            }
            for system, caption in rows.items():
                w.writerow([item, system, caption])
    print(f"wrote {args.out} ({len(clips)} items x {len(rows)} systems)")


if __name__ == "__main__":
    main()
