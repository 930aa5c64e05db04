"""backend/sessions.py (the production profile's sessions): a read served from Redis costs no query, the
database stays the record, and Redis being away is never the request's error."""
import pytest
from django.core.cache import caches
from django.db import connection
from django.test.utils import CaptureQueriesContext

from backend.sessions import SessionStore
from tests.fixtures.services import start_redis, stop

pytestmark = pytest.mark.django_db


@pytest.fixture
def redis_sessions(settings, tmp_path):
    proc, url = start_redis(tmp_path)
    settings.CACHES = {**settings.CACHES, "sessions": {"BACKEND": "django.core.cache.backends.redis.RedisCache",
                                                       "LOCATION": url, "OPTIONS": {"socket_timeout": 0.5}}}
    settings.SESSION_CACHE_ALIAS = "sessions"
    yield proc
    stop(proc)


def _saved(data: dict) -> str:
    s = SessionStore()
    s.update(data)
    s.save()
    return s.session_key


def test_a_read_is_served_from_redis_without_a_query(redis_sessions):
    key = _saved({"motioneval.raters": {"s1": {"provider": "prolific", "external_id": "p1"}}})
    with CaptureQueriesContext(connection) as queries:
        assert SessionStore(key)["motioneval.raters"]["s1"]["external_id"] == "p1"
    assert len(queries) == 0


def test_redis_losing_the_session_falls_back_to_the_database(redis_sessions):
    key = _saved({"a": 1})
    caches["sessions"].clear()
    assert SessionStore(key)["a"] == 1  # read from the database, and cached again
    with CaptureQueriesContext(connection) as queries:
        assert SessionStore(key)["a"] == 1
    assert len(queries) == 0


def test_redis_away_is_not_an_error(redis_sessions):
    key = _saved({"a": 1})
    stop(redis_sessions)
    s = SessionStore(key)
    assert s["a"] == 1  # from the database
    s["b"] = 2
    s.save()  # the database gets it; the cache write is only logged
    assert SessionStore(key)["b"] == 2
    SessionStore(key).delete()
    assert not SessionStore(key).load()


def test_a_delete_reaches_the_cache(redis_sessions):
    key = _saved({"a": 1})
    SessionStore(key).delete()
    assert caches["sessions"].get(SessionStore.cache_key_prefix + key) is None
    assert SessionStore(key).load() == {}


@pytest.mark.django_db(transaction=True)
def test_a_new_session_is_one_insert(redis_sessions):
    """No 'is this key taken?' query first and no BEGIN/COMMIT around the one INSERT outside a transaction."""
    with CaptureQueriesContext(connection) as queries:
        key = _saved({"a": 1})
    assert [q["sql"].split()[0] for q in queries] == ["INSERT"], [q["sql"] for q in queries]
    assert SessionStore(key)["a"] == 1
    s = SessionStore(key)
    s["a"] = 2
    with CaptureQueriesContext(connection) as queries:
        s.save()
    assert [q["sql"].split()[0] for q in queries] == ["UPDATE"] and SessionStore(key)["a"] == 2


@pytest.mark.django_db(transaction=True)
def test_a_taken_key_is_drawn_again(redis_sessions, monkeypatch):
    from django.db import transaction

    from backend import sessions

    taken = _saved({"a": 1})
    draws = iter([taken, taken, "x" * 32, taken, "y" * 32])
    monkeypatch.setattr(sessions, "get_random_string", lambda *a: next(draws))
    s = SessionStore()
    s["b"] = 1
    s.save()  # the INSERT refuses the taken key twice, the third draw is stored
    assert s.session_key == "x" * 32 and SessionStore("x" * 32)["b"] == 1 and SessionStore(taken)["a"] == 1
    with transaction.atomic():  # inside a transaction: the refusal is a savepoint's, the transaction goes on
        s = SessionStore()
        s["c"] = 1
        s.save()
        assert s.session_key == "y" * 32 and SessionStore(taken)["a"] == 1
    assert SessionStore("y" * 32)["c"] == 1
