"""Creating and editing studies: defaults, validation messages, locked fields."""
import pytest
from django.urls import reverse

from backend.studies.models import Item, Study

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


def form_data(**overrides):
    data = {
        "kind": "caption_ranking", "title": "TM2T captions", "slug": "", "instructions": "Rank them.",
        "consent_text": "I agree.", "candidates_per_item": 6, "ratings_per_item": 3, "items_per_assignment": 5,
        "min_seconds": 20, "assignment_timeout_minutes": 60, "seed": 7, "quiz_size": 3, "quiz_pass_fraction": 1.0,
        "qualify_min_approval_rate": 0.95, "qualify_min_approved_tasks": 20, "attention_check_rate": 0.1,
        "max_failed_checks": 2, "provider": "inhouse", "invite_token": "tok123", "completion_code": "",
        "code_failed_attention": "", "code_no_consent": "", "completion_redirect": "",
    }
    data.update(overrides)
    return {k: v for k, v in data.items() if v is not None}


def test_list_empty_state(rc):
    r = rc.get(reverse("studies:list"))
    assert r.status_code == 200
    assert b"No studies yet" in r.content and b"Create your first study" in r.content


def test_create_form_defaults(rc):
    r = rc.get(reverse("studies:create"))
    assert r.status_code == 200
    form = r.context["form"]
    assert form["candidates_per_item"].value() == 6
    assert form["min_seconds"].value() == 20
    assert form["invite_token"].value()  # a fresh invite token is proposed
    html = r.content.decode()
    assert 'for="id_title"' in html and "<fieldset" in html and "<legend>Qualification" in html


def test_create_makes_a_study_owned_by_the_researcher(rc, researcher):
    r = rc.post(reverse("studies:create"), form_data(requires_qualification="on", require_full_playback="on"))
    assert r.status_code == 302
    study = Study.objects.get()
    assert r["Location"] == reverse("studies:detail", args=[study.slug])
    assert study.slug == "tm2t-captions" and study.owner == researcher and study.status == "draft"
    assert study.requires_qualification and study.require_full_playback and study.attention_check_rate == 0.1
    assert study.invite_token == "tok123" and study.seed == 7
    r = rc.get(reverse("studies:list"))
    assert b"TM2T captions" in r.content


def test_slug_made_unique_and_reserved(rc, make_study):
    make_study(slug="tm2t-captions")
    rc.post(reverse("studies:create"), form_data())
    assert Study.objects.filter(slug="tm2t-captions-2").exists()
    r = rc.post(reverse("studies:create"), form_data(slug="tm2t-captions"))
    assert r.status_code == 200 and "already uses the slug" in r.content.decode()
    r = rc.post(reverse("studies:create"), form_data(slug="new"))
    assert "reserved" in r.content.decode()


@pytest.mark.parametrize("overrides, field, message", [
    ({"candidates_per_item": 1}, "candidates_per_item", "greater than or equal to 2"),
    ({"candidates_per_item": 11}, "candidates_per_item", "less than or equal to 10"),
    ({"ratings_per_item": 0}, "ratings_per_item", "greater than or equal to 1"),
    ({"quiz_pass_fraction": 1.5}, "quiz_pass_fraction", "less than or equal to 1"),
    ({"attention_check_rate": 0.8}, "attention_check_rate", "At most half"),
    ({"attention_check_rate": 0.2, "max_failed_checks": 0}, "max_failed_checks", "at least 1 failed check"),
    ({"requires_qualification": "on", "quiz_size": 0}, "quiz_size", "quiz of at least 1"),
    ({"assignment_timeout_minutes": 0}, "assignment_timeout_minutes", "at least 1 minute"),
    ({"provider": "prolific"}, "completion_code", "Prolific studies need a completion code for completed work"),
    ({"provider": "prolific"}, "code_no_consent", "Prolific studies need a completion code for declined consent"),
    ({"completion_code": "A B"}, "completion_code", "letters, digits"),
    ({"completion_code": "C1", "code_no_consent": "C1"}, "code_no_consent", "each outcome needs its own code"),
    ({"completion_redirect": "not a url"}, "completion_redirect", "Enter a valid URL"),
    ({"title": ""}, "title", "This field is required"),
    ({"kind": "poetry"}, "kind", "Select a valid choice"),
    ({"min_seconds": -1}, "min_seconds", "greater than or equal to 0"),
])
def test_validation_messages(rc, overrides, field, message):
    r = rc.post(reverse("studies:create"), form_data(**overrides))
    assert r.status_code == 200
    errors = r.context["form"].errors
    assert field in errors and any(message in e for e in errors[field]), errors
    assert 'id="error-summary"' in r.content.decode() and f'href="#id_{field}' in r.content.decode()
    assert not Study.objects.exists()


def test_prolific_gets_the_default_redirect(rc):
    rc.post(reverse("studies:create"), form_data(provider="prolific", completion_code="C0MPL3TE",
                                                 code_failed_attention="F41L", code_no_consent="N0C0NS"))
    study = Study.objects.get()
    assert study.completion_redirect == "https://app.prolific.com/submissions/complete?cc={code}"


def test_edit_saves_and_locks_kind_once_items_exist(rc, make_study):
    study = make_study(slug="walks", title="Walks")
    Item.objects.create(study=study, external_id="a", text="x")
    r = rc.get(reverse("studies:edit", args=["walks"]))
    assert r.context["form"].fields["kind"].disabled
    r = rc.post(reverse("studies:edit", args=["walks"]), form_data(title="Walks 2", slug="walks", kind="motion_ranking"))
    assert r.status_code == 302
    study.refresh_from_db()
    assert study.title == "Walks 2" and study.kind == "caption_ranking"


def test_live_study_keeps_its_design(rc, make_study):
    study = make_study(slug="walks", status="live", seed=3)
    r = rc.post(reverse("studies:edit", args=["walks"]),
                form_data(slug="renamed", candidates_per_item=4, seed=99, ratings_per_item=5))
    assert r.status_code == 302
    study.refresh_from_db()
    assert (study.slug, study.candidates_per_item, study.seed, study.ratings_per_item) == ("walks", 6, 3, 5)
