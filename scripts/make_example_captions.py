#!/usr/bin/env python
"""Writes examples/demo_captions.csv: six caption "systems" for the first synth clips, the example study's
candidates. They are simple, clearly-defined baselines built from the synth grammar's own captions, so the
example study has a known best (ground truth) and known failure modes to rank:

  ground_truth       the clip's first caption
  paraphrase         its second caption (another reference from the grammar)
  first_part_only    the third caption cut at its first "then"/"after that" (misses later actions)
  left_right_swapped the third caption with left/right (or forward/backward) swapped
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

from worker.motion.synth import make_clip  # noqa: E402

SWAPS = [("left", "right"), ("forward", "backward"), ("forwards", "backwards"), ("ahead", "back")]


def swap_directions(text: str) -> str:
    table = {}
    for a, b in SWAPS:
        table[a], table[b] = b, a
    pattern = re.compile(r"\b(" + "|".join(map(re.escape, table)) + r")\b")
    return pattern.sub(lambda m: table[m.group(1)], text)


def first_part(text: str) -> str:
    head = re.split(r",? (?:and then|then|after that|before|afterwards)\b", text, maxsplit=1)[0]
    return head.strip(" ,.")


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
            third = clip.captions[2]
            swapped = swap_directions(third)
            rows = {
                "ground_truth": clip.captions[0],
                "paraphrase": clip.captions[1],
                "first_part_only": first_part(third),
                "left_right_swapped": swapped if swapped != third else swap_directions(clip.captions[1]) + " slowly",
                "other_clip": clips[(i + 1) % len(clips)].captions[0],
                "generic": "a person stands and moves their arms",
            }
            for system, caption in rows.items():
                w.writerow([item, system, caption])
    print(f"wrote {args.out} ({len(clips)} items x {len(rows)} systems)")


if __name__ == "__main__":
    main()
