"""The rater pages' plain-SQL reads (backend/raters/lookups.py) build the same instances as the ORM queries
they replace, field for field, on SQLite and PostgreSQL: dates, booleans, JSON, UUIDs and empty clips
included."""
import pytest

from backend.raters import clock, lookups
from backend.raters.models import Task
from backend.studies.models import Study
from tests.fixtures.studies import live_study

from .helpers import join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


def fields(obj) -> dict:
    return {f.attname: getattr(obj, f.attname) for f in type(obj)._meta.concrete_fields}


@pytest.mark.parametrize("kind", [Study.Kind.CAPTION_RANKING, Study.Kind.MOTION_RANKING])
def test_task_and_candidates_as_the_orm_reads_them(client, kind):
    study = live_study(kind=kind, n_items=3, n_candidates=4, min_seconds=1, show_submit_countdown=True,
                       criteria=[{"key": "overall", "question": "Which?"}])
    join(client, study, PROLIFIC_PID="p1")
    task = next_task(client, study)  # served: first_served_at is set
    Task.objects.filter(pk=task.pk).update(events={"touched": True}, ranking=[0, 1, 2, 3])
    clock.advance(1)
    orm = (Task.objects.select_related("assignment__study", "assignment__rater", "item__motion").get(pk=task.pk))
    raw = lookups.task_with_study(task.pk, study.slug)
    pairs = [(raw, orm), (raw.assignment, orm.assignment), (raw.assignment.rater, orm.assignment.rater),
             (raw.assignment.study, orm.assignment.study), (raw.item, orm.item)]
    for mine, theirs in pairs:
        assert fields(mine) == fields(theirs), type(theirs).__name__
    assert (raw.item.motion is None) == (orm.item.motion is None)
    if orm.item.motion is not None:
        assert fields(raw.item.motion) == fields(orm.item.motion)
    assert raw.first_served_at.tzinfo is not None and raw.assignment.study.show_submit_countdown is True
    assert raw.work_upto == 1 and lookups.task_with_study(task.pk, "other") is None
    mine, theirs = lookups.candidates_in_order(raw), orm.candidates_in_order()
    assert [fields(c) for c in mine] == [fields(c) for c in theirs]
    assert [c.motion and fields(c.motion) for c in mine] == [c.motion and fields(c.motion) for c in theirs]


def test_study_assignment_and_the_submission_update(client):
    study = live_study(n_items=3, n_candidates=4, min_seconds=1)
    join(client, study, PROLIFIC_PID="p1")
    task = next_task(client, study)
    assert fields(lookups.study("s1")) == fields(Study.objects.get(slug="s1")) and lookups.study("nope") is None
    mine = lookups.assignment(study, "inhouse", task.assignment.rater.external_id)
    assert fields(mine) == fields(task.assignment) and fields(mine.rater) == fields(task.assignment.rater)
    assert mine.study is study and lookups.assignment(study, "inhouse", "someone else") is None
    now = clock.now()
    values = {"status": Task.Status.ACCEPTED, "status_reason": "", "ranking": None, "ranked_candidates": [3, 1],
              "answer": {"overall": {"verdict": "pick", "pick": 0}}, "submitted_at": now, "events": {"touched": True}}
    assert lookups.update_pending(task.pk, **values) == 1
    assert lookups.update_pending(task.pk, **values) == 0  # no longer pending: counted once
    stored = Task.objects.get(pk=task.pk)
    assert {k: getattr(stored, k) for k in values} == values
    assert Task.objects.filter(pk=task.pk, ranking__isnull=True).exists()  # SQL NULL, not JSON null


def test_the_hand_outs_insert(client):
    study = live_study(n_items=3, n_candidates=4, min_seconds=1)
    join(client, study, PROLIFIC_PID="p1")
    task = next_task(client, study)
    items = list(study.items.exclude(pk=task.item_id))
    values = {"assignment": task.assignment, "purpose": Task.Purpose.RATING, "position": 1, "shown_order": [4, 2, 3],
              "shift": 2}
    mine = lookups.insert_task(item_id=items[0].pk, expires_at=clock.now(), **values)
    theirs = Task.objects.create(item_id=items[1].pk, expires_at=None, **values)
    got = {t.pk: fields(t) for t in Task.objects.filter(pk__in=[mine.pk, theirs.pk])}
    assert got[mine.pk] == fields(mine) and got[theirs.pk] == fields(theirs)
    assert {k: v for k, v in got[mine.pk].items() if k not in ("id", "item_id", "expires_at")} == \
        {k: v for k, v in got[theirs.pk].items() if k not in ("id", "item_id", "expires_at")}
    assert not mine._state.adding and Task.objects.get(pk=mine.pk).status == Task.Status.PENDING


@pytest.mark.django_db(transaction=True)
def test_prepared_once_per_connection_and_errors_stay_djangos(settings):
    """PostgreSQL: the reads run as EXECUTE of a statement prepared once per connection (not again on the next
    call, again on a new connection), through Django's cursor; a connection cut under an EXECUTE is Django's
    OperationalError, which backend/dbretry.py recognises as dropped."""
    import psycopg
    from django.db import OperationalError, connection
    from django.test.utils import CaptureQueriesContext

    from backend import dbretry

    if connection.vendor != "postgresql":
        pytest.skip("prepared statements are PostgreSQL's (SQLite caches its statements itself)")
    study = live_study(n_items=2)

    def prepared() -> int:
        with connection.cursor() as cursor:
            cursor.execute("SELECT COUNT(*) FROM pg_prepared_statements WHERE name LIKE 'rater%%'")
            return cursor.fetchone()[0]

    connection.close()
    assert lookups.study(study.slug).pk == study.pk and prepared() == 1
    with CaptureQueriesContext(connection) as queries:
        assert lookups.study(study.slug).pk == study.pk and lookups.study("none") is None
    assert [q["sql"].split("(")[0] for q in queries] == ["EXECUTE rater_0"] * 2 and prepared() == 1
    settings.RATER_PREPARED_STATEMENTS = False
    with CaptureQueriesContext(connection) as queries:
        assert lookups.study(study.slug).pk == study.pk
    assert queries[0]["sql"].startswith("SELECT ")
    settings.RATER_PREPARED_STATEMENTS = True

    connection.close()  # a new connection prepares again
    assert lookups.study(study.slug).pk == study.pk and prepared() == 1
    pid = connection.connection.info.backend_pid
    params = {k: v for k, v in connection.get_connection_params().items() if k in {"dbname", "user", "host", "port",
                                                                                "password"}}
    with psycopg.connect(**params, autocommit=True) as other:
        other.execute("SELECT pg_terminate_backend(%s)", [pid])
    with pytest.raises(OperationalError) as cut:
        lookups.study(study.slug)
    assert dbretry.dropped(cut.value)
    connection.close()
    assert lookups.study(study.slug).pk == study.pk  # prepared again on the fresh connection


def test_consent_inserts_as_the_orm_creates():
    """start_assignment's plain INSERTs: the instances it returns equal the rows read back through the ORM (its
    defaults, auto_now_add, JSON); a second consent returns the first assignment, a rater known from another
    study is reused, a declined consent is finished."""
    from backend.raters import assignments, providers
    from backend.raters.models import Assignment, Rater

    study, other = live_study(n_items=2), live_study(slug="s2", n_items=2)
    ident = providers.Identity("prolific", "p9", {"STUDY_ID": "x", "SESSION_ID": "y"})
    mine = assignments.start_assignment(study, ident, consent=True)
    orm = Assignment.objects.select_related("rater").get(pk=mine.pk)
    assert fields(mine) == fields(orm) and fields(mine.rater) == fields(orm.rater)
    assert mine.status == Assignment.Status.ACTIVE and mine.external == {"STUDY_ID": "x", "SESSION_ID": "y"}
    again = assignments.start_assignment(study, ident, consent=False)
    assert again.pk == mine.pk and again.consented_at == orm.consented_at and Assignment.objects.count() == 1
    declined = assignments.start_assignment(other, ident, consent=False)
    assert declined.rater.pk == mine.rater.pk and Rater.objects.count() == 1
    assert fields(Assignment.objects.get(pk=declined.pk)) == fields(declined)
    assert declined.status == Assignment.Status.NO_CONSENT and declined.consented_at is None


def test_completion_page_counts_rules_and_finish_as_the_orm():
    """status_counts, has_merged_candidates and finish's plain UPDATE against the ORM queries they replace."""
    from django.db import DatabaseError
    from django.db.models import Count

    from backend.raters import assignments, providers
    from backend.raters.models import Assignment
    from backend.studies.models import Candidate

    study = live_study(n_items=3)
    mine = assignments.start_assignment(study, providers.Identity("prolific", "p7", {}), consent=True)
    for n, (item, status) in enumerate(zip(study.items.all(), ["accepted", "accepted", "rejected_too_fast"],
                                           strict=False)):
        Task.objects.create(assignment=mine, item=item, position=n, shown_order=[], status=status)
    orm = dict(mine.tasks.exclude(purpose=Task.Purpose.QUIZ).order_by().values_list("status").annotate(n=Count("id")))
    assert lookups.status_counts(mine.pk) == orm == {"accepted": 2, "rejected_too_fast": 1}

    def merged_orm():
        return Candidate.objects.filter(item__study=study, merged_into__isnull=False).exists()

    assert lookups.has_merged_candidates(study.pk) is merged_orm() is False
    first, second = Candidate.objects.filter(item__study=study)[:2]
    second.merged_into = first
    second.save()
    assert lookups.has_merged_candidates(study.pk) is merged_orm() is True

    assignments.finish(mine, Assignment.Status.COMPLETED)
    stored = Assignment.objects.get(pk=mine.pk)
    assert (stored.status, stored.completed_at, stored.completion_code) == (
        Assignment.Status.COMPLETED, mine.completed_at, mine.completion_code)
    Assignment.objects.filter(pk=mine.pk).delete()
    with pytest.raises(DatabaseError):  # as save(update_fields=…) on a row that is gone
        assignments.finish(mine, Assignment.Status.COMPLETED)
