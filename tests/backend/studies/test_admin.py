"""The Django admin pages for the study domain load and their actions work."""
import pytest
from django.urls import reverse

from backend.studies.models import Candidate, Item, Study, System

from .helpers import clip_record

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


@pytest.fixture
def study(make_study):
    study = make_study(slug="adm", candidates_per_item=2, items_per_assignment=2)
    gt = System.objects.create(name="ground_truth", kind="ground_truth")
    other = System.objects.create(name="tm2t")
    for ext in ("i0", "i1"):
        item = Item.objects.create(study=study, external_id=ext, motion=clip_record(f"{ext}.npy"))
        Candidate.objects.create(item=item, system=gt, text=f"walks {ext}")
        Candidate.objects.create(item=item, system=other, text=f"runs {ext}")
    return study


@pytest.mark.parametrize("model", ["study", "item", "candidate", "system", "motionclip"])
def test_changelists_and_forms_load(admin_client, study, model):
    r = admin_client.get(reverse(f"admin:studies_{model}_changelist"), {"q": "i"})
    assert r.status_code == 200
    obj = {"study": study, "item": Item.objects.first(), "candidate": Candidate.objects.first(),
           "system": System.objects.first(), "motionclip": Item.objects.first().motion}[model]
    assert admin_client.get(reverse(f"admin:studies_{model}_change", args=[obj.pk])).status_code == 200


def test_item_page_has_candidate_inline(admin_client, study):
    html = admin_client.get(reverse("admin:studies_item_change", args=[Item.objects.first().pk])).content.decode()
    assert "walks i0" in html and "candidates-TOTAL_FORMS" in html


def test_publish_and_close_actions(admin_client, study):
    url = reverse("admin:studies_study_changelist")
    admin_client.post(url, {"action": "publish_studies", "_selected_action": [study.pk]})
    study.refresh_from_db()
    assert study.status == "live"
    admin_client.post(url, {"action": "close_studies", "_selected_action": [study.pk]})
    study.refresh_from_db()
    assert study.status == "closed"


def test_publish_action_reports_problems(admin_client, make_study):
    empty = make_study(slug="empty")
    r = admin_client.post(reverse("admin:studies_study_changelist"),
                           {"action": "publish_studies", "_selected_action": [empty.pk]}, follow=True)
    assert "not published: the study has no items yet" in r.content.decode()
    assert Study.objects.get(pk=empty.pk).status == "draft"


def test_gold_actions(admin_client, study):
    ids = list(Item.objects.values_list("pk", flat=True))
    admin_client.post(reverse("admin:studies_item_changelist"), {"action": "mark_gold", "_selected_action": ids})
    assert Item.objects.filter(is_gold=True).count() == 2
    admin_client.post(reverse("admin:studies_item_changelist"), {"action": "unmark_gold", "_selected_action": ids})
    assert Item.objects.filter(is_gold=True).count() == 0


def test_clips_cannot_be_added_by_hand(admin_client):
    assert admin_client.get(reverse("admin:studies_motionclip_add")).status_code == 403
