"""Adaptive allocation through a real web worker (issue 20, point 3): the raters' accepted submissions ask for a
refit by task name, the `celery -A backend.celery worker -Q web` process refits the study and leaves the systems'
overlap scores where the pool reads them. PostgreSQL only (the worker must see the test database)."""
import time

import pytest

from backend.studies.models import Study
from tests.backend.raters.helpers import answer, join, next_task
from tests.fixtures.studies import live_study

pytestmark = [pytest.mark.integration, pytest.mark.postgres, pytest.mark.slow]


def test_submissions_get_the_study_refitted_in_the_web_worker(web_worker, client):
    study = live_study(n_items=12, n_candidates=3, ratings_per_item=1, items_per_assignment=12,
                       adaptive_allocation=True)
    join(client, study)
    for _ in range(12):
        answer(client, next_task(client, study))
    deadline = time.time() + 120
    while time.time() < deadline:
        scores = Study.objects.get(pk=study.pk).allocation_scores
        if scores.get("n_rankings"):
            break
        time.sleep(0.3)
    assert scores.get("n_rankings", 0) >= 10, scores  # the first refit is due at 10 accepted ratings
    assert len(scores["systems"]) == 3 and all(v >= 0 for v in scores["systems"].values())
