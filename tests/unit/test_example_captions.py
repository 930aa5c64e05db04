"""The shipped example captions must describe the clips the seed regenerates: if the synth generator
changes, scripts/make_example_captions.py has to be re-run (this test says so)."""
import csv
from pathlib import Path

from worker.motion.synth import make_clip

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "demo_captions.csv"


def test_example_ground_truth_matches_synth_clips():
    with open(EXAMPLE, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    truth = {r["item_id"]: r["caption"] for r in rows if r["system"] == "ground_truth"}
    assert len(truth) == 12
    for item_id, caption in truth.items():
        clip = make_clip(int(item_id.removeprefix("synth_")))
        assert caption == clip.captions[0], f"{item_id}: re-run scripts/make_example_captions.py"


def test_every_item_has_six_distinct_systems():
    with open(EXAMPLE, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    by_item: dict[str, set] = {}
    for r in rows:
        by_item.setdefault(r["item_id"], set()).add(r["system"])
    assert all(len(s) == 6 for s in by_item.values())
