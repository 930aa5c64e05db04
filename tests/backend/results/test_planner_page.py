"""The planner page plans each protocol as its tasks ask (issue 20, point 2; issue 19)."""
import pytest

from backend.raters.models import Task
from backend.studies.models import Study
from tests.backend.raters.helpers import answer_pairs, join
from tests.fixtures.studies import live_study

pytestmark = [pytest.mark.django_db]


def test_a_ranking_study_is_planned_as_rankings(rc):
    study = live_study(n_items=4, n_candidates=4, slug="rank")
    html = rc.get(f"/results/{study.slug}/planner/").content.decode()
    assert "Plackett–Luce is fitted to each" in html and "<th class=\"n\">Rankings</th>" in html


def test_a_pairwise_study_is_planned_as_pairs_from_its_pilot(rc, client):
    study = live_study(n_items=6, n_candidates=3, protocol=Study.Protocol.PAIRWISE, ratings_per_item=2,
                       items_per_assignment=6, slug="pairs")
    html = rc.get(f"/results/{study.slug}/planner/").content.decode()
    assert "each simulated task shows 2 of the systems" in html and "Answers</th>" in html
    assert "assumed log-worth gaps" in html
    join(client, study)
    answer_pairs(client, study, 6)
    assert Task.objects.filter(assignment__study=study, status=Task.Status.ACCEPTED).count() == 6
    html = rc.get(f"/results/{study.slug}/planner/").content.decode()
    assert "accepted answers so far (a pilot)" in html  # the Davidson fit of the pilot's pairs
