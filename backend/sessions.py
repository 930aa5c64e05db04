"""Sessions read from Redis and written through to the database (the production profile's SESSION_ENGINE).

Every rater request reads the session (the rater's identity per study lives there) and few change it, so the
read is one Redis GET instead of a database query (about 0.1 ms of CPU instead of 1.3 ms plus the
database's 0.3 ms: docs/load.md). The database stays the record: a session Redis does not have (restarted,
evicted, down) is read from the database, and every save and delete goes to the database first.

Unlike Django's cached_db, a Redis error is never the request's error (Redis restarting does not turn a
rater's page into a 500), and a cached copy lives at most SESSION_CACHE_SECONDS (300): a save or a log-out
that could not reach Redis leaves an old copy there for at most that long.

A new session costs one INSERT (every rater's study link makes one): its key is drawn without asking first
whether it is taken (Django asks the cache and the database; the INSERT refuses a taken key anyway, and
create() draws again), and a save outside a transaction is its single statement, without the BEGIN and
COMMIT around it (inside one it keeps Django's savepoint, so a refused key leaves the transaction usable).
"""
import logging

from django.conf import settings
from django.contrib.sessions.backends import cached_db, db
from django.contrib.sessions.backends.base import VALID_KEY_CHARS, CreateError, UpdateError
from django.db import DatabaseError, IntegrityError, connections, router
from django.utils.crypto import get_random_string

log = logging.getLogger(__name__)


class SessionStore(cached_db.SessionStore):
    def _cache_seconds(self, **expiry) -> int:
        return min(self.get_expiry_age(**expiry), int(getattr(settings, "SESSION_CACHE_SECONDS", 300)))

    def _to_cache(self, method: str, *args) -> None:
        try:
            getattr(self._cache, method)(*args)
        except Exception:  # Redis away: the database has it
            log.warning("session cache %s failed; the database copy is used", method, exc_info=True)

    def load(self):
        try:
            data = self._cache.get(self.cache_key)
        except Exception:  # noqa: BLE001 - Redis away: read the database
            data = None
        if data is None:
            row = self._get_session_from_db()
            data = self.decode(row.session_data) if row else {}
            if row:
                self._to_cache("set", self.cache_key, data, self._cache_seconds(expiry=row.expire_date))
        return data

    def _get_new_session_key(self):
        return get_random_string(32, VALID_KEY_CHARS)  # 32 of 36 characters; create()'s INSERT checks it

    def save(self, must_create=False):
        if self.session_key is None:
            return self.create()  # saves (and caches) under a new key
        self._save_to_db(must_create)  # the database first
        self._to_cache("set", self.cache_key, self._session, self._cache_seconds())

    def _save_to_db(self, must_create: bool) -> None:
        """db.SessionStore.save without its transaction around the one statement when there is no outer one."""
        data = self._get_session(no_load=must_create)
        obj = self.create_model_instance(data)
        using = router.db_for_write(self.model, instance=obj)
        if connections[using].in_atomic_block:
            db.SessionStore.save(self, must_create)
            return
        try:
            obj.save(force_insert=must_create, force_update=not must_create, using=using)
        except IntegrityError:
            if must_create:
                raise CreateError from None
            raise
        except DatabaseError:
            if not must_create:
                raise UpdateError from None
            raise

    def delete(self, session_key=None):
        super(cached_db.SessionStore, self).delete(session_key)
        key = session_key or self.session_key
        if key is not None:
            self._to_cache("delete", self.cache_key_prefix + key)
