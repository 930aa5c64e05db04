"""The rater round trip's cost, pinned: queries per request on the task page, /next/ and a submission, and
two requests per task (the submission's answer names the next task, chosen in the same request).

The numbers are upper bounds on what the views issue today (PostgreSQL and SQLite alike: savepoints and
row locks are statements on both); a change that adds a query per request fails here and says where."""
import re

import pytest
from django.db import connection
from django.test.utils import CaptureQueriesContext

from backend.raters import clock, pool
from backend.raters.models import Task
from tests.fixtures.studies import live_study

from .helpers import gt_first, join

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

TASK_PAGE = 4  # session, the task with its assignment, rater, study, item and progress (one query), first served, candidates
NEXT_PENDING = 7  # study, session, assignment, its lock (savepoint, SELECT … FOR UPDATE, release), its tasks
# … then the open items ranked, the best one locked (SKIP LOCKED), its live tasks and candidates (one query: the
# recount, the shift and the base order) and the INSERT (backend/raters/pool.py); no savepoint per item
NEXT_NEW = 11
DONE = 4  # study, session, assignment, its tasks counted by status (one query)
SUBMIT = 11  # session, task (with its study), the UPDATE, then the next task as /next/ would choose it (8 more)
SUBMIT_LAST = 8  # the assignment's last: its lock and tasks, then the assignment marked completed


def _task_id(url: str) -> int:
    return int(url.rstrip("/").split("/")[-1])


@pytest.fixture
def rater(client, settings):
    settings.RATER_EXPIRY_INTERVAL = 3600  # the tests' clock moves 5 s a task: no expiry run in the counts below
    study = live_study(n_items=6, items_per_assignment=3, min_seconds=1)
    join(client, study)
    pool.expire_due(study)
    return client


def test_task_page_next_and_submission_query_counts(rater, django_assert_max_num_queries):
    with django_assert_max_num_queries(NEXT_NEW):
        url = rater.get("/r/s1/next/")["Location"]
    with django_assert_max_num_queries(NEXT_PENDING):  # a reload of /next/ finds the same task
        assert rater.get("/r/s1/next/")["Location"] == url
    with django_assert_max_num_queries(TASK_PAGE):
        assert rater.get(url).status_code == 200
    with django_assert_max_num_queries(TASK_PAGE):  # a reload keeps the first-served time
        assert rater.get(url).status_code == 200
    ranking = gt_first(Task.objects.get(pk=_task_id(url)))
    clock.advance(5)
    with django_assert_max_num_queries(SUBMIT):
        response = rater.post(url, {"ranking": ranking, "events": '{"touched": true}'})
    assert response["X-Submission-Outcome"] == "accepted"
    assert re.fullmatch(r"/r/s1/task/\d+/", response["Location"]) and response["Location"] != url


def test_a_task_costs_two_requests(rater, django_assert_max_num_queries):
    """Page, submission, page, submission…: no hop through /next/ between tasks, and the last answer opens the
    completion page."""
    url = rater.get("/r/s1/next/")["Location"]
    seen, counts = [], []
    while "/task/" in url:
        with CaptureQueriesContext(connection) as queries:
            page = rater.get(url)
        counts.append(len(queries))
        assert page.status_code == 200
        seen.append(_task_id(url))
        ranking = gt_first(Task.objects.get(pk=seen[-1]))
        clock.advance(5)
        with CaptureQueriesContext(connection) as queries:
            response = rater.post(url, {"ranking": ranking, "events": ""})
        counts.append(len(queries))
        assert response.status_code == 302 and response["X-Submission-Outcome"] == "accepted"
        url = response["Location"]
    assert url == "/r/s1/done/" and len(seen) == 3
    assert Task.objects.filter(pk__in=seen, status=Task.Status.ACCEPTED).count() == 3
    assert sum(counts) <= 3 * TASK_PAGE + 2 * SUBMIT + SUBMIT_LAST, counts
    with django_assert_max_num_queries(DONE):
        done = rater.get(url)
    assert done.status_code == 200 and done.context["counts"]["accepted"] == 3


def test_widget_json_answer_names_the_next_task(rater):
    url = rater.get("/r/s1/next/")["Location"]
    rater.get(url)
    clock.advance(5)
    ranking = gt_first(Task.objects.get(pk=_task_id(url)))
    body = rater.post(url, {"ranking": ranking}, HTTP_ACCEPT="application/json", HTTP_X_RANKING_WIDGET="1").json()
    assert body["outcome"] == "accepted" and re.fullmatch(r"/r/s1/task/\d+/", body["next"])
    assert Task.objects.get(pk=_task_id(body["next"])).status == Task.Status.PENDING
