"""The minimum time per task as the rater meets it (issue 18, points 4, 8, 9, 10): the refusal says how long the
rater took and what the rule is; a study may instead show when Submit becomes possible (show_submit_countdown,
off by default), and then an early submission is refused and the task kept; the ranking widget's fetch gets
JSON and the next page still carries the message; the task page's field, skip link and fetch marker."""
import re

import pytest

from backend.raters import clock, submission
from backend.raters.models import Task
from backend.studies.forms import StudyForm
from backend.studies.models import Study
from tests.fixtures import accounts
from tests.fixtures.studies import live_study

from .helpers import answer, gt_first, join, next_task

pytestmark = pytest.mark.django_db
WIDGET = {"HTTP_ACCEPT": "application/json", "HTTP_X_RANKING_WIDGET": "1"}


def test_the_paper_rule_is_the_default():
    assert Study._meta.get_field("show_submit_countdown").default is False
    form = StudyForm()
    assert "show_submit_countdown" in form.fields and form.initial.get("show_submit_countdown") in (None, False)
    html = str(form["show_submit_countdown"])
    assert 'type="checkbox"' in html and "checked" not in html


def test_too_fast_says_how_long_the_rater_took_and_what_the_rule_is(client):
    study = live_study(n_items=2, ratings_per_item=1, items_per_assignment=2)
    join(client, study)
    task = next_task(client, study)
    response = answer(client, task, "0,1,2,3,4,5", wait=19.6)
    task.refresh_from_db()
    assert task.status == Task.Status.REJECTED_TOO_FAST  # the paper's rule: stored, rejected, moved on
    assert "19 s" in task.status_reason  # rounded down: 19.6 s is not "20 s"
    page = client.get(response["Location"], follow=True).content.decode()
    assert "you submitted it 19 seconds after the task was first shown" in page
    assert "sooner than the 20 seconds this study requires for every task" in page
    assert "rejected automatically" in page
    assert "data-wait-ms" not in page  # no countdown unless the study asks for one


def test_with_the_countdown_the_page_says_when_and_an_early_submit_keeps_the_task(client):
    study = live_study(n_items=2, ratings_per_item=1, items_per_assignment=2, show_submit_countdown=True)
    assert "a countdown next to the button shows when" in client.get("/r/s1/").content.decode()
    join(client, study)
    with clock.frozen():  # time moves only when the test says so
        task = next_task(client, study)
        page = client.get(f"/r/s1/task/{task.pk}/").content.decode()
        wait = re.search(r'id="submit-wait" data-wait-ms="(\d+)" data-min-seconds="20"', page)
        assert wait and int(wait.group(1)) == 20_000
        assert 'aria-describedby="submit-wait"' in page

        response = answer(client, task, "0,1,2,3,4,5", wait=17)
        assert response.status_code == 400 and response["X-Submission-Outcome"] == "wait"
        body = response.content.decode()
        assert "you submitted 17 seconds after the task was first shown" in body
        assert "this study needs at least 20 seconds per task" in body
        assert "submit it again in 3 seconds" in body
        assert 'value="0,1,2,3,4,5"' in body  # the ranking is kept
        assert 'data-wait-ms="3000"' in body  # the countdown goes on from where it is
        task.refresh_from_db()
        assert task.status == Task.Status.PENDING and task.submitted_at is None  # nothing stored, the task kept

        # The widget's fetch: JSON with how long is left.
        clock.advance(1)
        response = client.post(f"/r/s1/task/{task.pk}/", {"ranking": gt_first(task)}, **WIDGET)
        assert response.status_code == 400
        data = response.json()
        assert data["outcome"] == "wait" and data["stored"] is False and data["wait_seconds"] == 2
        assert "18 seconds" in data["problems"][0]

        answer(client, task, wait=3)  # 21 s: counted
        task.refresh_from_db()
        assert task.status == Task.Status.ACCEPTED and task.seconds_taken >= 20


def test_the_quiz_has_no_countdown(client):
    study = live_study(n_items=2, gold=1, requires_qualification=True, quiz_size=1, show_submit_countdown=True)
    join(client, study)
    quiz = next_task(client, study)
    assert quiz.purpose == Task.Purpose.QUIZ
    assert "data-wait-ms" not in client.get(f"/r/s1/task/{quiz.pk}/").content.decode()
    assert submission.seconds_until_submit(quiz, study) is None


def test_the_widget_gets_json_and_the_next_page_still_tells_the_rater(client):
    study = live_study(n_items=2, ratings_per_item=1, items_per_assignment=2)
    join(client, study)
    task = next_task(client, study)
    refused = client.post(f"/r/s1/task/{task.pk}/", {"ranking": "1,1"}, **WIDGET)
    assert refused.status_code == 400 and refused.json()["outcome"] == "invalid"
    assert "1 is listed twice." in refused.json()["problems"]
    clock.advance(5)
    response = client.post(f"/r/s1/task/{task.pk}/", {"ranking": "0,1,2,3,4,5"}, **WIDGET)
    nxt = response.json()["next"]
    assert response.status_code == 422 and re.fullmatch(r"/r/s1/task/\d+/", nxt)  # the next task, chosen already
    page = client.get(nxt, follow=True).content.decode()
    assert "you submitted it 5 seconds after the task was first shown" in page


def test_the_task_page_field_skip_link_and_fetch_marker(client, django_user_model):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    page = client.get(f"/r/s1/task/{task.pk}/").content.decode()
    field = re.search(r'<input type="text" id="ranking"[^>]*>', page).group(0)
    assert 'inputmode="text"' in field and "numeric" not in field  # a keypad with a separator (space, comma)
    assert '<a class="skip-link" href="#rank-start">Skip to the ranking</a>' in page
    assert page.index('id="rank-start"') < page.index('data-index="0"')
    assert "data-submit-fetch" in page
    # The researcher's preview posts the plain form (its view answers with pages).
    staff = accounts.researcher("r")
    Study.objects.filter(pk=study.pk).update(owner=staff)
    client.force_login(staff)
    assert "data-submit-fetch" not in client.get("/r/s1/preview/0/").content.decode()
