"""Raters asking for work at the same moment never over-fill an item (the item row is claimed with SKIP
LOCKED and its slots recounted under the lock) and, on the default SQLite file, never fail with "database is
locked"."""
import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
from django.db import connection

from backend.raters import assignments, pool, providers
from backend.raters.models import Task
from tests.fixtures.studies import live_study

ROOT = Path(__file__).resolve().parents[3]


def at_once(started, body) -> list[Exception]:
    """Run body(assignment) for each assignment in a thread of its own, all released together by a barrier;
    returns the exceptions raised (each thread closes its database connection)."""
    barrier = threading.Barrier(len(started))
    errors = []

    def work(a):
        try:
            barrier.wait()
            body(a)
        except Exception as exc:  # noqa: BLE001 - reported by the caller
            errors.append(exc)
        finally:
            connection.close()

    threads = [threading.Thread(target=work, args=(a,)) for a in started]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return errors


@pytest.mark.django_db(transaction=True)
@pytest.mark.postgres
def test_simultaneous_requests_fill_each_slot_once():
    if connection.vendor == "sqlite":
        pytest.skip("needs PostgreSQL (the PostgreSQL pass of scripts/test.sh runs it)")
    study = live_study(n_items=3, ratings_per_item=2, items_per_assignment=1)
    started = [assignments.start_assignment(study, providers.Identity("inhouse", f"anon-{k}"), consent=True)
                   for k in range(10)]
    assert not at_once(started, assignments.current_task)
    per_item = {}
    for t in Task.objects.all():
        per_item[t.item_id] = per_item.get(t.item_id, 0) + 1
    assert sorted(per_item.values()) == [2, 2, 2]  # six slots, ten raters: four found the study full
    assert sorted(Task.objects.values_list("shift", flat=True)) == [0, 0, 0, 1, 1, 1]


@pytest.mark.django_db(transaction=True)
@pytest.mark.postgres
def test_whole_assignments_at_once_keep_exactly_k_distinct_raters_and_the_shifts():
    """Thirty raters work through their assignments at the same time, each task submitted as soon as it is
    given: every item ends with exactly ratings_per_item distinct raters, one of each cyclic shift."""
    if connection.vendor == "sqlite":
        pytest.skip("needs PostgreSQL (the PostgreSQL pass of scripts/test.sh runs it)")
    k, n_items, per_rater = 3, 12, 4
    study = live_study(n_items=n_items, n_candidates=4, ratings_per_item=k, items_per_assignment=per_rater,
                       attention_check_rate=0)
    started = [assignments.start_assignment(study, providers.Identity("inhouse", f"anon-{r}"), consent=True)
               for r in range(30)]
    def work_through(a):
        while (t := assignments.current_task(a)) is not None:
            Task.objects.filter(pk=t.pk).update(status=Task.Status.ACCEPTED)

    assert not at_once(started, work_through)
    accepted = Task.objects.filter(status=Task.Status.ACCEPTED)
    assert accepted.count() == k * n_items  # 36 slots; 30 raters x 4 wanted 120
    for item_id in set(accepted.values_list("item_id", flat=True)):
        rows = accepted.filter(item_id=item_id)
        assert len(set(rows.values_list("assignment__rater_id", flat=True))) == k
        assert sorted(rows.values_list("shift", flat=True)) == list(range(k))
    assert not Task.objects.filter(status=Task.Status.PENDING).exists()


@pytest.mark.django_db
@pytest.mark.postgres
def test_an_item_found_full_under_its_lock_is_given_up_and_the_choice_made_again(monkeypatch):
    """The race the recount is for: the items were ranked before another rater took an item's last slot. The
    locked item proves full, the decision is rolled back (its lock released) and made again; nothing is
    over-filled. Forced here by ranking a full item first once."""
    study = live_study(n_items=3, ratings_per_item=1, items_per_assignment=1)
    first, second = (assignments.start_assignment(study, providers.Identity("inhouse", f"anon-{k}"), consent=True)
                     for k in range(2))
    full = assignments.current_task(first).item_id
    real, calls = pool.item_order, []

    def stale_order(*args):
        calls.append(1)
        ranked = real(*args)
        return [full, *ranked] if len(calls) == 1 else ranked  # the first ranking still has `full` open

    monkeypatch.setattr(pool, "item_order", stale_order)
    task = assignments.current_task(second)
    assert len(calls) == 2 and task.item_id != full
    assert Task.objects.filter(item_id=full).count() == 1 and Task.objects.filter(assignment=second).count() == 1


SQLITE_SCRIPT = textwrap.dedent("""
    import threading
    import django
    django.setup()
    from django.core.management import call_command
    call_command("migrate", verbosity=0)
    from django.db import connection
    from backend.raters import assignments, pool, providers
    from backend.raters.models import Task
    from tests.fixtures.studies import live_study

    study = live_study(n_items=3, ratings_per_item=2, items_per_assignment=1)
    started = [assignments.start_assignment(study, providers.Identity("inhouse", f"anon-{k}"), consent=True)
                   for k in range(12)]
    barrier, errors = threading.Barrier(len(started)), []

    def work(a):
        try:
            barrier.wait()
            assignments.current_task(a)
        except Exception as exc:
            errors.append(repr(exc))
        finally:
            connection.close()

    threads = [threading.Thread(target=work, args=(a,)) for a in started]
    [t.start() for t in threads]
    [t.join() for t in threads]
    print("errors", len(errors), errors[:1], "tasks", Task.objects.count())
""")


def test_simultaneous_requests_on_a_sqlite_file(tmp_path):
    """The embedded default (a SQLite file, gunicorn threads): concurrent raters wait for each other."""
    env = {**os.environ, "DATABASE_URL": f"sqlite:///{tmp_path / 'db.sqlite3'}", "MEDIA_ROOT": str(tmp_path / "media"),
           "DJANGO_SETTINGS_MODULE": "backend.settings", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", SQLITE_SCRIPT], cwd=ROOT, env=env, capture_output=True, text=True, check=False,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("errors 0 [] tasks 6"), out.stdout
