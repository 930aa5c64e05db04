"""Ownership and sharing through every URL: the URL patterns are enumerated from the resolver, so a new
researcher page that forgets the access module fails `test_every_url_is_classified`, and every study URL is
tried by an outsider (404, nothing changes) with the owner as the positive control (the same request works
for them, and changes the database where it should). Every caller and study status against every URL, with
the expected answers in one table, is test_url_table.py."""
import re

import pytest
from django.urls import URLPattern, URLResolver, get_resolver, reverse

from backend.studies.access import EDIT, OWN, VIEW
from backend.studies.models import StudyShare
from tests.backend.security.helpers import fingerprint, make_victim
from tests.fixtures import accounts

pytestmark = [pytest.mark.django_db]

# URLs anyone may open, with the reason. Everything else must carry the access module's decorator.
PUBLIC = {
    "home": "redirects to the study list, which is guarded",
    "login": "the log-in page (rate-limited)",
    "logout": "logging out",
    "raters:*": "the crowd raters' flow: the study slug is the public link; guarded by the rater checks "
                "(its preview pages use the access module)",
    "demo:*": "the public visitor demo (rate-limited), no study data",
    "docs": "the public documentation pages",
    "doc": "the public documentation pages",
    "health": "service health (queues, workers); file paths only for researchers, no study data",
    "health_json": "the same as JSON",
}

# Views that reach a study through another object (access.object_view): the object of the victim study.
OBJECT_URLS = {
    "generation:job_json": lambda v: {"uid": v.job.uid},
    "generation:job_retry": lambda v: {"uid": v.job.uid},
}

# Values for the URL parameters other than the study slug (built from the victim study).
EXTRA = {
    "review:assignment": lambda v: {"pk": v.assignment.pk},
    "review:review_assignment": lambda v: {"pk": v.assignment.pk},
    "review:review_task": lambda v: {"pk": v.task.pk},
    "results:figure": lambda v: {"name": "mean_rank", "fmt": "svg"},
    "results:export": lambda v: {"name": "rankings.csv"},
    "studies:import_problems": lambda v: {"token": "t0ken"},  # the owner's answer: 410 (no such list)
    "raters:preview_task": lambda v: {"n": 0},
}

# What an attacker would post (the owner's identical request must change the database: the data is real).
POST_DATA = {
    "studies:edit": lambda v: {**v.form_data, "title": "Hijacked"},
    "studies:sharing": lambda v: {"username": v.outsider.username, "role": "editor"},
    "results:metrics_delete": lambda v: {"metric": "FID"},
    "review:review_assignment": lambda v: {"action": "reject", "reason": "not good enough for this study, sorry"},
    "review:review_task": lambda v: {"action": "reject", "reason": "not good enough for this study, sorry"},
}
MUST_CHANGE = set(POST_DATA)


def _walk(patterns, prefix="", ns=None):
    for p in patterns:
        if isinstance(p, URLResolver):
            if p.namespace == "admin":
                continue  # the admin is tested through its registry (test_admin_access.py)
            inner = p.namespace if ns is None else (f"{ns}:{p.namespace}" if p.namespace else ns)
            yield from _walk(p.url_patterns, prefix + str(p.pattern), inner)
        elif isinstance(p, URLPattern):
            yield prefix + str(p.pattern), (f"{ns}:{p.name}" if ns else p.name), p.callback


def all_urls():
    return list(_walk(get_resolver().url_patterns))


def object_urls():
    return [name for _, name, cb in all_urls() if getattr(cb, "access_level", None) == "object"]


def test_every_object_url_has_a_sample_object():
    assert set(object_urls()) == set(OBJECT_URLS), "add the object of the victim study to OBJECT_URLS"


@pytest.mark.parametrize("name", object_urls())
def test_an_outsider_cannot_reach_a_study_through_its_objects(client, victim, name):
    url = reverse(name, kwargs=OBJECT_URLS[name](victim))
    client.force_login(victim.outsider)
    before = fingerprint()
    answers = {m: getattr(client, m)(url).status_code for m in ("get", "post")}
    assert set(answers.values()) <= {404, 405} and 404 in answers.values(), f"{name}: outsider got {answers}"
    assert fingerprint() == before
    StudyShare.objects.create(study=victim.study, user=victim.outsider, role="viewer")
    if name == "generation:job_retry":  # retrying changes the study: a viewer is refused
        assert client.post(url).status_code == 403
    client.force_login(victim.owner)
    answers = {m: getattr(client, m)(url).status_code for m in ("get", "post")}
    assert any(s not in (403, 404, 405) for s in answers.values()), f"{name}: owner got {answers}"


def _public(name):
    return name in PUBLIC or (name and f"{name.split(':')[0]}:*" in PUBLIC)


def study_urls():
    return [(route, name, cb.access_level) for route, name, cb in all_urls()
            if getattr(cb, "access_level", None) in (VIEW, EDIT, OWN)]


def test_every_url_is_classified():
    """Each URL is public (listed above, with a reason) or guarded by backend/studies/access.py."""
    unguarded = [f"{route} ({name})" for route, name, cb in all_urls()
                 if not _public(name) and not getattr(cb, "access_level", None)]
    assert not unguarded, "researcher URLs without the access module's decorator: " + ", ".join(unguarded)


def test_every_study_url_names_its_study_by_slug_and_has_sample_values():
    urls = study_urls()
    assert len(urls) >= 20  # the enumeration really found the researcher pages
    for route, name, _ in urls:
        params = set(re.findall(r"<(?:\w+:)?(\w+)>", route))
        assert "slug" in params, f"{name}: a study URL must name the study by <slug>"
        missing = params - {"slug"} - set(EXTRA.get(name, lambda v: {})(_Dummy()))
        assert not missing, f"{name}: add sample values for {missing} to EXTRA"


class _Dummy:
    assignment = task = type("X", (), {"pk": 1})()


def _request(client, name, victim, method):
    kwargs = {"slug": victim.study.slug, **EXTRA.get(name, lambda v: {})(victim)}
    url = reverse(name, kwargs=kwargs)
    if method == "get":
        return client.get(url)
    return client.post(url, POST_DATA.get(name, lambda v: {})(victim))


def _answers(client, name, victim):
    """Status of GET and POST (one of them may be 405: the view takes the other)."""
    return {m: _request(client, name, victim, m).status_code for m in ("get", "post")}


@pytest.fixture
def victim(client):
    return make_victim()


@pytest.mark.parametrize("name", [n for _, n, _ in study_urls()])
def test_an_outsider_cannot_open_or_change_any_study_url(client, victim, name):
    client.force_login(victim.outsider)
    before = fingerprint()
    for method in ("get", "post"):
        r = _request(client, name, victim, method)
        assert r.status_code in (404, 405), f"{method.upper()} {name} gave {r.status_code} to an outsider"
        assert victim.study.title.encode() not in r.content
    assert fingerprint() == before, f"{name} changed the database for an outsider"
    # The same request works for the owner: the 404 was the access check, not a bad sample.
    client.force_login(victim.owner)
    answers = _answers(client, name, victim)
    assert any(s not in (403, 404, 405) for s in answers.values()), f"{name}: owner got {answers}"
    if name in MUST_CHANGE:
        assert fingerprint() != before, f"{name}: the owner's identical request changed nothing"


def test_superuser_sees_every_study(client, victim):
    admin = accounts.researcher("root", superuser=True)
    client.force_login(admin)
    assert client.get(reverse("studies:detail", args=[victim.study.slug])).status_code == 200
    assert victim.study.title in client.get(reverse("studies:list")).content.decode()


def test_the_list_shows_own_and_shared_studies_only(client, victim):
    client.force_login(victim.outsider)
    assert victim.study.title not in client.get(reverse("studies:list")).content.decode()
    StudyShare.objects.create(study=victim.study, user=victim.outsider, role="viewer")
    assert victim.study.title in client.get(reverse("studies:list")).content.decode()


def test_a_new_study_belongs_to_its_creator(client):
    user = accounts.researcher("carol")
    client.force_login(user)
    r = client.post(reverse("studies:create"), {"title": "Carol's study", "kind": "caption_ranking",
                                                "candidates_per_item": 6, "ratings_per_item": 3,
                                                "items_per_assignment": 5, "min_seconds": 20,
                                                "assignment_timeout_minutes": 60, "quiz_size": 3,
                                                "quiz_pass_fraction": 1.0, "qualify_min_approval_rate": 0.95,
                                                "qualify_min_approved_tasks": 20, "attention_check_rate": 0,
                                                "max_failed_checks": 2, "provider": "inhouse", "seed": 0})
    assert r.status_code == 302, r.content[:2000]
    assert user.studies.get().title == "Carol's study"


def test_sharing_form_is_for_the_owner_and_refuses_nonsense(client, victim):
    client.force_login(victim.owner)
    page = client.get(reverse("studies:detail", args=[victim.study.slug])).content.decode()
    assert 'id="share-form"' in page and "Not shared" in page
    url = reverse("studies:sharing", args=[victim.study.slug])
    for data, why in [({"username": "nobody", "role": "viewer"}, "no researcher account"),
                      ({"username": victim.owner.username, "role": "viewer"}, "owns this study"),
                      ({"username": victim.outsider.username, "role": "admin"}, "unknown role")]:
        page = client.post(url, data, follow=True).content.decode()
        assert why in page
    assert not StudyShare.objects.exists()
    client.post(url, {"username": victim.outsider.username, "role": "viewer"})
    client.post(url, {"username": victim.outsider.username, "role": "editor"})
    assert StudyShare.objects.get().role == "editor"
    client.post(url, {"username": victim.outsider.username, "remove": "1"})
    assert not StudyShare.objects.exists()
    # Shared users see whose study it is and their role, but never the sharing form.
    StudyShare.objects.create(study=victim.study, user=victim.outsider, role="editor")
    client.force_login(victim.outsider)
    page = client.get(reverse("studies:detail", args=[victim.study.slug])).content.decode()
    assert 'id="share-form"' not in page and 'id="my-role"' in page


def test_a_viewer_sees_no_edit_buttons(client, victim):
    StudyShare.objects.create(study=victim.study, user=victim.outsider, role="viewer")
    victim.study.status = "draft"
    victim.study.save()
    client.force_login(victim.outsider)
    page = client.get(reverse("studies:detail", args=[victim.study.slug])).content.decode()
    assert "Edit settings" not in page and 'id="publish"' not in page and "Import items" not in page
    assert "Results" in page
