"""The rater pages' hot reads and writes as plain SQL: the study by its slug, the rater's assignment, the task
with its assignment, rater, study, item and clip (every task page and submission), the task's candidates with
their clips (every task page), the submission's UPDATE, the hand-out's INSERT and the consent's two.

The ORM spends about 2 ms of CPU compiling a five-table select_related and 1 ms the candidates' query, more
than the database spends running them (docs/load.md); written out they cost a tenth of that. The rows become
the same model instances the ORM would build: each column goes through the converters the ORM applies
(the field's from_db_value and the backend's: SQLite's dates, booleans and UUIDs, JSON everywhere), then
Model.from_db; values written go through the fields' get_db_prep_save, as the ORM's. PostgreSQL and SQLite
run the same SQL; the rater tests run on both (tests/backend/raters/test_lookups.py compares with the ORM).
"""
import re
from functools import cache

from django.conf import settings
from django.db import connection

from backend.raters.models import Assignment, Rater, Task
from backend.studies.models import Candidate, Item, MotionClip, Study

# Statements prepared per PostgreSQL connection: at most this many (the IN lists make one per length).
MAX_PREPARED = 64
_MARK = re.compile(r"%s|%%")


def _server_text(sql: str) -> str:
    """`sql` with its %s placeholders as PostgreSQL's $1, $2, … (and %% as %)."""
    n = iter(range(1, 1 << 16))
    return _MARK.sub(lambda m: f"${next(n)}" if m.group() == "%s" else "%", sql)


def execute(cursor, sql: str, params) -> None:
    """cursor.execute(sql, params) for a SELECT; on PostgreSQL as EXECUTE of the same statement prepared on
    the server once per connection, so that PostgreSQL plans it once instead of on every request (the task
    lookup's six-table join took 1.2 ms of planning for 0.1 ms of running: docs/load.md).

    The EXECUTE goes through Django's cursor like any query (its error translation, which backend/dbretry.py
    reads, the query log and the execute wrappers); only the PREPARE, once per connection, goes to the driver
    directly, inside Django's error translation too. A new connection (after a drop, a restart, CONN_MAX_AGE)
    prepares again. Prepared statements outlive a rolled-back transaction, so one prepared inside a failed
    decision stays valid. SQLite caches its statements itself: there the SQL runs as it is. Only for
    statements that write nothing: backend/dbretry.py tells writes by their first word. The setting
    RATER_PREPARED_STATEMENTS = False sends them as they are (bench/rater_profile.py compares the two); it must
    be off behind a pooler that shares server connections between clients (pgbouncer in transaction mode)."""
    if connection.vendor != "postgresql" or not settings.RATER_PREPARED_STATEMENTS:
        cursor.execute(sql, params)
        return
    raw = connection.connection
    state = getattr(connection, "_rater_prepared", None)
    if state is None or state[0] is not raw:
        state = connection._rater_prepared = (raw, {})
    names = state[1]
    name = names.get(sql)
    if name is None:
        if len(names) >= MAX_PREPARED:
            cursor.execute(sql, params)
            return
        name = f"rater_{len(names)}"
        with connection.wrap_database_errors:
            raw.execute(f"PREPARE {name} AS {_server_text(sql)}")
        names[sql] = name
    cursor.execute(f"EXECUTE {name}({', '.join(['%s'] * len(params))})" if params else f"EXECUTE {name}", params)


_TASK_JOIN = (Task, "t"), (Assignment, "a"), (Rater, "r"), (Study, "s"), (Item, "i"), (MotionClip, "m")


@cache
def _fields(model, vendor: str) -> tuple:
    """(attnames, [(converters, column expression)]) of the model's concrete fields, in column order."""
    fields = model._meta.concrete_fields
    cols = [f.get_col(model._meta.db_table) for f in fields]
    return [f.attname for f in fields], [(connection.ops.get_db_converters(c) + c.get_db_converters(connection), c)
                                         for c in cols]


@cache
def _columns(model, alias: str) -> str:
    return ", ".join(f"{alias}.{f.column}" for f in model._meta.concrete_fields)


def _build(model, values):
    """A model instance from its columns' raw values, converted as the ORM converts them; None for a LEFT JOIN's
    missing row."""
    if values[0] is None:
        return None
    names, converters = _fields(model, connection.vendor)
    out = []
    for value, (convert, col) in zip(values, converters, strict=True):
        for c in convert:
            value = c(value, col, connection)
        out.append(value)
    return model.from_db(connection.alias, names, out)


def _split(row, models):
    out, at = [], 0
    for model in models:
        n = len(model._meta.concrete_fields)
        out.append(_build(model, row[at:at + n]))
        at += n
    return out, row[at:]


def task_with_study(task_id: int, slug: str) -> Task | None:
    """The task with its assignment (its rater and study) and item (its clip), when it is in the study `slug`;
    `task.work_upto`: the assignment's tasks up to this one but the quiz's ("Task 3 of 8")."""
    cols = ", ".join(_columns(m, alias) for m, alias in _TASK_JOIN)
    sql = (f"SELECT {cols}, (SELECT COUNT(*) FROM raters_task w WHERE w.assignment_id = t.assignment_id "
           "AND w.purpose <> %s AND w.position <= t.position) FROM raters_task t "
           "JOIN raters_assignment a ON a.id = t.assignment_id JOIN raters_rater r ON r.id = a.rater_id "
           "JOIN studies_study s ON s.id = a.study_id JOIN studies_item i ON i.id = t.item_id "
           "LEFT JOIN studies_motionclip m ON m.id = i.motion_id WHERE t.id = %s AND s.slug = %s")
    with connection.cursor() as cursor:
        execute(cursor, sql, [Task.Purpose.QUIZ.value, task_id, slug])
        row = cursor.fetchone()
    if row is None:
        return None
    (task, assignment, rater, study, item, clip), (work_upto,) = _split(row, [m for m, _ in _TASK_JOIN])
    assignment.rater, assignment.study = rater, study
    item.motion = clip
    task.assignment, task.item, task.work_upto = assignment, item, work_upto
    return task


def candidates_in_order(task: Task) -> list[Candidate]:
    """Task.candidates_in_order in one plain query: the shown candidates with their clips, in display order."""
    if not task.shown_order:
        return []
    marks = ", ".join(["%s"] * len(task.shown_order))
    sql = (f"SELECT {_columns(Candidate, 'c')}, {_columns(MotionClip, 'm')} FROM studies_candidate c "
           f"LEFT JOIN studies_motionclip m ON m.id = c.motion_id WHERE c.id IN ({marks})")
    with connection.cursor() as cursor:
        execute(cursor, sql, list(task.shown_order))
        rows = cursor.fetchall()
    by_id = {}
    for row in rows:
        (candidate, clip), _ = _split(row, [Candidate, MotionClip])
        candidate.motion = clip
        by_id[candidate.pk] = candidate
    return [by_id[cid] for cid in task.shown_order]


def _one(models, sql: str, params) -> tuple | None:
    with connection.cursor() as cursor:
        execute(cursor, sql, params)
        row = cursor.fetchone()
    return None if row is None else _split(row, models)[0]


def study(slug: str) -> Study | None:
    """Study.objects.filter(slug=slug).first()."""
    found = _one([Study], f"SELECT {_columns(Study, 's')} FROM studies_study s WHERE s.slug = %s", [slug])
    return found and found[0]


def assignment(study: Study, provider: str, external_id: str) -> Assignment | None:
    """The rater's assignment in the study, with its rater (and the given study)."""
    found = _one([Assignment, Rater], f"SELECT {_columns(Assignment, 'a')}, {_columns(Rater, 'r')} FROM "
                 "raters_assignment a JOIN raters_rater r ON r.id = a.rater_id WHERE a.study_id = %s AND "
                 "r.provider = %s AND r.external_id = %s", [study.pk, provider, external_id])
    if found is None:
        return None
    found[0].rater, found[0].study = found[1], study
    return found[0]


def update(obj, fields: list[str], where: str = "", params=()) -> int:
    """obj.save(update_fields=fields) as one plain UPDATE by its primary key (values through the fields'
    get_db_prep_save, as the ORM's), `where` (SQL, with `params`) added to the condition; the number of rows
    updated."""
    model = type(obj)
    found = [model._meta.get_field(name) for name in fields]
    values = [f.get_db_prep_save(getattr(obj, f.attname), connection) for f in found]
    sets = ", ".join(f"{f.column} = %s" for f in found)
    with connection.cursor() as cursor:
        cursor.execute(f"UPDATE {model._meta.db_table} SET {sets} WHERE id = %s{' AND ' + where if where else ''}",
                       [*values, obj.pk, *params])
        return cursor.rowcount


def update_pending(task_id: int, **values) -> int:
    """Task.objects.filter(pk=task_id, status=PENDING).update(**values): the number of rows updated (0 when
    another request got there first)."""
    return update(Task(id=task_id, **values), list(values), "status = %s", [Task.Status.PENDING.value])


def rows(sql: str, params) -> list[tuple]:
    """A SELECT's rows (prepared once per connection on PostgreSQL: execute)."""
    with connection.cursor() as cursor:
        execute(cursor, sql, params)
        return cursor.fetchall()


def status_counts(assignment_id: int) -> dict[str, int]:
    """The assignment's tasks but the quiz's, counted by status (the completion page)."""
    return dict(rows("SELECT status, COUNT(*) FROM raters_task WHERE assignment_id = %s AND purpose <> %s "
                     "GROUP BY status", [assignment_id, Task.Purpose.QUIZ.value]))


def has_merged_candidates(study_id: int) -> bool:
    """Candidate.objects.filter(item__study=study, merged_into__isnull=False).exists() (the rules' wording)."""
    return bool(rows("SELECT 1 FROM studies_candidate c JOIN studies_item i ON i.id = c.item_id WHERE i.study_id = %s "
                     "AND c.merged_into_id IS NOT NULL LIMIT 1", [study_id]))


def insert(obj, conflict: str = "") -> bool:
    """obj.save(force_insert=True) as one plain INSERT (values through the fields' pre_save and
    get_db_prep_save, as the ORM's; the rater models have no save() of their own and no signal receivers).
    `conflict`: the unique columns whose conflict makes it insert nothing (ON CONFLICT … DO NOTHING, on
    PostgreSQL and SQLite alike) instead of raising IntegrityError. Whether it inserted; obj.pk is then set."""
    model = type(obj)
    fields = [f for f in model._meta.concrete_fields if not f.primary_key]
    params = [f.get_db_prep_save(f.pre_save(obj, True), connection) for f in fields]
    sql = (f"INSERT INTO {model._meta.db_table} ({', '.join(f.column for f in fields)}) "
           f"VALUES ({', '.join(['%s'] * len(fields))})" + (f" ON CONFLICT ({conflict}) DO NOTHING" if conflict else ""))
    returning = connection.features.can_return_columns_from_insert
    with connection.cursor() as cursor:
        cursor.execute(sql + (" RETURNING id" if returning else ""), params)
        if returning:
            row = cursor.fetchone()
            if row is None:
                return False
            obj.pk = row[0]
        elif conflict and cursor.rowcount == 0:
            return False
        else:
            obj.pk = cursor.lastrowid
    obj._state.adding, obj._state.db = False, connection.alias
    return True


def insert_task(**values) -> Task:
    """Task.objects.create(**values)."""
    task = Task(**values)
    insert(task)
    return task
