"""A large study through a real `celery -A backend.celery worker -Q web` process and a private Redis:
the page queues the aggregation, the progress endpoint follows it, the page then shows the figures.

The worker must see the test database, so this runs on PostgreSQL only (the SQLite test database lives
in memory); it is part of the PostgreSQL pass of `make test`."""
import time

import pytest

from backend.results.models import AggregateResult
from backend.results.simulated import build_simulated_study

pytestmark = [pytest.mark.integration, pytest.mark.postgres, pytest.mark.slow]


def test_large_study_aggregates_in_the_web_worker(web_worker, rc, researcher, settings):
    settings.RESULTS_INLINE_MAX_RANKINGS = 10
    settings.RESULTS_BOOTSTRAP = 400
    study = build_simulated_study(researcher, slug="big", n_items=30, raters_per_item=3, seed=5)
    html = rc.get("/results/big/").content.decode()
    assert 'id="progress-card"' in html
    row = AggregateResult.objects.get(study=study)
    seen = []
    deadline = time.time() + 120
    while time.time() < deadline:
        p = rc.get(f"/results/big/progress/?result={row.pk}").json()
        seen.append(p)
        if p["ready"] or p.get("failed"):
            break
        time.sleep(0.2)
    assert seen[-1]["ready"], seen[-1]
    row.refresh_from_db()
    assert row.status == "done" and row.done == row.total == 400 + 3 * 200
    assert row.payload["bootstrap"]["n_boot"] == 400
    html = rc.get("/results/big/").content.decode()
    assert 'data-figure="rank_distribution"' in html and "<strong>90</strong> accepted rankings" in html
