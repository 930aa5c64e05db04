"""Raters asking for work at the same moment never over-fill an item (the study row is locked while a
task is chosen) and, on the default SQLite file, never fail with "database is locked"."""
import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import pytest
from django.db import connection

from backend.raters import engine, providers
from backend.raters.models import Task

from .helpers import make_study

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.django_db(transaction=True)
@pytest.mark.postgres
def test_simultaneous_requests_fill_each_slot_once():
    if connection.vendor == "sqlite":
        pytest.skip("needs PostgreSQL (the PostgreSQL pass of scripts/test.sh runs it)")
    study = make_study(n_items=3, ratings_per_item=2, items_per_assignment=1)
    assignments = [engine.start_assignment(study, providers.Identity("inhouse", f"anon-{k}"), consent=True)
                   for k in range(10)]
    barrier = threading.Barrier(len(assignments))
    errors = []

    def work(a):
        try:
            barrier.wait()
            engine.current_task(a)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)
        finally:
            connection.close()

    threads = [threading.Thread(target=work, args=(a,)) for a in assignments]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    per_item = {}
    for t in Task.objects.all():
        per_item[t.item_id] = per_item.get(t.item_id, 0) + 1
    assert sorted(per_item.values()) == [2, 2, 2]  # six slots, ten raters: four found the study full
    assert sorted(Task.objects.values_list("shift", flat=True)) == [0, 0, 0, 1, 1, 1]


SQLITE_SCRIPT = textwrap.dedent("""
    import threading
    import django
    django.setup()
    from django.core.management import call_command
    call_command("migrate", verbosity=0)
    from django.db import connection
    from backend.raters import engine, providers
    from backend.raters.models import Task
    from tests.backend.raters.helpers import make_study

    study = make_study(n_items=3, ratings_per_item=2, items_per_assignment=1)
    assignments = [engine.start_assignment(study, providers.Identity("inhouse", f"anon-{k}"), consent=True)
                   for k in range(12)]
    barrier, errors = threading.Barrier(len(assignments)), []

    def work(a):
        try:
            barrier.wait()
            engine.current_task(a)
        except Exception as exc:
            errors.append(repr(exc))
        finally:
            connection.close()

    threads = [threading.Thread(target=work, args=(a,)) for a in assignments]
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
