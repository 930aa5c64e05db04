"""The rater flow through HTTP: consent, task pages, and every server-side rule of issue 2 point 5.

Longer than ~400 lines on purpose: one test per server-side rule, all driving the same HTTP flow.
"""
import json
import re
from types import SimpleNamespace

import pytest
from django.test import Client

from backend.raters import clock, pool, submission
from backend.raters.models import Assignment, Rater, Task
from backend.studies import playback_rules
from backend.studies.models import Study, System
from backend.studies.playback_rules import MAX_EVENT_LOG, MAX_EVENTS_BYTES
from tests.fixtures.studies import SYSTEM_NAMES, live_study

from .helpers import answer, gt_first, join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


def stored():
    """Everything a submission could have written."""
    return list(Task.objects.order_by("pk").values_list("pk", "status", "ranking", "submitted_at", "events", "first_served_at"))


# ---------------------------------------------------------------- start, rules, consent

def test_rules_are_shown_before_the_rater_starts(client):
    live_study(attention_check_rate=0.2, require_full_playback=True, requires_qualification=True, gold=2, quiz_size=2)
    html = client.get("/r/s1/").content.decode()
    consent_at = html.index('name="consent"')
    for rule in ("At least 20 seconds per task", "Reloading the page does not restart the timer", "Attention checks",
                 "After 2 failed checks the study ends", "Play every motion to the end", "Qualification",
                 "ranking the reference first in at least 2 of 2", "Time limit"):
        assert rule in html and html.index(rule) < consent_at, rule
    assert not Rater.objects.exists() and not Assignment.objects.exists()  # a visit alone stores nothing


def test_decline_consent_ends_with_the_no_consent_code(client):
    live_study(code_no_consent="NOCONSENT1")
    response = join(client, Study.objects.get(), consent="decline")
    assert response["Location"] == "/r/s1/done/"
    a = Assignment.objects.get()
    assert a.status == Assignment.Status.NO_CONSENT and a.consented_at is None
    page = client.get("/r/s1/done/").content.decode()
    assert "chose not to take part" in page and "NOCONSENT1" in page
    assert not Task.objects.exists()
    assert client.get("/r/s1/next/")["Location"] == "/r/s1/done/"  # no way into tasks afterwards


def test_unknown_study_and_unpublished_study(client):
    assert client.get("/r/nope/").status_code == 404
    live_study(status=Study.Status.DRAFT)
    response = client.get("/r/s1/")
    assert response.status_code == 403 and b"not open yet" in response.content


# ---------------------------------------------------------------- the task page

def test_task_page_markup_wording_progress_and_no_system_names(client):
    study = live_study(items_per_assignment=3)
    join(client, study)
    response = client.get("/r/s1/next/")
    url = response["Location"]
    assert re.fullmatch(r"/r/s1/task/\d+/", url)
    page = client.get(url).content.decode()
    assert "Task 1 of 3" in page
    assert ("Please rank them from the MOST to the LEAST preferred, and separate them using commas. "
            "Annotations submitted within 20s will be automatically rejected. e.g. 2,1,3,4,5,0") in page
    assert 'data-ranking-form data-n="6"' in page and 'name="ranking"' in page and 'name="events"' in page
    assert [int(k) for k in re.findall(r'<li data-index="(\d+)"', page)] == list(range(6))
    assert "frontend/rater.js" in page and 'type="module"' in page
    clip = Task.objects.get().item.motion
    assert (f'<div class="motion-player" data-clip-url="/clips/{clip.uid}.mclip" data-skeleton="humanml3d" '
            f'data-fps="20" data-preview="none"><noscript>') in page  # no video URL until one is rendered
    for name in SYSTEM_NAMES:
        assert name not in page and name not in url
    task = Task.objects.get()
    texts = [c.text for c in task.candidates_in_order()]
    positions = [page.index(t) for t in texts]
    assert positions == sorted(positions)  # shown in the task's order, numbered 0…N-1


def test_motion_ranking_page_has_a_synchronised_grid_labelled_by_index(client):
    study = live_study(kind=Study.Kind.MOTION_RANKING, n_candidates=4)
    join(client, study)
    page = client.get(client.get("/r/s1/next/")["Location"]).content.decode()
    assert "<div class=\"motion-grid\" data-sync>" in page
    assert re.findall(r'data-label="(\d+)"', page) == ["0", "1", "2", "3"]
    assert "e.g. 2,1,3,0" in page and 'data-n="4"' in page
    assert "a person" in page  # the description
    for name in SYSTEM_NAMES:
        assert name not in page


# ---------------------------------------------------------------- rankings

@pytest.mark.parametrize("ranking, message", [
    ("2,1,3,3,5,0", "3 is listed twice"),
    ("2,1,3,4,0", "5 is missing"),
    ("2,1,3,4,5,7", "7 is not one of 0–5"),
    ("2,1,three,4,5,0", "&#x27;three&#x27; is not a number"),
    ("", "Please enter your ranking"),
    ("0," * 20000, "characters long"),
])
def test_malformed_ranking_is_refused_and_nothing_is_stored(client, ranking, message):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    before = stored()
    response = answer(client, task, ranking)
    assert response.status_code == 400
    page = response.content.decode()
    assert message in page and "Your answer was not saved" in page
    assert stored() == before
    task.refresh_from_db()
    assert task.status == Task.Status.PENDING and task.ranking is None
    # The rater corrects it on the same task.
    assert answer(client, task, gt_first(task), wait=0).status_code == 302
    task.refresh_from_db()
    assert task.status == Task.Status.ACCEPTED


def test_accepted_submission_stores_ranking_as_indices_and_candidates(client):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    answer(client, task, "2, 1, 3, 4, 5, 0", events=json.dumps({"touched": True, "played": {"main": {"fraction": 1, "completed": True}}}))
    task.refresh_from_db()
    assert task.status == Task.Status.ACCEPTED
    assert task.ranking == [2, 1, 3, 4, 5, 0]
    assert task.ranked_candidates == [task.shown_order[i] for i in [2, 1, 3, 4, 5, 0]]
    assert task.events["touched"] is True and task.events["submitted_text"] == "2, 1, 3, 4, 5, 0"
    assert task.seconds_taken == pytest.approx(25, abs=1)


# ---------------------------------------------------------------- forged and foreign tasks, double submits

def test_forged_task_id_is_404_and_stores_nothing(client):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    before = stored()
    for method in (client.get, client.post):
        response = method(f"/r/s1/task/{task.pk + 999}/", {"ranking": "0,1,2,3,4,5"})
        assert response.status_code == 404 and b"No such task" in response.content
    assert client.post("/r/s1/task/abc/", {"ranking": "0,1,2,3,4,5"}).status_code == 404
    other = live_study(slug="s2")
    assert client.post(f"/r/{other.slug}/task/{task.pk}/", {"ranking": "0,1,2,3,4,5"}).status_code == 404
    assert stored() == before


def test_another_raters_task_is_403_and_stores_nothing(client):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    intruder = Client()
    join(intruder, study)
    before = stored()
    for c in (intruder, Client()):  # another rater, and someone with no session at all
        for response in (c.get(f"/r/s1/task/{task.pk}/"), c.post(f"/r/s1/task/{task.pk}/", {"ranking": "0,1,2,3,4,5"})):
            assert response.status_code == 403
            assert b"belongs to another rater" in response.content
    assert stored() == before


def test_double_submission_is_counted_once(client):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    assert answer(client, task, "0,1,2,3,4,5").status_code == 302
    task.refresh_from_db()
    first = (task.status, task.ranking, task.submitted_at)
    second = answer(client, task, "5,4,3,2,1,0")
    assert second.status_code == 302
    task.refresh_from_db()
    assert (task.status, task.ranking, task.submitted_at) == first
    assert Task.objects.filter(status=Task.Status.ACCEPTED).count() == 1
    # Another submit of the same task while the engine sees it pending: the conditional update counts it once.
    stale = Task.objects.get(pk=task.pk)
    stale.status = Task.Status.PENDING
    assert submission.submit(stale, "5,4,3,2,1,0", "").kind == "duplicate"


# ---------------------------------------------------------------- the 20-second rule

def test_reload_keeps_first_served_at(client):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    first = Task.objects.get(pk=task.pk).first_served_at
    assert first is not None
    clock.advance(15)
    client.get(f"/r/s1/task/{task.pk}/")
    client.get("/r/s1/next/")
    assert Task.objects.get(pk=task.pk).first_served_at == first
    # 15 s + 10 s = 25 s since it was first served: accepted, although the last reload was 10 s ago.
    answer(client, task, wait=10)
    assert Task.objects.get(pk=task.pk).status == Task.Status.ACCEPTED


def test_too_fast_is_stored_rejected_told_and_the_item_returns_to_the_pool(client):
    study = live_study(n_items=2, ratings_per_item=1, items_per_assignment=2)
    join(client, study)
    task = next_task(client, study)
    response = answer(client, task, "0,1,2,3,4,5", wait=7)
    assert response.status_code == 302
    task.refresh_from_db()
    assert task.status == Task.Status.REJECTED_TOO_FAST and task.ranking == [0, 1, 2, 3, 4, 5]
    assert "7 s" in task.status_reason
    assert not pool.accepted_tasks(study).exists()  # excluded from results
    # Told why on the next page, and moved on to another item.
    follow = client.get(response["Location"], follow=True)
    page = follow.content.decode()
    assert "7 seconds after the task was first shown, sooner than the 20 seconds" in page
    second = Task.objects.exclude(pk=task.pk).get()
    assert second.item_id != task.item_id and "Task 2 of 2" in page
    # The rejected item is back in the pool: another rater gets it.
    other = Client()
    join(other, study)
    assert next_task(other, study).item_id == task.item_id
    # The first rater finishes without ever seeing that item again.
    answer(client, second)
    assert next_task(client, study) is None
    assert Task.objects.filter(assignment__rater=task.assignment.rater, item=task.item).count() == 1
    done = client.get("/r/s1/done/").content.decode()
    assert "1 answer came sooner than 20 seconds" in done


def test_first_served_is_set_by_the_server_not_the_post(client):
    """A POST for a task that was never served counts from zero: too fast."""
    study = live_study()
    join(client, study)
    url = client.get("/r/s1/next/")["Location"]
    clock.advance(60)
    client.post(url, {"ranking": "0,1,2,3,4,5"})
    assert Task.objects.get(pk=int(url.rstrip("/").split("/")[-1])).status == Task.Status.REJECTED_TOO_FAST


# ---------------------------------------------------------------- distinct raters, pool, counterbalancing

def test_each_item_gets_exactly_k_distinct_raters(client):
    study = live_study(n_items=3, ratings_per_item=2, items_per_assignment=2)
    clients = [Client() for _ in range(4)]
    for c in clients:
        join(c, study)
        while (t := next_task(c, study)) is not None:
            answer(c, t)
    per_item = {}
    for t in Task.objects.filter(status=Task.Status.ACCEPTED):
        per_item.setdefault(t.item_id, []).append(t.assignment.rater_id)
    assert sorted(len(r) for r in per_item.values()) == [2, 2, 2]
    assert all(len(set(r)) == len(r) for r in per_item.values())
    # Six slots for four raters of two items each: the last rater got what was left.
    assert Task.objects.count() == 6
    late = Client()
    response = late.get("/r/s1/")
    assert b"All places are taken" in response.content


def test_counterbalancing_gives_rater_k_cyclic_shift_k(client):
    study = live_study(n_items=1, ratings_per_item=6, items_per_assignment=1)
    base = pool.base_order(study.items.get(), study.seed)
    tasks = []
    for _ in range(6):
        c = Client()
        join(c, study)
        tasks.append(next_task(c, study))
        answer(c, tasks[-1])
    assert [t.shift for t in tasks] == [0, 1, 2, 3, 4, 5]
    assert [t.shown_order for t in tasks] == [base[k:] + base[:k] for k in range(6)]
    # A Latin square: every candidate appears once at every display position.
    for position in range(6):
        assert sorted(t.shown_order[position] for t in tasks) == sorted(base)
    # Not the id order: the base order is a seeded shuffle (the same seed gives the same order).
    assert base == pool.base_order(study.items.get(), study.seed)


def test_a_freed_slot_is_refilled_with_its_shift(client):
    study = live_study(n_items=1, ratings_per_item=3, items_per_assignment=1)
    raters = [Client() for _ in range(4)]
    tasks = []
    for c in raters[:3]:
        join(c, study)
        tasks.append(next_task(c, study))
    assert [t.shift for t in tasks] == [0, 1, 2]
    answer(raters[1], tasks[1], wait=1)  # too fast: the slot with shift 1 is free again
    answer(raters[0], tasks[0])
    answer(raters[2], tasks[2])
    join(raters[3], study)
    assert next_task(raters[3], study).shift == 1


# ---------------------------------------------------------------- expiry

def test_abandoned_task_expires_and_returns_to_the_pool(client):
    study = live_study(n_items=1, ratings_per_item=1, assignment_timeout_minutes=30)
    join(client, study)
    task = next_task(client, study)
    other = Client()
    assert b"All places are taken" in other.get("/r/s1/").content
    clock.advance(31 * 60)
    # Lazily, on the next request: the slot is free again.
    join(other, study)
    task.refresh_from_db()
    assert task.status == Task.Status.ABANDONED
    assert next_task(other, study).item_id == task.item_id
    # The first rater's late answer stores nothing and they are told.
    response = client.post(f"/r/s1/task/{task.pk}/", {"ranking": "0,1,2,3,4,5"}, follow=True)
    assert b"expired and went to another rater" in response.content
    task.refresh_from_db()
    assert task.ranking is None


def test_expire_tasks_management_command(client):
    from io import StringIO

    from django.core.management import call_command

    study = live_study(assignment_timeout_minutes=10)
    join(client, study)
    task = next_task(client, study)
    out = StringIO()
    call_command("expire_tasks", stdout=out)
    assert "0 tasks expired" in out.getvalue()
    clock.advance(11 * 60)
    call_command("expire_tasks", "--study", "s1", stdout=out)
    assert "1 task expired" in out.getvalue()
    assert Task.objects.get(pk=task.pk).status == Task.Status.ABANDONED


# ---------------------------------------------------------------- events and the full-playback rule

def test_full_playback_is_required_before_submit(client):
    study = live_study(kind=Study.Kind.MOTION_RANKING, n_candidates=3, require_full_playback=True)
    join(client, study)
    task = next_task(client, study)
    before = stored()
    half = {"played": {"0": {"fraction": 1, "completed": True}, "1": {"fraction": 0.4, "completed": False}}}
    for events in (json.dumps(half), "", "{broken"):
        response = answer(client, task, "0,1,2", events=events)
        assert response.status_code == 400
        assert b"play every motion through to the end" in response.content and b"motion 2" in response.content
        assert stored() == before
    full = {"played": {k: {"fraction": 1, "completed": True} for k in "012"}}
    assert answer(client, task, "0,1,2", events=json.dumps(full), wait=0).status_code == 302
    assert Task.objects.get(pk=task.pk).status == Task.Status.ACCEPTED


def test_full_playback_of_the_one_motion_in_caption_ranking(client):
    study = live_study(require_full_playback=True)
    join(client, study)
    task = next_task(client, study)
    response = answer(client, task, "0,1,2,3,4,5", events=json.dumps({"played": {"main": {"fraction": 0.5, "completed": True}}}))
    assert response.status_code == 400 and b"watch the motion through to the end" in response.content
    assert Task.objects.get(pk=task.pk).submitted_at is None
    ok = json.dumps({"played": {"main": {"fraction": 1.0, "completed": True}}})
    assert answer(client, task, "0,1,2,3,4,5", events=ok, wait=0).status_code == 302


@pytest.mark.parametrize("raw, expected", [
    ("{not json", {"invalid": "not JSON"}),
    ("[1, 2]", {"invalid": "not a JSON object"}),
    ('{"touched": NaN}', {"invalid": "not JSON"}),
    ('{"input": "a\\u0000b"}', {"invalid": "contains NUL"}),
    ("x" * 300_000, {"invalid": "too large"}),
    ("", {"received": False}),
])
def test_invalid_events_are_tolerated_and_recorded_as_such(client, raw, expected):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    assert answer(client, task, "0,1,2,3,4,5", events=raw).status_code == 302
    task.refresh_from_db()
    assert task.status == Task.Status.ACCEPTED
    assert expected.items() <= task.events.items()


def test_event_log_is_capped(client):
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    events = {"touched": True, "log": [{"t": i, "type": "play"} for i in range(1000)], "junk": "dropped"}
    assert len(json.dumps(events)) < MAX_EVENTS_BYTES  # more entries than kept, within the size limit
    answer(client, task, "0,1,2,3,4,5", events=json.dumps(events))
    task.refresh_from_db()
    assert len(json.dumps(task.events)) <= MAX_EVENTS_BYTES
    assert "junk" not in task.events and task.events["touched"] is True and task.events["log_truncated"]
    assert len(task.events["log"]) == MAX_EVENT_LOG


def test_oversized_event_record_is_stored_as_such_and_parsed_once(client, monkeypatch):
    """One parse, one limit: a record over MAX_EVENTS_BYTES is not parsed; the ranking still counts."""
    study = live_study()
    join(client, study)
    task = next_task(client, study)
    calls = []
    counting = SimpleNamespace(loads=lambda *a, **k: calls.append(1) or json.loads(*a, **k), dumps=json.dumps)
    monkeypatch.setattr(playback_rules, "json", counting)
    answer(client, task, "0,1,2,3,4,5", events=json.dumps({"touched": True}))
    assert len(calls) == 1  # parsed once per submission
    task = next_task(client, study)
    answer(client, task, "0,1,2,3,4,5", events=json.dumps({"log": ["x" * 100] * 700}))
    task.refresh_from_db()
    assert task.status == Task.Status.ACCEPTED and task.events["invalid"] == "too large"


# ---------------------------------------------------------------- completion

def test_completion_page_shows_the_code(client):
    study = live_study(n_items=2, items_per_assignment=2, completion_code="DONE-42")
    join(client, study)
    while (t := next_task(client, study)) is not None:
        answer(client, t)
    page = client.get("/r/s1/done/").content.decode()
    assert "Thank you!" in page and "DONE-42" in page
    a = Assignment.objects.get()
    assert a.status == Assignment.Status.COMPLETED and a.completion_code == "DONE-42" and a.completed_at
    # Coming back to the link later lands on the completion page again.
    assert client.get("/r/s1/")["Location"] == "/r/s1/done/"


def test_inhouse_study_without_a_code_gives_each_assignment_its_own(client):
    study = live_study(n_items=2, items_per_assignment=1, ratings_per_item=2)
    codes = []
    for _ in range(2):
        c = Client()
        join(c, study)
        answer(c, next_task(c, study))
        next_task(c, study)
        codes.append(Assignment.objects.order_by("-pk").first().completion_code)
    assert all(re.fullmatch(r"[0-9A-F]{8}", code) for code in codes) and codes[0] != codes[1]


def test_closing_the_study_ends_assignments_at_the_next_task(client):
    study = live_study(items_per_assignment=3)
    join(client, study)
    answer(client, next_task(client, study))  # its answer handed out the next task, as opening it would
    Study.objects.filter(pk=study.pk).update(status=Study.Status.CLOSED)
    handed = next_task(client, study)
    assert handed is not None and handed.status == Task.Status.PENDING
    answer(client, handed, "bad")  # refused: nothing stored; the rater leaves it
    Task.objects.filter(pk=handed.pk).update(status=Task.Status.ABANDONED)
    assert next_task(client, study) is None
    assert Assignment.objects.get().status == Assignment.Status.COMPLETED
    assert Task.objects.filter(status=Task.Status.ACCEPTED).count() == 1
    assert System.objects.filter(kind=System.Kind.ATTENTION).count() == 0
