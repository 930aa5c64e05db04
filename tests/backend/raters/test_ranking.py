"""The comma-list parser: a permutation of exactly the displayed indices, or errors naming the problem."""
import pytest

from backend.raters.ranking import RankingError, example, parse_ranking


@pytest.mark.parametrize("text, n, expected", [
    ("2,1,3,4,5,0", 6, [2, 1, 3, 4, 5, 0]),
    (" 2 , 1,3 ,4, 5 ,0 ", 6, [2, 1, 3, 4, 5, 0]),
    ("0,1", 2, [0, 1]),
    ("03,2,1,0", 4, [3, 2, 1, 0]),
])
def test_valid(text, n, expected):
    assert parse_ranking(text, n) == expected


@pytest.mark.parametrize("text, n, message", [
    ("2,1,3,3,5,0", 6, "3 is listed twice"),
    ("2,1,3,3,3,0", 6, "3 is listed 3 times"),
    ("2,1,3,4,0", 6, "5 is missing"),
    ("2,1,3", 6, "0, 4 and 5 are missing"),
    ("2,1,3,4,7,0", 6, "7 is not one of 0–5"),
    ("2,1,3,4,-1,0", 6, "'-1' is not a number"),
    ("2,1,two,4,5,0", 6, "'two' is not a number"),
    ("2,1,3.5,4,5,0", 6, "'3.5' is not a number"),
    ("2 1 3 4 5 0", 6, "separate the numbers with commas"),
    ("2,1,,3,4,5,0", 6, "Entry 3 is empty"),
    ("2,1,3,4,5,0,", 6, "Entry 7 is empty"),
    ("", 6, "Please enter your ranking"),
    ("   ", 6, "Please enter your ranking"),
    (None, 6, "Please enter your ranking"),
    ("1," * 5000, 6, "characters long"),
    ("٣,2,1,0", 4, "is not a number"),  # non-ASCII digits are not indices
])
def test_invalid_names_the_problem(text, n, message):
    with pytest.raises(RankingError) as exc:
        parse_ranking(text, n)
    assert message in str(exc.value)


def test_all_problems_are_reported_together():
    with pytest.raises(RankingError) as exc:
        parse_ranking("3,3,9", 6)
    assert exc.value.problems == ["9 is not one of 0–5.", "3 is listed twice.", "0, 1, 2, 4 and 5 are missing."]


def test_example_adapts_to_n():
    assert example(6) == "2,1,3,4,5,0"
    assert example(4) == "2,1,3,0"
    assert example(3) == "2,1,0"
    assert example(2) == "1,0"
    for n in range(2, 11):
        assert parse_ranking(example(n), n)
