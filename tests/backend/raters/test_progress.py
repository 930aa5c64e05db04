"""The progress page and its JSON endpoint count what the rater flow stored."""
from datetime import timedelta

import pytest
from django.urls import reverse
from django.utils import timezone

from backend.raters.models import Assignment, Rater, Task
from backend.studies.models import Item

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


@pytest.fixture
def study(make_study):
    study = make_study(slug="prog", kind="motion_ranking", ratings_per_item=2)
    for ext in ("a", "b", "c"):
        Item.objects.create(study=study, external_id=ext, text=ext)
    Item.objects.create(study=study, external_id="gold", text="g", is_gold=True)
    Item.objects.create(study=study, external_id="chk", text="c", check_kind="frozen",
                        check_source=Item.objects.get(external_id="a"))
    return study


def work(study, rater_id, status, tasks):
    rater = Rater.objects.create(provider="inhouse", external_id=rater_id)
    asg = Assignment.objects.create(study=study, rater=rater, status=status)
    for pos, (ext, st, purpose) in enumerate(tasks):
        Task.objects.create(assignment=asg, item=Item.objects.get(study=study, external_id=ext), position=pos,
                            shown_order=[], status=st, purpose=purpose, first_served_at=timezone.now() - timedelta(minutes=1))


def test_progress_json_counts(rc, study):
    R, Q, A = "rating", "quiz", "attention"
    work(study, "r1", "completed", [("a", "accepted", R), ("b", "accepted", R), ("gold", "accepted", Q)])
    work(study, "r2", "completed", [("a", "accepted", R), ("b", "rejected_too_fast", R), ("c", "accepted", R)])
    work(study, "r3", "failed_attention", [("chk", "failed_attention_check", A), ("c", "abandoned", R)])
    work(study, "r4", "active", [("b", "pending", R)])
    work(study, "r5", "expired", [("a", "accepted", R)])  # a third acceptance: coverage is capped at 2
    work(study, "r6", "active", [("chk", "accepted", A)])
    r = rc.get(reverse("rating:progress_json", args=["prog"]))
    assert r.status_code == 200
    p = r.json()
    assert p["assignments"] == {"active": 2, "completed": 2, "failed_attention": 1, "no_consent": 0,
                                "not_qualified": 0, "expired": 1, "started": 6}
    # "accepted" counts ratings only: the passed attention check and the qualification answer are apart.
    assert p["tasks"] == {"accepted": 5, "attention_passed": 1, "qualification": 1, "rejected_too_fast": 1,
                          "failed_attention_check": 1, "rejected_by_researcher": 0, "abandoned": 1, "pending": 1}
    rows = {row["item_id"]: row for row in p["items"]}
    assert set(rows) == {"a", "b", "c"}  # gold items and attention checks are not coverage
    assert (rows["a"]["accepted"], rows["a"]["coverage"]) == (3, 1.0)
    assert (rows["b"]["accepted"], rows["b"]["too_fast"], rows["b"]["in_progress"], rows["b"]["coverage"]) == (1, 1, 1, 0.5)
    assert (rows["c"]["accepted"], rows["c"]["abandoned"]) == (1, 1)
    assert p["ratings"] == {"done": 4, "wanted": 6, "fraction": round(4 / 6, 4)}
    assert p["items_complete"] == 1


def test_progress_page_renders_bars_and_polls(rc, study):
    work(study, "r1", "completed", [("a", "accepted", "rating")])
    html = rc.get(reverse("rating:progress", args=["prog"])).content.decode()
    assert 'id="overall-bar"' in html and 'aria-valuenow="17"' in html  # 1 of 6 ratings
    assert 'tr data-item="a"' in html and 'style="width:50%"' in html
    assert "/studies/prog/progress.json" in html and "setTimeout(poll" in html


def test_empty_progress(rc, make_study):
    make_study(slug="nothing")
    p = rc.get(reverse("rating:progress_json", args=["nothing"])).json()
    assert p["ratings"] == {"done": 0, "wanted": 0, "fraction": 0.0} and p["items"] == []
    assert rc.get(reverse("rating:progress", args=["nothing"])).status_code == 200
