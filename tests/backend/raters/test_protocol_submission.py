"""Submitting a pairwise, best-of-N or per-criterion task: each protocol's answer stored in Task.answer, bad
answers refused with nothing stored, and the ranking's server rules (minimum time, full playback, attention
checks, the quiz) applied to every protocol."""
import html
import json

import pytest
from django.test import Client

from backend.raters import answers, attention, clock, pool, submission
from backend.raters.models import Assignment, Qualification, Rater, Task
from backend.studies.models import Study, System
from tests.backend.raters.helpers import join, next_task
from tests.fixtures.studies import live_study

pytestmark = pytest.mark.django_db

TWO = [{"key": "matches-text", "question": "Which matches the text?"}, {"key": "natural", "question": "Which looks natural?"}]


def post(client, task, data, wait=25):
    clock.advance(wait)
    return client.post(f"/r/{task.assignment.study.slug}/task/{task.pk}/", {"events": "", **data})


def rater(study, **params):
    c = Client()
    join(c, study, **params)
    return c


def index_of(task, kind) -> int:
    kinds = {c.pk: c.system.kind for c in task.item.candidates.select_related("system")}
    return next(k for k, pk in enumerate(task.shown_order) if kinds[pk] == kind)


@pytest.mark.parametrize("value, stored", [
    ("1", {"verdict": "pick", "pick": 1}), ("same", {"verdict": "same", "pick": None}),
    ("all_bad", {"verdict": "all_bad", "pick": None}),
])
def test_pairwise_answers_are_stored(value, stored):
    study = live_study(protocol=Study.Protocol.PAIRWISE)
    c = rater(study)
    task = next_task(c, study)
    page = c.get(f"/r/{study.slug}/task/{task.pk}/").content.decode()
    assert 'name="choice-overall"' in page and "About the same" in page and "Both bad" in page
    assert 'name="ranking"' not in page
    response = post(c, task, {"choice-overall": value})
    assert response.status_code == 302 and response["X-Submission-Outcome"] == "accepted"
    task.refresh_from_db()
    assert task.answer == {"overall": stored} and task.status == Task.Status.ACCEPTED
    assert task.ranking is None and task.ranked_candidates is None and len(task.shown_order) == 2
    assert answers.answer_for(task, "overall") == stored


@pytest.mark.parametrize("data, problem", [
    ({}, "Please choose A or B, “About the same” or “Both bad”."),
    ({"choice-overall": "all_good"}, "'all_good' is not one of the answers"),
    ({"choice-overall": "2"}, "'2' is not one of the answers"),
])
def test_a_bad_choice_is_refused_and_nothing_is_stored(data, problem):
    study = live_study(protocol=Study.Protocol.PAIRWISE)
    c = rater(study)
    task = next_task(c, study)
    response = post(c, task, data)
    assert response.status_code == 400 and problem in html.unescape(response.content.decode())
    task.refresh_from_db()
    assert task.status == Task.Status.PENDING and task.answer is None


def test_best_of_n_shows_n_side_by_side_and_takes_all_good():
    study = live_study(kind=Study.Kind.MOTION_RANKING, n_candidates=5, protocol=Study.Protocol.BEST_OF_N, shown_per_task=4)
    c = rater(study)
    task = next_task(c, study)
    page = c.get(f"/r/{study.slug}/task/{task.pk}/").content.decode()
    assert page.count('class="motion-player') == 4 and "All good" in page and "All bad" in page
    assert "About the same" not in page
    post(c, task, {"choice-overall": "all_good"})
    task.refresh_from_db()
    assert task.answer == {"overall": {"verdict": "all_good", "pick": None}}


def test_per_criterion_needs_every_question_and_keeps_what_was_chosen():
    study = live_study(protocol=Study.Protocol.PAIRWISE, criteria=TWO)
    c = rater(study)
    task = next_task(c, study)
    response = post(c, task, {"choice-natural": "1"})
    page = response.content.decode()
    assert response.status_code == 400 and "“Which matches the text?”: Please choose" in page
    assert 'value="1" checked' in page  # the answer to the other question is kept
    post(c, task, {"choice-matches-text": "0", "choice-natural": "same"})
    task.refresh_from_db()
    assert task.answer == {"matches-text": {"verdict": "pick", "pick": 0}, "natural": {"verdict": "same", "pick": None}}


def test_too_fast_and_full_playback_apply_to_choices():
    study = live_study(kind=Study.Kind.MOTION_RANKING, protocol=Study.Protocol.PAIRWISE, require_full_playback=True)
    c = rater(study)
    task = next_task(c, study)
    response = post(c, task, {"choice-overall": "0"}, wait=0)
    assert response.status_code == 400 and "motion A, motion B" in html.unescape(response.content.decode()).split("not saved")[1]
    played = {"played": {k: {"fraction": 1.0, "completed": True} for k in "AB"}, "touched": True}
    response = c.post(f"/r/{study.slug}/task/{task.pk}/", {"choice-overall": "0", "events": json.dumps(played)})
    assert response["X-Submission-Outcome"] == "too_fast"  # no time had passed since it was served
    task.refresh_from_db()
    assert task.status == Task.Status.REJECTED_TOO_FAST and task.answer == {"overall": {"verdict": "pick", "pick": 0}}


@pytest.mark.parametrize("choose, passes", [("gt", True), ("distractor", False), ("same", False), ("all_bad", True)])
def test_pairwise_attention_checks(choose, passes):
    study = live_study(n_items=6, protocol=Study.Protocol.PAIRWISE, attention_check_rate=0.3, max_failed_checks=0)
    attention.build_attention_checks(study)
    rater_ = Assignment.objects.create(study=study, rater=Rater.objects.create(provider=study.provider, external_id="x"))
    check = pool.check_items(study).first()
    task = pool.make_task(rater_, check, Task.Purpose.ATTENTION, clock.now())
    Task.objects.filter(pk=task.pk).update(first_served_at=clock.now())
    task.refresh_from_db()
    clock.advance(30)
    value = {"gt": str(index_of(task, System.Kind.GROUND_TRUTH)), "distractor": str(index_of(task, System.Kind.ATTENTION)),
             "same": "same", "all_bad": "all_bad"}[choose]
    outcome = submission.submit(task, {"choice-overall": value}, "")
    assert outcome.kind == ("accepted" if passes else "failed_check")
    if not passes:
        assert "chosen, or called as good as the others" in outcome.message


def test_best_of_n_check_fails_on_all_good():
    study = live_study(n_items=6, protocol=Study.Protocol.BEST_OF_N, shown_per_task=3, attention_check_rate=0.3)
    attention.build_attention_checks(study)
    assignment = Assignment.objects.create(study=study, rater=Rater.objects.create(provider=study.provider, external_id="y"))
    task = pool.make_task(assignment, pool.check_items(study).first(), Task.Purpose.ATTENTION, clock.now())
    Task.objects.filter(pk=task.pk).update(first_served_at=clock.now())
    task.refresh_from_db()
    clock.advance(30)
    assert len(task.shown_order) == 3
    assert submission.submit(task, {"choice-overall": "all_good"}, "").kind == "failed_check"


@pytest.mark.parametrize("right, passed", [(True, True), (False, False)])
def test_the_quiz_needs_the_ground_truth_picked(right, passed):
    study = live_study(n_items=2, gold=2, requires_qualification=True, quiz_size=2, protocol=Study.Protocol.PAIRWISE)
    c = rater(study)
    for _ in range(2):
        quiz = next_task(c, study)
        assert quiz.purpose == Task.Purpose.QUIZ
        gt = index_of(quiz, System.Kind.GROUND_TRUTH)
        post(c, quiz, {"choice-overall": str(gt) if right else str(1 - gt)}, wait=0)
    next_task(c, study)
    assert Qualification.objects.get(study=study).passed is passed


def test_rules_and_preview_follow_the_protocol(rc):
    study = live_study(protocol=Study.Protocol.PAIRWISE, criteria=TWO, attention_check_rate=0.2)
    page = Client().get(f"/r/{study.slug}/").content.decode()
    assert "two descriptions, A and B" in page and "Each task asks 2 questions" in page
    assert "about the same, fails the check" in page
    assert "choose the one that describes the motion best, or say that they are about the same or both bad" in page
    assert "Your answers, the time you take" in page
    preview = rc.get(f"/r/{study.slug}/preview/0/")
    assert preview.status_code == 200 and 'name="choice-natural"' in preview.content.decode()
    response = rc.post(f"/r/{study.slug}/preview/0/", {"choice-matches-text": "1", "choice-natural": "all_bad"},
                              follow=True)
    assert "Which matches the text? picked B; Which looks natural? both bad" in response.content.decode()


def test_review_and_progress_pages_show_the_answers_in_words(rc):
    study = live_study(protocol=Study.Protocol.PAIRWISE, criteria=TWO, items_per_assignment=1)
    c = rater(study)
    task = next_task(c, study)
    post(c, task, {"choice-matches-text": "1", "choice-natural": "all_bad"})
    picked = task.item.candidates.get(pk=task.shown_order[1]).system.name
    page = html.unescape(rc.get(f"/studies/{study.slug}/work/{task.assignment.pk}/").content.decode())
    assert f"Which matches the text? picked B ({picked})" in page and "Which looks natural? both bad" in page
    progress = rc.get(f"/studies/{study.slug}/progress.json").json()["answers"]
    assert progress == [
        {"question": "Which matches the text?", "counts": [{"answer": "picked A", "n": 0}, {"answer": "picked B", "n": 1},
                                                        {"answer": "about the same", "n": 0}, {"answer": "both bad", "n": 0}]},
        {"question": "Which looks natural?", "counts": [{"answer": "picked A", "n": 0}, {"answer": "picked B", "n": 0},
                                                     {"answer": "about the same", "n": 0}, {"answer": "both bad", "n": 1}]}]
    assert "Accepted answers" in rc.get(f"/studies/{study.slug}/progress/").content.decode()


def test_per_criterion_ranking_asks_one_ranking_per_question():
    study = live_study(n_candidates=3, criteria=TWO)
    c = rater(study)
    task = next_task(c, study)
    page = c.get(f"/r/{study.slug}/task/{task.pk}/").content.decode()
    assert page.count("data-ranking-block") == 2
    assert 'name="ranking-matches-text"' in page and 'name="ranking-natural"' in page and 'name="ranking"' not in page
    response = post(c, task, {"ranking-matches-text": "2,1,0", "ranking-natural": "0,0,1"})
    page = html.unescape(response.content.decode())
    assert response.status_code == 400 and "“Which looks natural?”: 0 is listed twice." in page
    assert 'value="2,1,0"' in page  # the other ranking is kept
    post(c, task, {"ranking-matches-text": "2,1,0", "ranking-natural": "0,2,1"})
    task.refresh_from_db()
    assert task.answer == {"matches-text": [2, 1, 0], "natural": [0, 2, 1]}
    # Every reader of rankings keeps working: Task.ranking is the first question's.
    assert task.ranking == [2, 1, 0] and task.ranked_candidates == [task.shown_order[k] for k in (2, 1, 0)]
