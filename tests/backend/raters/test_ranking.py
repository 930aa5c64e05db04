"""The ranking grammar, from the table of cases the widget's tests read too (one rule on both sides)."""
import json
from pathlib import Path

import pytest

from backend.raters.ranking import RankingError, example, parse_ranking

CASES = json.loads((Path(__file__).resolve().parents[3] / "frontend" / "tests" / "fixtures" / "ranking_cases.json")
                   .read_text(encoding="utf-8"))["cases"]


@pytest.mark.parametrize("case", CASES, ids=[repr(c["text"][:30]) for c in CASES])
def test_shared_table(case):
    if "order" in case:
        assert parse_ranking(case["text"], case["n"]) == case["order"]
    else:
        with pytest.raises(RankingError) as exc:
            parse_ranking(case["text"], case["n"])
        assert exc.value.problems == case["errors"]


def test_no_text_at_all_is_asked_for():
    with pytest.raises(RankingError, match="Please enter your ranking"):
        parse_ranking(None, 6)


def test_example_adapts_to_n():
    assert example(6) == "2,1,3,4,5,0"
    assert example(4) == "2,1,3,0"
    assert example(3) == "2,1,0"
    assert example(2) == "1,0"
    for n in range(2, 11):
        assert parse_ranking(example(n), n)
