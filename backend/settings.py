"""Django settings, all read from the environment (see docs/configuration.md, "Settings").

Defaults give the embedded set-up: SQLite under var/, a local Redis, DEBUG off.
"""
import os
from pathlib import Path

import dj_database_url

ROOT = Path(__file__).resolve().parent.parent
VAR = Path(os.environ.get("MOTIONEVAL_VAR", ROOT / "var"))


def _env_bool(name: str, default: bool = False) -> bool:
    return os.environ.get(name, "1" if default else "0").lower() in {"1", "true", "yes", "on"}


def _secret_key() -> str:
    """Use SECRET_KEY when given; otherwise keep one generated key per installation under var/."""
    if os.environ.get("SECRET_KEY"):
        return os.environ["SECRET_KEY"]
    path = VAR / "secret_key"
    if not path.exists():
        import secrets

        VAR.mkdir(parents=True, exist_ok=True)
        path.write_text(secrets.token_urlsafe(50))
    return path.read_text().strip()


SECRET_KEY = _secret_key()
DEBUG = _env_bool("MOTIONEVAL_DEBUG")
ALLOWED_HOSTS = os.environ.get("ALLOWED_HOSTS", "127.0.0.1,localhost,testserver").split(",")
CSRF_TRUSTED_ORIGINS = [o for o in os.environ.get("CSRF_TRUSTED_ORIGINS", "").split(",") if o]

INSTALLED_APPS = [
    "django.contrib.admin",
    "django.contrib.auth",
    "django.contrib.contenttypes",
    "django.contrib.sessions",
    "django.contrib.messages",
    "django.contrib.staticfiles",
    "backend.studies",
    "backend.raters",
    "backend.results",
    "backend.demo",
    "backend.generation",
]

MIDDLEWARE = [
    "django.middleware.security.SecurityMiddleware",
    "whitenoise.middleware.WhiteNoiseMiddleware",
    "backend.ratelimit.RateLimitMiddleware",
    # A request whose database connection dropped runs again (backend/dbretry.py); after the rate limit,
    # before everything that reads or writes the database.
    "backend.dbretry.RetryDroppedConnectionMiddleware",
    "django.contrib.sessions.middleware.SessionMiddleware",
    "django.middleware.common.CommonMiddleware",
    "django.middleware.csrf.CsrfViewMiddleware",
    "django.contrib.auth.middleware.AuthenticationMiddleware",
    "django.contrib.messages.middleware.MessageMiddleware",
    "django.middleware.clickjacking.XFrameOptionsMiddleware",
    "backend.csp.ContentSecurityPolicyMiddleware",
]

ROOT_URLCONF = "backend.urls"
WSGI_APPLICATION = "backend.wsgi.application"

TEMPLATES = [
    {
        "BACKEND": "django.template.backends.django.DjangoTemplates",
        "DIRS": [ROOT / "backend" / "templates"],
        "APP_DIRS": True,
        "OPTIONS": {
            "context_processors": [
                "django.template.context_processors.request",
                "django.contrib.auth.context_processors.auth",
                "django.contrib.messages.context_processors.messages",
                "backend.csp.nonce",
            ],
        },
    },
]

DATABASES = {
    "default": dj_database_url.parse(
        os.environ.get("DATABASE_URL") or f"sqlite:///{VAR / 'motioneval.sqlite3'}",
        conn_max_age=int(os.environ.get("DB_CONN_MAX_AGE", "60")),
        # A persistent connection the server dropped (restart, pg_terminate_backend) is replaced at the start
        # of the next request instead of failing it.
        conn_health_checks=True,
    )
}
if DATABASES["default"]["ENGINE"].endswith("sqlite3"):
    # Several gunicorn threads and the web worker write at once: wait for the lock instead of failing.
    # IMMEDIATE takes the write lock at BEGIN, so concurrent writers queue instead of failing mid-transaction.
    # WAL: readers never wait for the writer, and a commit is one append + fsync of the log instead of the
    # rollback journal's several (synchronous stays FULL: a committed ranking survives a power cut).
    DATABASES["default"].setdefault("OPTIONS", {}).update(timeout=20, transaction_mode="IMMEDIATE",
                                                          init_command="PRAGMA journal_mode=WAL;")
    DATABASES["default"]["CONN_MAX_AGE"] = 0

DEFAULT_AUTO_FIELD = "django.db.models.BigAutoField"
AUTH_PASSWORD_VALIDATORS = [
    {"NAME": "django.contrib.auth.password_validation.MinimumLengthValidator"},
]
LOGIN_URL = "/accounts/login/"
LOGIN_REDIRECT_URL = "/studies/"
LOGOUT_REDIRECT_URL = "/"

LANGUAGE_CODE = "en-us"
TIME_ZONE = "UTC"
USE_I18N = True
USE_TZ = True

STATIC_URL = "/static/"
STATIC_ROOT = Path(os.environ.get("STATIC_ROOT", VAR / "static"))
STATICFILES_DIRS = [ROOT / "backend" / "static"]
MEDIA_ROOT = Path(os.environ.get("MEDIA_ROOT", VAR / "media"))
MEDIA_URL = "/media/"
STORAGES = {
    "default": {"BACKEND": "django.core.files.storage.FileSystemStorage"},
    # Content-hashed names (frontend/rater.<hash>.js) from collectstatic's manifest, so a deploy never serves a
    # browser a stale cached bundle; whatever serves static runs collectstatic first (scripts/setup.sh, the
    # Dockerfile, the test stack). The tests' own storage: tests/conftest.py.
    "staticfiles": {"BACKEND": "whitenoise.storage.CompressedManifestStaticFilesStorage"},
}
WHITENOISE_USE_FINDERS = DEBUG or _env_bool("WHITENOISE_USE_FINDERS")

# A request whose database connection dropped runs again until this many seconds after it arrived
# (backend/dbretry.py).
DB_DROPPED_RETRY_SECONDS = float(os.environ.get("DB_DROPPED_RETRY_SECONDS", "15"))
# The rater pages' hot reads prepared once per PostgreSQL connection (backend/raters/lookups.py); off behind a
# pooler that shares server connections between clients (pgbouncer in transaction mode).
RATER_PREPARED_STATEMENTS = _env_bool("RATER_PREPARED_STATEMENTS", True)
# Rater requests mark expired tasks abandoned at most this often per study and process (seconds).
RATER_EXPIRY_INTERVAL = float(os.environ.get("RATER_EXPIRY_INTERVAL", "15"))

# Uploads: motion files and caption tables. Bigger requests are refused with a clear message.
MAX_UPLOAD_BYTES = int(os.environ.get("MAX_UPLOAD_BYTES", str(50 * 1024 * 1024)))
# A zip may unpack to at most this much in all (zip-bomb guard); unset: 4 x MAX_UPLOAD_BYTES.
MAX_UNPACKED_BYTES = int(os.environ["MAX_UNPACKED_BYTES"]) if os.environ.get("MAX_UNPACKED_BYTES") else None
# Uploads wait here between an import's preview and its confirmation (at most an hour).
IMPORT_STAGING_DIR = Path(os.environ.get("IMPORT_STAGING_DIR", VAR / "import-staging"))
DATA_UPLOAD_MAX_MEMORY_SIZE = 10 * 1024 * 1024
FILE_UPLOAD_MAX_MEMORY_SIZE = 10 * 1024 * 1024

# Celery: the backend only sends task names to the `models` queue and runs its own `web` queue.
# Rate limits (backend/ratelimit.py, docs/security.md): "N/S" budgets per client (session cookie, else
# address) and per address; RATE_LIMIT_<SCOPE>[_IP] overrides one, RATE_LIMITS_ENABLED=0 turns all off.
RATE_LIMITS_ENABLED = _env_bool("RATE_LIMITS_ENABLED", True)
# The counters live in the default cache: per process unless CACHE_URL names a shared Redis (one count per site).
CACHES = {"default": {"BACKEND": "django.core.cache.backends.redis.RedisCache", "LOCATION": os.environ["CACHE_URL"]}
          if os.environ.get("CACHE_URL") else {"BACKEND": "django.core.cache.backends.locmem.LocMemCache"}}
RATE_LIMIT_PROXY_COUNT = int(os.environ.get("RATE_LIMIT_PROXY_COUNT", "0"))
RATE_LIMITS = {
    "login": {"paths": ["/accounts/login/", "/admin/login/"], "methods": ["POST"],
              "rate": os.environ.get("RATE_LIMIT_LOGIN", "10/5m"), "ip_rate": os.environ.get("RATE_LIMIT_LOGIN_IP", "30/5m")},
    "rater": {"paths": ["/r/"], "rate": os.environ.get("RATE_LIMIT_RATER", "120/m"),
              "ip_rate": os.environ.get("RATE_LIMIT_RATER_IP", "1200/m")},
    # The demo page polls its request (the server never holds a poll open): a budget of its own, before "demo".
    "demo-poll": {"paths": ["/demo/api/r/"], "methods": ["GET"], "json_paths": ["/demo/api/"],
                  "rate": os.environ.get("RATE_LIMIT_DEMO_POLL", "600/m"),
                  "ip_rate": os.environ.get("RATE_LIMIT_DEMO_POLL_IP", "3000/m")},
    "demo": {"paths": ["/demo/"], "json_paths": ["/demo/api/"], "rate": os.environ.get("RATE_LIMIT_DEMO", "60/m"),
             "ip_rate": os.environ.get("RATE_LIMIT_DEMO_IP", "300/m")},
}

REDIS_URL = os.environ.get("REDIS_URL", "redis://127.0.0.1:6379/0")
CELERY_BROKER_URL = REDIS_URL
CELERY_RESULT_BACKEND = os.environ.get("CELERY_RESULT_BACKEND", REDIS_URL)
# Queue a pyrender preview (MP4 + poster PNG) for every clip that enters a study (imports, seeding, launch).
PREVIEWS_ON_IMPORT = _env_bool("MOTIONEVAL_PREVIEWS", default=True)
# A render not finished after this long (the Celery result has expired by then) is reported as failed.
PREVIEW_GIVE_UP_SECONDS = int(os.environ.get("PREVIEW_GIVE_UP_SECONDS", str(6 * 3600)))

LOGGING = {
    "version": 1,
    "disable_existing_loggers": False,
    "handlers": {"console": {"class": "logging.StreamHandler"}},
    "root": {"handlers": ["console"], "level": os.environ.get("LOG_LEVEL", "INFO")},
}

# The visitor demo (backend/demo, docs/demo.md): models by registry name, fair use.
DEMO_T2M_CHECKPOINT = os.environ.get("DEMO_T2M_CHECKPOINT", "demo/t2m")
DEMO_M2T_CHECKPOINT = os.environ.get("DEMO_M2T_CHECKPOINT", "demo/m2t")
DEMO_RATE_LIMIT = int(os.environ.get("DEMO_RATE_LIMIT", "20"))  # new (uncached) requests per visitor per window
DEMO_RATE_WINDOW_S = int(os.environ.get("DEMO_RATE_WINDOW_S", "600"))
DEMO_QUEUE_CAP_PER_VISITOR = int(os.environ.get("DEMO_QUEUE_CAP_PER_VISITOR", "2"))  # unfinished requests
DEMO_QUEUE_CAP = int(os.environ.get("DEMO_QUEUE_CAP", "50"))  # unfinished demo requests from everyone
DEMO_MAX_PROMPT_CHARS = int(os.environ.get("DEMO_MAX_PROMPT_CHARS", "300"))
DEMO_MAX_UPLOAD_BYTES = int(os.environ.get("DEMO_MAX_UPLOAD_BYTES", str(5 * 1024 * 1024)))
DEMO_TRUST_X_FORWARDED_FOR = _env_bool("DEMO_TRUST_X_FORWARDED_FOR")  # behind a reverse proxy only
DEMO_GALLERY_CLIPS = int(os.environ.get("DEMO_GALLERY_CLIPS", "12"))
