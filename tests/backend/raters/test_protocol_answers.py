"""backend/raters/answers.py: each protocol's answer grammar, criteria validation and the stored-answer reader.
Pure functions on unsaved studies and tasks (no database)."""
import pytest

from backend.raters.answers import (
    AnswerError,
    answer_for,
    criteria,
    describe,
    entered,
    field_name,
    in_words,
    parse_answer,
)
from backend.raters.models import Task
from backend.studies.models import Study
from backend.studies.protocols import clean_criteria, shown_per_task

TWO = [{"key": "matches-text", "question": "Which matches the text?"},
       {"key": "natural", "question": "Which looks natural?"}]


def study(protocol=Study.Protocol.RANKING, crits=(), shown=None):
    return Study(protocol=protocol, criteria=list(crits), shown_per_task=shown)


def test_ranking_reads_the_field_it_always_read():
    s = study()
    assert field_name(s, "overall") == "ranking"
    assert parse_answer(s, {"ranking": "2,0,1"}, 3) == {"overall": [2, 0, 1]}


def test_ranking_problems_come_from_the_ranking_grammar():
    with pytest.raises(AnswerError) as exc:
        parse_answer(study(), {"ranking": "0,0"}, 3)
    assert exc.value.problems == ["0 is listed twice.", "1 and 2 are missing."]


def test_per_criterion_ranking_names_the_question_of_each_problem():
    s = study(crits=TWO)
    assert parse_answer(s, {"ranking-matches-text": "1,0", "ranking-natural": "0,1"}, 2) == {
        "matches-text": [1, 0], "natural": [0, 1]}
    with pytest.raises(AnswerError) as exc:
        parse_answer(s, {"ranking-matches-text": "1,0"}, 2)
    assert exc.value.problems == [("“Which looks natural?”: Please enter your ranking: the numbers 0–1, most "
                                   "preferred first (e.g. 1,0).")]


@pytest.mark.parametrize("value, expected", [
    ("0", {"verdict": "pick", "pick": 0}), ("1", {"verdict": "pick", "pick": 1}),
    ("same", {"verdict": "same", "pick": None}), ("all_bad", {"verdict": "all_bad", "pick": None}),
])
def test_pairwise_answers(value, expected):
    assert parse_answer(study(Study.Protocol.PAIRWISE), {"choice-overall": value}, 2) == {"overall": expected}


@pytest.mark.parametrize("value, message", [
    ("", "Please choose A or B, “About the same” or “Both bad”."),
    ("2", "'2' is not one of the answers; choose A or B, “About the same” or “Both bad”."),
    ("all_good", "'all_good' is not one of the answers; choose A or B, “About the same” or “Both bad”."),
    ("١", "'١' is not one of the answers; choose A or B, “About the same” or “Both bad”."),  # not an ASCII digit
])
def test_pairwise_refusals(value, message):
    with pytest.raises(AnswerError) as exc:
        parse_answer(study(Study.Protocol.PAIRWISE), {"choice-overall": value}, 2)
    assert exc.value.problems == [message]


def test_best_of_n_offers_all_good_and_all_bad_but_not_same():
    s = study(Study.Protocol.BEST_OF_N)
    assert parse_answer(s, {"choice-overall": "3"}, 4) == {"overall": {"verdict": "pick", "pick": 3}}
    assert parse_answer(s, {"choice-overall": "all_good"}, 4)["overall"]["verdict"] == "all_good"
    with pytest.raises(AnswerError, match="choose A, B, C or D, “All good” or “All bad”"):
        parse_answer(s, {"choice-overall": "same"}, 4)
    with pytest.raises(AnswerError, match="'4' is not one of the answers"):
        parse_answer(s, {"choice-overall": "4"}, 4)


def test_per_criterion_choice_needs_every_question_answered():
    s = study(Study.Protocol.PAIRWISE, TWO)
    with pytest.raises(AnswerError) as exc:
        parse_answer(s, {"choice-natural": "same"}, 2)
    assert exc.value.problems == ["“Which matches the text?”: Please choose A or B, “About the same” or “Both bad”."]
    # What the rater chose is kept to show again.
    assert entered(s, {"choice-natural": "same"}) == {"choice-matches-text": "", "choice-natural": "same"}


def test_criteria_validation():
    assert clean_criteria([]) == []
    assert clean_criteria([{"key": "a", "question": "  Q  one "}, {"key": "b", "question": "Q2"}]) == [
        {"key": "a", "question": "Q one"}, {"key": "b", "question": "Q2"}]
    with pytest.raises(ValueError, match="leave the criteria empty, or name two or more"):
        clean_criteria([{"key": "a", "question": "Q"}])
    with pytest.raises(ValueError, match="'a' is used twice"):
        clean_criteria([{"key": "a", "question": "Q"}, {"key": "a", "question": "R"}])
    with pytest.raises(ValueError, match="must be lower-case letters"):
        clean_criteria([{"key": "Bad Key", "question": "Q"}, {"key": "b", "question": "R"}])
    with pytest.raises(ValueError, match="Criterion 2 has no question"):
        clean_criteria([{"key": "a", "question": "Q"}, {"key": "b", "question": " "}])
    assert [c.key for c in criteria(study())] == ["overall"]


def test_shown_per_task():
    assert shown_per_task(study(), 6) == 6
    assert shown_per_task(study(Study.Protocol.PAIRWISE), 6) == 2
    assert shown_per_task(study(Study.Protocol.BEST_OF_N), 6) == 4
    assert shown_per_task(study(Study.Protocol.BEST_OF_N, shown=3), 6) == 3
    assert shown_per_task(study(Study.Protocol.BEST_OF_N), 3) == 3  # an item with fewer shows what it has


def test_answer_for_reads_stored_answers_and_old_rankings():
    assert answer_for(Task(answer={"natural": [1, 0]}), "natural") == [1, 0]
    assert answer_for(Task(answer={"natural": [1, 0]}), "overall") is None
    assert answer_for(Task(ranking=[2, 1, 0]), "overall") == [2, 1, 0]  # stored before protocols existed
    assert answer_for(Task(), "overall") is None


def test_answers_in_words():
    assert describe({"verdict": "pick", "pick": 1}) == "picked B"
    assert describe({"verdict": "same", "pick": None}) == "about the same"
    assert describe({"verdict": "all_good", "pick": None}) == "all good"
    assert describe([2, 0, 1]) == "ranked 2,0,1"
    assert describe(None) == "no answer"
    s = study(Study.Protocol.PAIRWISE, TWO)
    task = Task(answer={"matches-text": {"verdict": "all_bad", "pick": None}, "natural": {"verdict": "pick", "pick": 0}})
    assert in_words(s, task) == [("Which matches the text?", "both bad"), ("Which looks natural?", "picked A")]
    assert in_words(study(Study.Protocol.BEST_OF_N), Task(answer={"overall": {"verdict": "all_bad", "pick": None}})) == [
        ("", "all bad")]
