"""Recruitment providers (in-house invites, Prolific, MTurk-style parameters) and the staff preview."""
import pytest
from django.test import Client

from backend.raters import launch
from backend.raters.models import Assignment, Qualification, Rater, Task
from backend.studies.models import Study
from tests.fixtures import accounts
from tests.fixtures.studies import SYSTEM_NAMES, live_study

from .helpers import answer, gt_last, join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

PID = "60a1b2c3d4e5f60718293a4b"


def nothing_stored():
    return not (Rater.objects.exists() or Assignment.objects.exists() or Task.objects.exists()
                or Qualification.objects.exists())


# ---------------------------------------------------------------- in-house

def test_invite_token_is_required_once_then_kept_in_the_session(client):
    study = live_study(invite_token="tok-123")
    assert client.get("/r/s1/").status_code == 403
    wrong = client.get("/r/s1/", {"invite": "nope"})
    assert wrong.status_code == 403 and b"not valid" in wrong.content
    assert client.get("/r/s1/", {"invite": "tok-123"}).status_code == 200
    assert client.get("/r/s1/").status_code == 200  # the session remembers
    client.post("/r/s1/consent/", {"consent": "agree"})
    assert next_task(client, study) is not None
    assert Rater.objects.get().provider == "inhouse"


def test_anonymous_id_is_one_per_browser_across_studies(client):
    a, b = live_study(slug="a"), live_study(slug="b")
    join(client, a)
    join(client, b)
    assert Rater.objects.count() == 1
    assert Rater.objects.get().external_id.startswith("anon-")
    join(Client(), a)
    assert Rater.objects.count() == 2


def test_consent_without_a_session_is_refused(client):
    live_study()
    response = client.post("/r/s1/consent/", {"consent": "agree"})
    assert response.status_code == 403 and nothing_stored()


# ---------------------------------------------------------------- Prolific

def prolific_study(**fields):
    return live_study(provider=Study.Provider.PROLIFIC, completion_code="C0MPLETE", code_failed_attention="FAILCHK",
                      code_no_consent="NOCONS", **fields)


def test_prolific_needs_its_parameters(client):
    prolific_study()
    response = client.get("/r/s1/")
    assert response.status_code == 403 and b"PROLIFIC_PID" in response.content
    bad = client.get("/r/s1/", {"PROLIFIC_PID": "<script>"})
    assert bad.status_code == 400 and b"not valid" in bad.content
    assert nothing_stored()


def test_prolific_ids_are_recorded_and_completion_redirects_with_the_code(client):
    study = prolific_study(n_items=1, items_per_assignment=1)
    join(client, study, PROLIFIC_PID=PID, STUDY_ID="study-9", SESSION_ID="sess-7")
    a = Assignment.objects.get()
    assert (a.rater.provider, a.rater.external_id) == ("prolific", PID)
    assert a.external == {"STUDY_ID": "study-9", "SESSION_ID": "sess-7"}
    answer(client, next_task(client, study))
    assert next_task(client, study) is None
    page = client.get("/r/s1/done/").content.decode()
    assert "C0MPLETE" in page
    assert 'href="https://app.prolific.com/submissions/complete?cc=C0MPLETE"' in page
    assert 'http-equiv="refresh"' in page


def test_prolific_no_consent_code(client):
    prolific_study()
    join(Client(), Study.objects.get(), consent="agree", PROLIFIC_PID="someone-else")
    join(client, Study.objects.get(), consent="decline", PROLIFIC_PID=PID)
    page = client.get("/r/s1/done/").content.decode()
    assert "https://app.prolific.com/submissions/complete?cc=NOCONS" in page


def test_prolific_failed_attention_code_and_custom_redirect(client):
    study = prolific_study(n_items=8, items_per_assignment=3, attention_check_rate=0.25, max_failed_checks=1,
                           completion_redirect="https://example.org/back?code={code}&x=1")
    assert launch.prepare_launch(study) == []
    join(client, study, PROLIFIC_PID=PID)
    while (t := next_task(client, study)) is not None:
        answer(client, t, gt_last(t) if t.purpose == Task.Purpose.ATTENTION else None)
    page = client.get("/r/s1/done/").content.decode()
    assert "FAILCHK" in page and "https://example.org/back?code=FAILCHK&amp;x=1" in page


def test_a_new_pid_in_the_link_is_a_new_rater(client):
    study = prolific_study()
    join(client, study, PROLIFIC_PID=PID)
    join(client, study, PROLIFIC_PID="another-pid")
    assert Rater.objects.count() == 2 and Assignment.objects.count() == 2


# ---------------------------------------------------------------- MTurk-style parameters

def test_mturk_preview_shows_instructions_and_stores_nothing(client):
    live_study(provider=Study.Provider.MTURK_LEGACY)
    response = client.get("/r/s1/", {"assignmentId": "ASSIGNMENT_ID_NOT_AVAILABLE", "hitId": "H1"})
    page = response.content.decode()
    assert response.status_code == 200 and "Accept the HIT to start" in page and 'name="consent"' not in page
    assert "At least 20 seconds per task" in page
    assert nothing_stored()
    assert client.post("/r/s1/consent/", {"consent": "agree"}).status_code == 403  # preview kept no identity


def test_mturk_parameters_and_external_submit(client):
    study = live_study(provider=Study.Provider.MTURK_LEGACY, n_items=1, items_per_assignment=1, completion_code="MT-OK")
    join(client, study, workerId="A1B2C3", assignmentId="ASG9", hitId="HIT7", turkSubmitTo="https://workersandbox.mturk.com")
    a = Assignment.objects.get()
    assert a.rater.external_id == "A1B2C3" and a.external == {
        "assignmentId": "ASG9", "hitId": "HIT7", "turkSubmitTo": "https://workersandbox.mturk.com"}
    answer(client, next_task(client, study))
    next_task(client, study)
    page = client.get("/r/s1/done/").content.decode()
    assert 'action="https://workersandbox.mturk.com/mturk/externalSubmit"' in page
    assert 'name="assignmentId" value="ASG9"' in page and "MT-OK" in page


def test_mturk_submit_target_must_be_mturk(client):
    live_study(provider=Study.Provider.MTURK_LEGACY)
    response = client.get("/r/s1/", {"workerId": "W1", "assignmentId": "A", "turkSubmitTo": "https://evil.example"})
    assert response.status_code == 400 and nothing_stored()


# ---------------------------------------------------------------- preview as a rater

def test_staff_preview_stores_nothing(client):
    study = live_study(status=Study.Status.DRAFT, requires_qualification=True, gold=1, quiz_size=1,
                       attention_check_rate=0.2)
    launch.prepare_launch(study)
    client.force_login(accounts.researcher())
    page = client.get("/r/s1/?preview=1").content.decode()
    assert "Preview as a rater: nothing is stored" in page and "At least 20 seconds per task" in page
    assert 'href="/r/s1/preview/0/"' in page
    seen = []
    n = 0
    while True:
        response = client.get(f"/r/s1/preview/{n}/")
        if response.status_code == 302:
            assert response["Location"] == "/r/s1/done/?preview=1"
            break
        page = response.content.decode()
        assert response.status_code == 200 and "data-ranking-form" in page
        for name in SYSTEM_NAMES:
            assert name not in page
        seen.append(page)
        bad = client.post(f"/r/s1/preview/{n}/", {"ranking": "1,1"})
        assert bad.status_code == 400 and b"1 is listed twice" in bad.content
        good = client.post(f"/r/s1/preview/{n}/", {"ranking": "0,1,2,3,4,5"}, follow=True)
        assert b"is a valid ranking. Nothing was stored" in good.content
        n += 1
    assert any("qualification question" in p for p in seen) and any("attention check" in p for p in seen)
    assert b"End of the preview" in client.get("/r/s1/done/?preview=1").content
    assert nothing_stored()


def test_preview_is_for_researchers_who_may_view_the_study(client):
    """The preview shows every item, candidate, gold item and check: it asks the access module, like every
    researcher page (viewer share or better; others are told there is no such study)."""
    from backend.studies.models import StudyShare

    study = live_study(status=Study.Status.DRAFT)
    for url in ("/r/s1/?preview=1", "/r/s1/preview/0/"):
        assert client.get(url)["Location"].startswith("/accounts/login/")  # anonymous: log in first
    client.force_login(accounts.researcher("someone", staff=False))
    assert client.get("/r/s1/?preview=1").status_code == 403
    assert client.get("/r/s1/preview/0/").status_code == 403
    other = accounts.researcher("other")
    client.force_login(other)
    for url in ("/r/s1/?preview=1", "/r/s1/preview/0/"):
        response = client.get(url)
        assert response.status_code == 404 and study.title.encode() not in response.content
    assert b"End of the preview" not in client.get("/r/s1/done/?preview=1", follow=True).content
    StudyShare.objects.create(study=study, user=other, role=StudyShare.Role.VIEWER)
    assert client.get("/r/s1/?preview=1").status_code == 200
    assert client.get("/r/s1/preview/0/").status_code == 200
    assert b"End of the preview" in client.get("/r/s1/done/?preview=1").content
    assert nothing_stored()
