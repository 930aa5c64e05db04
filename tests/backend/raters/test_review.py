"""Researcher review: approve, reject with a reason, return; rejected work is re-queued; the admin."""
import pytest
from django.test import Client

from backend.raters import pool, qualification
from backend.raters.models import Assignment, Task
from tests.fixtures import accounts
from tests.fixtures.studies import SYSTEM_NAMES, live_study

from .helpers import answer, join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

REASON = "ranked every item in the same order regardless of content"


@pytest.fixture
def done_study():
    """Two items, one rating each, both done by one rater."""
    study = live_study(n_items=2, ratings_per_item=1, items_per_assignment=2)
    rater = Client()
    join(rater, study)
    while (t := next_task(rater, study)) is not None:
        answer(rater, t)
    return study


def test_review_pages_are_staff_only(client, done_study):
    a = Assignment.objects.get()
    for url in ("/studies/s1/work/", f"/studies/s1/work/{a.pk}/"):
        response = client.get(url)
        assert response.status_code == 302 and "/accounts/login/" in response["Location"]
    client.force_login(accounts.researcher("visitor", staff=False))
    assert client.get("/studies/s1/work/").status_code == 403
    assert client.post(f"/studies/s1/work/{a.pk}/review/", {"action": "approve"}).status_code == 403
    assert Assignment.objects.get().review == Assignment.Review.PENDING


def test_list_and_detail_show_the_work(rc, done_study):
    a = Assignment.objects.get()
    page = rc.get("/studies/s1/work/").content.decode()
    assert f'href="/studies/s1/work/{a.pk}/"' in page and "Completed" in page
    detail = rc.get(f"/studies/s1/work/{a.pk}/").content.decode()
    assert "item0" in detail and "item1" in detail
    assert SYSTEM_NAMES[0] in detail  # researchers do see the systems
    assert rc.get("/studies/s1/work/?status=completed&review=pending").status_code == 200


def test_reject_needs_a_reason_and_then_requeues_the_items(rc, done_study):
    a = Assignment.objects.get()
    response = rc.post(f"/studies/s1/work/{a.pk}/review/", {"action": "reject", "reason": "bad"}, follow=True)
    assert b"at least 4 words" in response.content
    assert Task.objects.filter(status=Task.Status.ACCEPTED).count() == 2
    assert b"All places are taken" in Client().get("/r/s1/").content

    rc.post(f"/studies/s1/work/{a.pk}/review/", {"action": "reject", "reason": REASON})
    a.refresh_from_db()
    assert (a.review, a.review_reason) == (Assignment.Review.REJECTED, REASON)
    assert set(Task.objects.values_list("status", "review", "status_reason")) == {
        (Task.Status.REJECTED_BY_RESEARCHER, "rejected", REASON)}
    assert not pool.accepted_tasks(done_study).exists()
    # Both items are back in the pool.
    other = Client()
    join(other, done_study)
    assert {next_task(other, done_study).item_id} <= set(Task.objects.values_list("item_id", flat=True))
    assert qualification.approval_record(a.rater) == qualification.ApprovalRecord(approved=0, rejected=2)


def test_return_requeues_without_counting_against_the_rater(rc, done_study):
    a = Assignment.objects.get()
    rc.post(f"/studies/s1/work/{a.pk}/review/", {"action": "return"})
    a.refresh_from_db()
    assert a.review == Assignment.Review.RETURNED
    assert set(Task.objects.values_list("status", "review")) == {(Task.Status.REJECTED_BY_RESEARCHER, "returned")}
    assert qualification.approval_record(a.rater) == qualification.ApprovalRecord(approved=0, rejected=0)
    join(other := Client(), done_study)
    assert next_task(other, done_study) is not None


def test_approve_counts_for_the_record_and_overrides_a_rejection(rc, done_study):
    a = Assignment.objects.get()
    rc.post(f"/studies/s1/work/{a.pk}/review/", {"action": "reject", "reason": REASON})
    rc.post(f"/studies/s1/work/{a.pk}/review/", {"action": "approve"})
    a.refresh_from_db()
    assert a.review == Assignment.Review.APPROVED
    assert set(Task.objects.values_list("status", "review")) == {(Task.Status.ACCEPTED, "approved")}
    assert qualification.approval_record(a.rater) == qualification.ApprovalRecord(approved=2, rejected=0)


def test_per_task_review(rc, done_study):
    a = Assignment.objects.get()
    first, second = a.tasks.order_by("position")
    response = rc.post(f"/studies/s1/work/task/{first.pk}/review/", {"action": "reject", "reason": "too short"}, follow=True)
    assert b"at least 4 words" in response.content
    rc.post(f"/studies/s1/work/task/{first.pk}/review/", {"action": "reject", "reason": REASON})
    rc.post(f"/studies/s1/work/task/{second.pk}/review/", {"action": "approve"})
    first.refresh_from_db()
    second.refresh_from_db()
    assert (first.status, first.review) == (Task.Status.REJECTED_BY_RESEARCHER, "rejected")
    assert (second.status, second.review) == (Task.Status.ACCEPTED, "approved")
    assert list(pool.accepted_tasks(done_study)) == [second]
    # The rejected task's item goes to the next rater.
    join(other := Client(), done_study)
    assert next_task(other, done_study).item_id == first.item_id
    assert rc.post(f"/studies/s1/work/task/{first.pk}/review/", {"action": "dance"}, follow=True).status_code == 200
    assert Task.objects.get(pk=first.pk).status == Task.Status.REJECTED_BY_RESEARCHER


def test_foreign_ids_are_404(rc, done_study):
    live_study(slug="s2")
    a = Assignment.objects.get()
    assert rc.get(f"/studies/s2/work/{a.pk}/").status_code == 404
    assert rc.post(f"/studies/s2/work/{a.pk}/review/", {"action": "approve"}).status_code == 404
    assert rc.post("/studies/s1/work/task/999999/review/", {"action": "approve"}).status_code == 404


def test_admin_pages_for_raters_and_their_work(done_study):
    admin = accounts.researcher("admin")
    admin.is_superuser = True
    admin.save()
    c = Client()
    c.force_login(admin)
    a = Assignment.objects.get()
    for url in ("/admin/raters/rater/", "/admin/raters/assignment/", "/admin/raters/task/", "/admin/raters/qualification/",
                f"/admin/raters/assignment/{a.pk}/change/", f"/admin/raters/rater/{a.rater_id}/change/",
                f"/admin/raters/task/{a.tasks.first().pk}/change/"):
        assert c.get(url).status_code == 200, url
    c.post("/admin/raters/assignment/", {"action": "approve", "_selected_action": [a.pk]})
    assert Assignment.objects.get().review == Assignment.Review.APPROVED
