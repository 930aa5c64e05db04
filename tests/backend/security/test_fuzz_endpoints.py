"""Fuzzing through the HTTP endpoints that take user input: the import preview, the
rater start page (provider ids), and the task submission (ranking text and playback events). Whatever is
sent, the answer is a page or a refusal (never a 500) and a refusal stores nothing."""

import pytest
from django.core.files.uploadedfile import SimpleUploadedFile
from django.urls import reverse
from hypothesis import example, given, settings
from hypothesis import strategies as st

from backend.raters import clock
from backend.raters.models import Task
from tests.backend.raters.helpers import join, next_task
from tests.backend.security.test_fuzz_parsers import JSONISH, MOTION_BYTES, RANKINGISH, csv_tables, zips
from tests.backend.studies.helpers import snapshot
from tests.fixtures.studies import live_study

pytestmark = [pytest.mark.django_db]
# A request is heavier than a parser call: half the profile's examples (30 in CI, 1000 with the fuzz profile).
HALF = settings(max_examples=max(10, settings.default.max_examples // 2))


@pytest.fixture(autouse=True)
def _no_limits(settings):
    settings.RATE_LIMITS_ENABLED = False  # these tests send many requests on purpose; limits are tested apart


@pytest.fixture(autouse=True)
def _clock():
    clock.reset()
    yield
    clock.reset()


UPLOAD_NAMES = st.sampled_from(["captions.csv", "items.json", "000021.npy", "bundle.zip", "notes.txt", "x", ".csv"])


def _csv_bytes(table):
    return table[1].encode("utf-8")


# (Function-scoped fixtures are made once per test, shared by its examples: that is what these tests want.)

@pytest.fixture(params=["caption_ranking", "motion_ranking"])
def draft(make_study, request):
    return make_study(slug="fz", kind=request.param)


@HALF
@given(UPLOAD_NAMES, MOTION_BYTES | zips() | csv_tables().map(_csv_bytes) | st.binary(max_size=300))
def test_import_preview_answers_any_file(rc, draft, name, data):
    before = snapshot()
    r = rc.post(reverse("studies:import", args=[draft.slug]), {"file": SimpleUploadedFile(name, data)})
    assert r.status_code in (200, 400), r.status_code
    assert snapshot() == before  # a preview stores nothing, good or bad


PARAM_NAMES = st.sampled_from(["PROLIFIC_PID", "STUDY_ID", "SESSION_ID", "workerId", "assignmentId", "hitId",
                               "turkSubmitTo", "invite", "preview", "x"])
PARAM_VALUES = st.text(max_size=120) | st.sampled_from(["ASSIGNMENT_ID_NOT_AVAILABLE", "https://www.mturk.com",
                                                       "http://evil.example", "https://www.mturk.com.evil.example",
                                                       "javascript:alert(1)", "A" * 101, "ok_id-1"])


@pytest.fixture
def provider_studies(db):
    return [live_study(slug="in", invite_token="tok"), live_study(slug="pro", provider="prolific", completion_code="C1"),
            live_study(slug="mt", provider="mturk")]


@HALF
@given(st.dictionaries(PARAM_NAMES, PARAM_VALUES, max_size=5), st.sampled_from(["in", "pro", "mt"]))
@example(params={"PROLIFIC_PID": "", "invite": "\x80"}, slug="in")  # found by this test: a non-ASCII invite gave a 500
def test_rater_start_answers_any_external_ids(client, provider_studies, params, slug):
    params = {k: v.replace("\x00", "") for k, v in params.items()}  # the test client cannot send NUL in a URL
    r = client.get(f"/r/{slug}/", params)
    assert r.status_code in (200, 302, 400, 403), r.status_code
    client.cookies.clear()


@pytest.fixture
def task(client, db):
    study = live_study(slug="sub", min_seconds=1, n_items=3)
    join(client, study)
    return next_task(client, study)


@HALF
@given(RANKINGISH | st.none(), st.none() | st.text(max_size=200) | JSONISH.map(str) | st.binary(max_size=50).map(repr))
def test_submission_answers_any_ranking_and_events(client, task, ranking, events):
    clock.advance(5)
    data = {} if ranking is None else {"ranking": ranking.replace("\x00", "")}
    if events is not None:
        data["events"] = events.replace("\x00", "")
    r = client.post(f"/r/{task.assignment.study.slug}/task/{task.pk}/", data)
    assert r.status_code in (200, 302, 400, 409, 410), r.status_code
    # Whatever was sent, a task holds at most one ranking, and only a permutation.
    for t in Task.objects.filter(assignment=task.assignment).exclude(ranking=None):
        assert sorted(t.ranking) == list(range(len(t.shown_order)))
