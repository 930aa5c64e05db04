"""Raters never see two identical candidates (issue 18, point 1): a merged candidate is shown once, in the task,
the preview and the attention checks, and the rater's ranking of it is what the results credit to each system."""
import pytest
from django.urls import reverse

from backend.raters import launch
from backend.raters.models import Task
from backend.studies.duplicates import merge_duplicates, normalise_caption
from backend.studies.models import Candidate, Item, Study
from tests.fixtures.accounts import researcher
from tests.fixtures.studies import SYSTEM_NAMES, live_study

from .helpers import answer, join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


def _twin(study, item):
    """Give the item's third system the caption of its second (as TM2T beam 2 and greedy did)."""
    cands = list(item.candidates.order_by("id"))
    cands[2].text = cands[1].text.upper() + "."
    cands[2].save()
    return cands[1], cands[2]


def test_the_rater_sees_a_merged_caption_once(client):
    study = live_study(n_items=2, n_candidates=4, status=Study.Status.READY, items_per_assignment=2)
    item = Item.objects.get(external_id="item0")
    shown, twin = _twin(study, item)
    merge_duplicates(study.items.all())
    twin.refresh_from_db()
    assert twin.merged_into_id == shown.pk
    assert launch.publish(study) == []
    join(client, study)
    seen = []
    for _ in range(2):
        task = next_task(client, study)
        html = client.get(f"/r/{study.slug}/task/{task.pk}/").content.decode()
        texts = [c.text for c in task.candidates_in_order()]
        assert len({normalise_caption(t) for t in texts}) == len(texts)  # never two identical candidates
        assert not any(name in html for name in SYSTEM_NAMES)               # and never a system
        if task.item_id == item.pk:
            assert len(task.shown_order) == 3 and twin.pk not in task.shown_order
            assert html.count(shown.text) == 1 and twin.text not in html
            r = answer(client, task, ranking="2,1,0")
        else:
            assert len(task.shown_order) == 4
            r = answer(client, task, ranking="3,2,1,0")
        assert r.status_code in (200, 302)
        seen.append(Task.objects.get(pk=task.pk))
    merged_task = next(t for t in seen if t.item_id == item.pk)
    assert merged_task.status == "accepted" and shown.pk in merged_task.ranked_candidates


def test_preview_as_a_rater_shows_the_merged_caption_once(client):
    study = live_study(n_items=1, n_candidates=4, status=Study.Status.READY, items_per_assignment=1)
    item = Item.objects.get()
    shown, twin = _twin(study, item)
    merge_duplicates(item)
    client.force_login(researcher())  # the study's owner
    assert client.get(f"/r/{study.slug}/?preview=1").status_code == 200
    html = client.get(reverse("raters:preview_task", args=[study.slug, 0])).content.decode()
    assert html.count(shown.text) == 1 and twin.text not in html
    assert Candidate.objects.filter(item=item).count() == 4
