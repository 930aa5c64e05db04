"""A script or API client can tell a refused submission from a counted one without parsing a 302: every
answer to a task POST carries X-Submission-Outcome, and Accept: application/json gets the outcome as the
status code. The browser flow (redirect plus message) is unchanged."""
import re

import pytest

from backend.raters import clock
from backend.raters.models import Task
from tests.fixtures.studies import live_study

from .helpers import gt_first, join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]
JSON = {"HTTP_ACCEPT": "application/json"}


def post(client, task, ranking, wait, **headers):
    clock.advance(wait)
    return client.post(f"/r/{task.assignment.study.slug}/task/{task.pk}/", {"ranking": ranking, "events": ""}, **headers)


def test_browser_keeps_the_redirect_and_gets_the_header(client):
    study = live_study(items_per_assignment=2)
    join(client, study)
    task = next_task(client, study)
    response = post(client, task, gt_first(task), wait=1)
    # The answer names the next task, chosen in the same request (no hop through /next/).
    assert response.status_code == 302 and re.fullmatch(r"/r/s1/task/\d+/", response["Location"])
    assert response["X-Submission-Outcome"] == "too_fast"
    assert next_task(client, study).pk == int(response["Location"].split("/")[-2])
    task = next_task(client, study)
    response = post(client, task, gt_first(task), wait=25)
    assert response.status_code == 302 and response["X-Submission-Outcome"] == "accepted"


def test_json_client_reads_too_fast_accepted_duplicate_and_invalid_from_the_status(client):
    study = live_study(items_per_assignment=2)
    join(client, study)
    task = next_task(client, study)
    too_fast = post(client, task, gt_first(task), wait=1, **JSON)
    assert too_fast.status_code == 422
    body = too_fast.json()
    assert body["outcome"] == "too_fast" and body["counted"] is False and body["stored"] is True
    assert "20 seconds" in body["message"] and re.fullmatch(r"/r/s1/task/\d+/", body["next"])
    assert Task.objects.get(pk=task.pk).status == Task.Status.REJECTED_TOO_FAST

    task = next_task(client, study)
    invalid = post(client, task, "0,0", wait=25, **JSON)
    assert invalid.status_code == 400 and invalid.json()["outcome"] == "invalid" and invalid.json()["problems"]
    ok = post(client, task, gt_first(task), wait=0, **JSON)
    assert ok.status_code == 200 and ok.json() == {**ok.json(), "outcome": "accepted", "counted": True}
    again = post(client, task, gt_first(task), wait=0, **JSON)
    assert again.status_code == 200 and again.json()["outcome"] == "duplicate" and again.json()["counted"] is False
    assert Task.objects.filter(status=Task.Status.ACCEPTED).count() == 1
