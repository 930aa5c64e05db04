"""Adaptive allocation (issue 20, point 3): off by default; once a refit has scored the systems, the pool hands
out the items and (pairwise, best of N) the candidate windows whose systems' intervals overlap most."""
import pytest

from backend.raters import adaptive, pool
from backend.raters.models import Task
from backend.results import allocation
from backend.results.tasks import refresh_allocation
from backend.studies.models import Candidate, Item, Study, System
from tests.fixtures.studies import live_study

from .helpers import answer, answer_pairs, join, next_task

pytestmark = [pytest.mark.django_db]


def _scores(study, by_name: dict) -> None:
    ids = {s.name: s.id for s in System.objects.all()}
    study.allocation_scores = {"systems": {str(ids[n]): v for n, v in by_name.items()}, "n_rankings": 10}
    study.save(update_fields=["allocation_scores"])


def _names(task) -> set[str]:
    return set(Candidate.objects.filter(id__in=task.shown_order).values_list("system__name", flat=True))


def test_refit_is_due_after_the_first_ratings_and_then_after_enough_new_ones():
    assert not adaptive.refit_due(9, 0)
    assert adaptive.refit_due(10, 0)
    assert not adaptive.refit_due(11, 10) and adaptive.refit_due(12, 10)  # 20 % of 10
    assert not adaptive.refit_due(524, 500) and adaptive.refit_due(525, 500)  # at most 25


def test_scores_come_from_the_stored_intervals():
    payload = {"systems_meta": [{"id": 7}, {"id": 8}, {"id": 9}],
               "summary": [{"system": 0, "theta_ci": [0.0, 1.0]}, {"system": 1, "theta_ci": [0.5, 1.5]},
                           {"system": 2, "theta_ci": [3.0, 4.0]}]}
    assert allocation.scores_from_payload(payload) == {"7": 0.5, "8": 0.5, "9": 0.0}
    payload["summary"][1]["theta_ci"] = [None, None]
    assert allocation.scores_from_payload(payload) == {"7": 0.0, "9": 0.0}  # no interval, no score
    payload["summary"][2]["theta_ci"] = [float("nan"), 1.0]
    assert allocation.scores_from_payload(payload) == {}  # fewer than two intervals: no scores


def _pairwise(adaptive_allocation: bool, slug: str):
    """A one-item pairwise study whose systems of the 3rd and 4th candidates in the item's base order (never in
    the first counterbalanced window) are scored as the close ones."""
    study = live_study(n_items=1, n_candidates=4, protocol=Study.Protocol.PAIRWISE, ratings_per_item=3,
                       items_per_assignment=1, adaptive_allocation=adaptive_allocation, slug=slug)
    item = study.items.get()
    order = pool.base_order(item, study.seed)
    system = dict(Candidate.objects.filter(item=item).values_list("id", "system__name"))
    _scores(study, {system[order[0]]: 0.0, system[order[1]]: 0.1, system[order[2]]: 0.9, system[order[3]]: 0.8})
    return study, order


def test_pairwise_hands_out_the_closest_pair_once_scored(client):
    study, order = _pairwise(True, "adaptive")
    join(client, study)
    assert set(next_task(client, study).shown_order) == {order[2], order[3]}


def test_without_the_option_the_scores_are_ignored(client):
    study, order = _pairwise(False, "plain")
    join(client, study)
    first = next_task(client, study).shown_order
    assert first == pool.choice_window(order, 2, 0, (study.seed, "order", study.items.get().pk))
    assert set(first) == {order[0], order[1]}  # the first counterbalanced window, not the scored pair


def test_items_showing_the_close_systems_go_first(client):
    study = live_study(n_items=3, n_candidates=3, ratings_per_item=1, items_per_assignment=3,
                       adaptive_allocation=True)
    names = list(System.objects.filter(candidates__item__study=study).distinct().values_list("name", flat=True))
    # item0 lacks the second system, item2 the first: item2 shows the two close ones.
    Candidate.objects.filter(item__external_id="item0", system__name=names[1]).delete()
    Candidate.objects.filter(item__external_id="item2", system__name=names[0]).delete()
    _scores(study, {names[0]: 0.0, names[1]: 0.7, names[2]: 0.7})
    join(client, study)
    task = next_task(client, study)
    assert task.item.external_id == "item2"


def test_the_refit_scores_the_systems_and_the_submissions_ask_for_it(client, monkeypatch, settings,
                                                                    django_capture_on_commit_callbacks):
    settings.RESULTS_BOOTSTRAP = 60
    sent = []
    monkeypatch.setattr(adaptive, "refit_if_due", lambda study: sent.append(study.pk) or True)
    study = live_study(n_items=12, n_candidates=3, ratings_per_item=1, items_per_assignment=12,
                       adaptive_allocation=True)
    join(client, study)
    for _ in range(12):
        task = next_task(client, study)
        with django_capture_on_commit_callbacks(execute=True):  # the request's commit runs the callback
            assert answer(client, task).status_code in (200, 302)
    assert Task.objects.filter(assignment__study=study, status=Task.Status.ACCEPTED).count() == 12
    assert len(sent) == 12  # every accepted rating asks; refit_if_due decides (the test above)
    out = refresh_allocation(study.pk)
    assert out["status"] == "done" and out["n_rankings"] == 12
    study.refresh_from_db()
    assert study.allocation_scores["n_rankings"] == 12
    assert len(study.allocation_scores["systems"]) == 3
    assert all(v >= 0 for v in study.allocation_scores["systems"].values())


def test_a_study_without_the_option_is_never_refitted():
    study = live_study(n_items=1, n_candidates=3)
    assert refresh_allocation(study.pk) == {"status": "off"}
    assert adaptive.refit_if_due(study) is False
    assert Item.objects.filter(study=study).count() == 1


def test_a_pairwise_refit_scores_the_systems_from_its_own_fit(client, settings):
    settings.RESULTS_BOOTSTRAP = 60
    study = live_study(n_items=12, n_candidates=3, protocol=Study.Protocol.PAIRWISE, ratings_per_item=1,
                       items_per_assignment=12, adaptive_allocation=True)
    join(client, study)
    answer_pairs(client, study, 12)
    assert Task.objects.filter(assignment__study=study, status=Task.Status.ACCEPTED).count() == 12
    assert refresh_allocation(study.pk)["status"] == "done"
    study.refresh_from_db()
    assert len(study.allocation_scores["systems"]) == 3  # from the Davidson fit's intervals, not the ranking's
