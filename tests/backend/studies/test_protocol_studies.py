"""The researcher's side of the protocols: the form's protocol settings, the publish summary and its refusals,
and the protocol twin of a study (mixed designs)."""
import pytest
from django.urls import reverse

from backend.raters import launch
from backend.studies import publishing, twins
from backend.studies.models import Candidate, Study

from .test_publish import fill
from .test_study_forms import form_data

pytestmark = pytest.mark.django_db


def test_create_a_per_criterion_pairwise_study(rc):
    r = rc.post(reverse("studies:create"), form_data(
        protocol="pairwise", criteria="matches-text: Which motion matches the description?\nWhich looks natural?",
        adaptive_allocation="on"))
    assert r.status_code == 302, r.context["form"].errors
    study = Study.objects.get()
    assert study.protocol == "pairwise" and study.adaptive_allocation
    assert study.criteria == [{"key": "matches-text", "question": "Which motion matches the description?"},
                              {"key": "which-looks-natural", "question": "Which looks natural?"}]
    page = rc.get(reverse("studies:edit", args=[study.slug])).content.decode()
    assert "matches-text: Which motion matches the description?\nwhich-looks-natural: Which looks natural?" in page


def test_a_form_without_the_protocol_keeps_the_ranking(rc):
    rc.post(reverse("studies:create"), form_data())
    assert Study.objects.get().protocol == "ranking"


@pytest.mark.parametrize("overrides, field, message", [
    ({"protocol": "pairwise", "criteria": "Only one?"}, "criteria", "leave the criteria empty, or name two or more"),
    ({"protocol": "pairwise", "criteria": "a: One?\na: Two?"}, "criteria", "'a' is used twice"),
    ({"protocol": "pairwise", "shown_per_task": 3}, "shown_per_task", "Only best of N shows a chosen number"),
    ({"protocol": "best_of_n", "shown_per_task": 4, "candidates_per_item": 3}, "shown_per_task", "choose at most 3"),
    ({"protocol": "best_of_n", "shown_per_task": 5}, "shown_per_task", "less than or equal to 4"),
    ({"protocol": "triplets"}, "protocol", "Select a valid choice"),
])
def test_protocol_settings_are_validated(rc, overrides, field, message):
    r = rc.post(reverse("studies:create"), form_data(**overrides))
    assert r.status_code == 200
    assert any(message in e for e in r.context["form"].errors[field]), r.context["form"].errors


def test_publish_states_the_protocol_and_refuses_what_items_cannot_meet(rc, make_study):
    study = make_study(kind="motion_ranking", protocol="best_of_n", shown_per_task=4, candidates_per_item=3,
                       items_per_assignment=1)
    fill(study, n_items=2)
    problems = publishing.structure_problems(study)
    assert any("best of N is set to show 4 candidates per task, but each item has 3" in p for p in problems)
    study.shown_per_task = 3
    study.save()
    assert publishing.structure_problems(study) == []
    page = rc.get(reverse("rating:publish", args=[study.slug])).content.decode()
    assert "Best of N (choose one of 2–4, all good, all bad); 3 candidates side by side per task" in page
    assert "of which each task shows 3, counterbalanced across raters" in page
    # A confirm applies only to the protocol that was shown.
    before = launch.launch_summary(study).fingerprint
    study.protocol = "pairwise"
    study.save()
    assert launch.launch_summary(study).fingerprint != before


def test_publish_refuses_items_with_too_few_distinct_candidates(make_study):
    study = make_study(protocol="best_of_n", shown_per_task=3, candidates_per_item=3, keep_duplicate_candidates=False)
    fill(study, n_items=1)
    c = Candidate.objects.filter(item__study=study).order_by("id")
    c.filter(pk=c[2].pk).update(merged_into=c[1])
    assert any("1 item(s) have too few distinct candidates for the 3 candidates best of N shows per task: i0 (2)" in p
               for p in publishing.structure_problems(study))


def test_a_ranking_may_ask_named_questions(make_study):
    study = make_study(criteria=[{"key": "a", "question": "A?"}, {"key": "b", "question": "B?"}], items_per_assignment=1)
    fill(study, n_items=1)
    assert publishing.structure_problems(study) == []


def test_a_pairwise_twin_copies_items_and_candidates(rc, make_study):
    study = make_study(slug="walks", title="Walks", candidates_per_item=3)
    fill(study, n_items=2)
    c = Candidate.objects.filter(item__study=study).order_by("id")
    c.filter(pk=c[2].pk).update(merged_into=c[1])
    r = rc.post(reverse("studies:twin", args=["walks"]), {"protocol": "pairwise"}, follow=True)
    twin = Study.objects.get(slug="walks-pairwise")
    assert "Created “Walks (pairwise)”, a pairwise twin of “Walks” with the same 2 items" in r.content.decode()
    assert twin.compare_with == study and twin.protocol == "pairwise" and twin.status in ("draft", "ready")
    assert twin.candidates_per_item == 3 and twin.seed == study.seed
    pairs = lambda s: sorted((i.external_id, cand.system_id, cand.text, cand.merged_into is not None)
                             for i in s.items.all() for cand in i.candidates.all())
    assert pairs(twin) == pairs(study)
    assert list(study.compared_by.all()) == [twin]
    detail = rc.get(reverse("studies:detail", args=["walks-pairwise"])).content.decode()
    assert "Twin of" in detail and 'id="twin-ranking"' in detail and 'id="twin-pairwise"' not in detail


def test_a_twin_needs_another_protocol(make_study, researcher):
    study = make_study(protocol="pairwise")
    with pytest.raises(twins.TwinRefused, match="already asks with the pairwise protocol"):
        twins.make_twin(study, "pairwise", researcher)
    with pytest.raises(twins.TwinRefused, match="is not a protocol"):
        twins.make_twin(study, "triplets", researcher)
