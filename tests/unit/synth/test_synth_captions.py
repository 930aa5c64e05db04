"""The caption grammar: agreement, numbers as words, variety, and the official text-line format."""
import re

import numpy as np
import pytest

from worker.motion.synth.captions import (
    NUMBERS,
    SUBJECTS,
    VERBS,
    caption,
    describe,
    render,
    times_word,
    zipf_index,
)
from worker.motion.synth.clip import sample_plan
from worker.motion.synth.corpus import text_line
from worker.motion.synth.segments import sample_style

THIRD = {v[0] for v in VERBS.values()}
BASE = set(VERBS)


def _records(rng, style):
    return [{"kind": k, **p} for k, p in sample_plan(rng, style)]


@pytest.fixture(scope="module")
def captions():
    rng = np.random.default_rng(0)
    style = sample_style(rng)
    out = []
    for _ in range(600):
        out.extend(describe(_records(rng, style), rng, 3)[0])
    return out


def test_render_forms():
    t = "<raise> {pos} left hand and <wave>"
    assert render(t, "3sg", "his") == "raises his left hand and waves"
    assert render(t, "base", "their") == "raise their left hand and wave"
    assert render(t, "ing", "her") == "raising her left hand and waving"
    assert times_word(1) == "once" and times_word(2) == "twice" and times_word(4) == "four times"


def test_subject_verb_agreement(captions):
    for cap in captions:
        for m in re.finditer(r"\bthey (\w+)", cap):
            assert m.group(1) not in THIRD or m.group(1) in BASE, cap  # "they walk", never "they walks"
        for m in re.finditer(r"\b(?:he|she) (\w+)", cap):
            assert m.group(1) not in BASE - THIRD or m.group(1) == "then", cap


def test_text_is_clean(captions):
    for cap in captions:
        assert cap == cap.lower() and "#" not in cap and "{" not in cap and "<" not in cap, cap
        assert not re.search(r"\d", cap), cap  # numbers are words
        assert "  " not in cap and not cap.startswith(" ") and not cap.endswith(" ")


def test_possessive_matches_subject():
    rng = np.random.default_rng(3)
    rec = [{"kind": "wave", "hand": "left", "high": False, "count": 3, "rate": 2.0}]
    for _ in range(200):
        cap, _ = caption(rec, rng)
        if cap.startswith(("a man ", "the man ", "a guy ")):
            assert " their " not in f" {cap} " and " her " not in f" {cap} "
        if cap.startswith(("a woman ", "the woman ")):
            assert " his " not in f" {cap} "


def test_paraphrase_variety(captions):
    assert len(set(captions)) / len(captions) > 0.95
    subjects = {s for s, _ in SUBJECTS}
    assert sum(any(c.startswith(s) or f" {s} " in c for c in captions) for s in subjects) >= len(subjects) - 1
    words = {w for c in captions for w in re.findall(r"[a-z]+", c)}
    assert {"then", "before", "after", "strolls", "walks", "left", "right", "twice"} <= words
    assert {"to their left", "turns left"} & {p for c in captions for p in ("to their left", "turns left") if p in c}


def test_zipf_index_follows_one_over_rank():
    rng = np.random.default_rng(3)
    n, draws = 5, 50_000
    counts = np.bincount([zipf_index(rng, n) for _ in range(draws)], minlength=n)
    expected = (1 / np.arange(1, n + 1)) / (1 / np.arange(1, n + 1)).sum()
    np.testing.assert_allclose(counts / draws, expected, atol=0.01)
    assert zipf_index(rng, 1) == 0


def test_the_first_subject_is_the_most_common(captions):
    starts = {s: sum(c.startswith(s + " ") for c in captions) for s, _ in SUBJECTS}
    assert max(starts, key=starts.get) == SUBJECTS[0][0] == "a person"
    assert starts["a person"] > 0.2 * len(captions)


def test_describe_gives_distinct_captions_and_keys():
    rng = np.random.default_rng(1)
    recs = [{"kind": "walk", "direction": "forward", "steps": 4, "pace": "normal", "step_length": 0.6,
             "cadence": 1.8, "speed_mps": 1.1, "first_foot": "left"},
            {"kind": "turn", "direction": "left", "angle": 90, "rate": 150.0}]
    texts, keys = describe(recs, rng, 3)
    assert len(set(texts)) == 3 and len(keys) == 3
    assert all(k.startswith("c2.") and "walk." in k and "turn90." in k for k in keys)
    for t in texts:
        said = [w for w in t.split() if w in NUMBERS]
        assert said in ([], ["four"])
        assert "right" not in t.split()


def test_text_line_is_the_official_format():
    from worker.motion.dataset import parse_text_line

    tokens = ["a/DET", "man/NOUN", "walk/VERB", "forward/ADV"]
    line = text_line("a man walks forward", tokens)
    assert line == "a man walks forward#a/DET man/NOUN walk/VERB forward/ADV#0.0#0.0"
    c = parse_text_line(line)
    assert c.caption == "a man walks forward" and c.tokens == tokens and c.whole_clip
