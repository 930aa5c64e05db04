import json

import pytest

from backend.studies.playback_rules import MAX_EVENTS_BYTES, check_full_playback

KEYS = [str(k) for k in range(6)]


def _events(played):
    return {"touched": True, "input": "drag", "played": played, "log": []}


def full(fraction=1.0, completed=True):
    return {"fraction": fraction, "completed": completed}


def test_all_played_through_is_fine_as_dict_or_json():
    ev = _events({k: full() for k in KEYS})
    assert check_full_playback(ev, KEYS) == []
    assert check_full_playback(json.dumps(ev), KEYS) == []


def test_caption_ranking_uses_the_main_key():
    assert check_full_playback(_events({"main": full(0.95)}), ["main"]) == []
    problems = check_full_playback(_events({"main": full(0.5, False)}), ["main"])
    assert problems == ["Please watch the motion through to the end at least once before submitting."]


def test_names_every_clip_not_played_through():
    played = {k: full() for k in KEYS}
    played["2"] = full(0.4, False)       # stopped half way
    played["4"] = full(0.1, True)        # scrubbed to the end: reached the last frame but skipped the rest
    del played["5"]                      # never played
    (problem,) = check_full_playback(_events(played), KEYS)
    assert "motion 2, motion 4, motion 5" in problem


@pytest.mark.parametrize("garbage", [
    None, "", "not json", "[1,2,3]", "null", 42, {"played": "yes"}, {"played": [1, 2]},
    {"played": {"0": "completed"}}, {"played": {"0": {"completed": "true", "fraction": 1}}},
    {"played": {"0": {"completed": True, "fraction": "1"}}},
    {"played": {"0": {"completed": True, "fraction": True}}},
    {"played": {"0": {"completed": True, "fraction": float("nan")}}},
    {"played": {"0": {"completed": True, "fraction": 7}}},
    "[" * 100000,
])
def test_garbage_counts_as_not_played(garbage):
    assert len(check_full_playback(garbage, ["0"])) == 1


def test_oversized_events_are_not_parsed():
    ev = json.dumps({"played": {"0": full()}, "log": [[0, "play", "0", 0]] * 20000})
    assert len(ev) > MAX_EVENTS_BYTES
    assert len(check_full_playback(ev, ["0"])) == 1


def test_no_clips_means_nothing_to_check():
    assert check_full_playback(None, []) == []
