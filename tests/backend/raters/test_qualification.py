"""Qualification ("master"): the quiz built from gold items, or an approval record across studies."""
import pytest
from django.test import Client

from backend.raters import pool, qualification
from backend.raters.models import Assignment, Qualification, Rater, Task
from tests.fixtures.studies import live_study

from .helpers import answer, gt_first, gt_last, join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

PID = "5f0c1a2b3c4d5e6f7a8b9c0d"


def quiz_study(**fields):
    fields.setdefault("quiz_size", 2)
    return live_study(n_items=3, gold=3, requires_qualification=True, items_per_assignment=2, **fields)


def test_quiz_pass_records_the_qualification_then_tasks_follow(client):
    study = quiz_study()
    join(client, study)
    quiz = []
    for _ in range(2):
        t = next_task(client, study)
        assert t.purpose == Task.Purpose.QUIZ and t.item.is_gold
        page = client.get(f"/r/s1/task/{t.pk}/").content.decode()
        assert f"Qualification question {len(quiz) + 1} of 2" in page
        answer(client, t, gt_first(t), wait=0)  # the quiz is untimed
        quiz.append(t)
    t = next_task(client, study)  # the quiz is scored when the next task is asked for
    q = Qualification.objects.get()
    assert (q.passed, q.via, q.score) == (True, Qualification.Via.QUIZ, 1.0)
    assert t.purpose == Task.Purpose.RATING and not t.item.is_gold
    assert "Task 1 of 2" in client.get(f"/r/s1/task/{t.pk}/").content.decode()
    # Quiz answers are not results.
    answer(client, t)
    assert list(pool.accepted_tasks(study)) == [Task.objects.get(pk=t.pk)]


def test_quiz_fail_ends_the_assignment_with_the_score(client):
    study = quiz_study()
    join(client, study)
    first = next_task(client, study)
    answer(client, first, gt_first(first), wait=0)
    second = next_task(client, study)
    answer(client, second, gt_last(second), wait=0)
    assert next_task(client, study) is None
    q = Qualification.objects.get()
    assert (q.passed, q.score) == (False, 0.5)
    assert Assignment.objects.get().status == Assignment.Status.NOT_QUALIFIED
    assert not Task.objects.filter(purpose=Task.Purpose.RATING).exists()
    page = client.get("/r/s1/done/").content.decode()
    assert "1 of 2 qualification questions; this study needs 2" in page and "return the study" in page


def test_pass_fraction_is_a_share_of_the_quiz(client):
    study = quiz_study(quiz_pass_fraction=0.5)
    join(client, study)
    first = next_task(client, study)
    answer(client, first, gt_last(first), wait=0)
    second = next_task(client, study)
    answer(client, second, gt_first(second), wait=0)
    assert next_task(client, study).purpose == Task.Purpose.RATING
    assert Qualification.objects.get().passed


@pytest.mark.parametrize("n, fraction, needed", [(3, 1.0, 3), (3, 2 / 3, 2), (3, 0.5, 2), (4, 0.75, 3), (5, 0.0, 1), (0, 1.0, 0)])
def test_required_correct(n, fraction, needed):
    assert qualification.quiz_required_correct(n, fraction) == needed


def test_invalid_quiz_answer_is_refused_like_any_ranking(client):
    study = quiz_study()
    join(client, study)
    t = next_task(client, study)
    assert answer(client, t, "0,0,1,2,3,4", wait=0).status_code == 400
    assert Task.objects.get(pk=t.pk).status == Task.Status.PENDING and not Qualification.objects.exists()


def _history(approved: int, rejected: int = 0, returned: int = 0):
    """A Prolific rater with reviewed work in an earlier study."""
    old = live_study(slug="old", n_items=approved + rejected + returned, n_candidates=2)
    rater = Rater.objects.create(provider="prolific", external_id=PID)
    a = Assignment.objects.create(study=old, rater=rater, status=Assignment.Status.COMPLETED)
    items = list(pool.regular_items(old))
    outcomes = ["approved"] * approved + ["rejected"] * rejected + ["returned"] * returned
    for pos, (item, review) in enumerate(zip(items, outcomes, strict=True)):
        status = Task.Status.ACCEPTED if review == "approved" else Task.Status.REJECTED_BY_RESEARCHER
        Task.objects.create(assignment=a, item=item, position=pos, shown_order=[], status=status, review=review)
    return rater


def test_approval_record_qualifies_without_the_quiz(client):
    rater = _history(approved=20, returned=3)
    assert qualification.approval_record(rater) == qualification.ApprovalRecord(approved=20, rejected=0)
    study = quiz_study(provider="prolific", qualify_min_approval_rate=0.95, qualify_min_approved_tasks=20)
    join(client, study, PROLIFIC_PID=PID, STUDY_ID="st", SESSION_ID="se")
    t = next_task(client, study)
    assert t.purpose == Task.Purpose.RATING
    q = Qualification.objects.get(study=study)
    assert (q.passed, q.via, q.score) == (True, Qualification.Via.APPROVAL_RECORD, 1.0)


@pytest.mark.parametrize("approved, rejected", [(19, 0), (20, 2)])  # too few tasks; 91% < 95%
def test_weak_approval_record_means_the_quiz(client, approved, rejected):
    _history(approved=approved, rejected=rejected)
    study = quiz_study(provider="prolific")
    join(client, study, PROLIFIC_PID=PID)
    assert next_task(client, study).purpose == Task.Purpose.QUIZ


def test_thresholds_are_per_study(client):
    _history(approved=20, rejected=2)
    study = quiz_study(provider="prolific", qualify_min_approval_rate=0.9, qualify_min_approved_tasks=10)
    join(client, study, PROLIFIC_PID=PID)
    assert next_task(client, study).purpose == Task.Purpose.RATING


def test_no_quiz_and_no_record_is_not_qualified(client):
    study = quiz_study(quiz_size=0)
    join(client, study)
    assert next_task(client, study) is None
    assert Assignment.objects.get().status == Assignment.Status.NOT_QUALIFIED
    assert not Qualification.objects.exists()  # a later approval record can still qualify them elsewhere
    assert "open only to qualified raters" in client.get("/r/s1/done/").content.decode()


def test_a_researcher_grant_counts(client):
    study = quiz_study(provider="prolific")
    rater = Rater.objects.create(provider="prolific", external_id=PID)
    Qualification.objects.create(rater=rater, study=study, passed=True, via=Qualification.Via.GRANTED)
    join(client, study, PROLIFIC_PID=PID)
    assert next_task(client, study).purpose == Task.Purpose.RATING


def test_quiz_does_not_hold_pool_slots(client):
    study = quiz_study()
    join(client, study)
    next_task(client, study)
    assert all(t.expires_at is None for t in Task.objects.filter(purpose=Task.Purpose.QUIZ))
    other = Client()
    assert b"I agree" in other.get("/r/s1/").content
