"""Sessions read from Redis and written through to the database (the production profile's SESSION_ENGINE).

Every rater request reads the session (the rater's identity per study lives there) and few change it, so the
read is one Redis GET instead of a database query (about 0.1 ms of CPU instead of 1.3 ms plus the
database's 0.3 ms: docs/load.md). The database stays the record: a session Redis does not have (restarted,
evicted, down) is read from the database, and every save and delete goes to the database first.

Unlike Django's cached_db, a Redis error is never the request's error (Redis restarting does not turn a
rater's page into a 500), and a cached copy lives at most SESSION_CACHE_SECONDS (300): a save or a log-out
that could not reach Redis leaves an old copy there for at most that long.
"""
import logging

from django.conf import settings
from django.contrib.sessions.backends import cached_db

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

    def save(self, must_create=False):
        super(cached_db.SessionStore, self).save(must_create)  # the database first
        self._to_cache("set", self.cache_key, self._session, self._cache_seconds())

    def delete(self, session_key=None):
        super(cached_db.SessionStore, self).delete(session_key)
        key = session_key or self.session_key
        if key is not None:
            self._to_cache("delete", self.cache_key_prefix + key)
