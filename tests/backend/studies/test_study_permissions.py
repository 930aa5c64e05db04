"""Researcher pages are for logged-in staff: anonymous visitors go to the login page, others get 403."""
import pytest
from django.urls import reverse

from tests.fixtures import accounts

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

PAGES = ["studies:detail", "studies:edit", "studies:import", "rating:progress"]


@pytest.fixture
def study(make_study):
    return make_study(slug="walks")


def test_anonymous_is_sent_to_login(client, study):
    for url in [reverse("studies:list"), reverse("studies:create")] + [reverse(p, args=["walks"]) for p in PAGES]:
        r = client.get(url)
        assert r.status_code == 302, url
        assert r["Location"].startswith("/accounts/login/?next="), url


def test_login_page_renders_and_logs_a_researcher_in(client, researcher):
    r = client.get("/accounts/login/?next=/studies/")
    assert r.status_code == 200 and b"Researcher log-in" in r.content
    r = client.post("/accounts/login/", {"username": accounts.RESEARCHER, "password": accounts.RESEARCHER_PASSWORD,
                                         "next": "/studies/"})
    assert r.status_code == 302 and r["Location"] == "/studies/"
    assert client.get("/studies/").status_code == 200


def test_non_staff_gets_403(client, django_user_model, study):
    client.force_login(django_user_model.objects.create_user("rater", password="x"))
    for url in [reverse("studies:list"), reverse("studies:create")] + [reverse(p, args=["walks"]) for p in PAGES]:
        assert client.get(url).status_code == 403, url
    for action in ["rating:publish", "studies:close", "studies:import_confirm"]:
        assert client.post(reverse(action, args=["walks"])).status_code == 403, action
    study.refresh_from_db()
    assert study.status == "draft"


def test_progress_json_refuses_with_json(client, django_user_model, study):
    url = reverse("rating:progress_json", args=["walks"])
    r = client.get(url)
    assert r.status_code == 401 and r.json() == {"error": "login required"}
    client.force_login(django_user_model.objects.create_user("rater", password="x"))
    r = client.get(url)
    assert r.status_code == 403 and r.json() == {"error": "researchers only"}


def test_inactive_staff_is_refused(client, django_user_model, study):
    user = django_user_model.objects.create_user("old", password="x", is_staff=True, is_active=False)
    client.force_login(user)
    r = client.get(reverse("studies:list"))
    assert r.status_code in (302, 403)


def test_actions_need_post(rc, study):
    # GET on Publish is the summary to confirm: it changes nothing.
    assert rc.get(reverse("rating:publish", args=["walks"])).status_code == 200
    study.refresh_from_db()
    assert study.status == "draft"
    assert rc.get(reverse("studies:close", args=["walks"])).status_code == 405


def test_publish_needs_csrf(client, researcher, study):
    from django.test import Client

    c = Client(enforce_csrf_checks=True)
    c.force_login(researcher)
    assert c.post(reverse("rating:publish", args=["walks"])).status_code == 403
    study.refresh_from_db()
    assert study.status == "draft"


def test_unknown_study_is_404(rc):
    assert rc.get(reverse("studies:detail", args=["nope"])).status_code == 404
