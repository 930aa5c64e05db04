"""The production profile: DJANGO_SETTINGS_MODULE=backend.settings_production (what docker-compose.yml uses).

Everything of backend.settings, plus: DEBUG always off, SECRET_KEY and ALLOWED_HOSTS required from the
environment (no generated key, no default hosts), secure cookies, HSTS, the TLS proxy's X-Forwarded-Proto
trusted, whitenoise serving the collected static files only. MOTIONEVAL_HTTPS=0 keeps everything but the
TLS-only parts, for a loopback smoke test without a TLS proxy in front.
"""
import os

from django.core.exceptions import ImproperlyConfigured

from backend.settings import *
from backend.settings import _env_bool

if not os.environ.get("SECRET_KEY") or os.environ["SECRET_KEY"] in {"change-me", "changeme"}:
    raise ImproperlyConfigured("SECRET_KEY must be set (a long random string, e.g. `python -c \"import secrets; "
                               "print(secrets.token_urlsafe(50))\"`) for the production profile.")
if not os.environ.get("ALLOWED_HOSTS"):
    raise ImproperlyConfigured("ALLOWED_HOSTS must be set (the comma-separated host names the site is served under).")

SECRET_KEY = os.environ["SECRET_KEY"]
ALLOWED_HOSTS = [h.strip() for h in os.environ["ALLOWED_HOSTS"].split(",") if h.strip()]
DEBUG = False
WHITENOISE_USE_FINDERS = False

HTTPS = _env_bool("MOTIONEVAL_HTTPS", True)
SESSION_COOKIE_SECURE = CSRF_COOKIE_SECURE = HTTPS
SESSION_COOKIE_HTTPONLY = True
SESSION_COOKIE_SAMESITE = CSRF_COOKIE_SAMESITE = "Lax"
SECURE_HSTS_SECONDS = int(os.environ.get("SECURE_HSTS_SECONDS", "31536000")) if HTTPS else 0
SECURE_HSTS_INCLUDE_SUBDOMAINS = _env_bool("SECURE_HSTS_INCLUDE_SUBDOMAINS", False)
SECURE_SSL_REDIRECT = HTTPS and _env_bool("SECURE_SSL_REDIRECT", True)
# The TLS-terminating proxy in front sets X-Forwarded-Proto; /health/ stays reachable over plain HTTP
# for the container health check.
SECURE_PROXY_SSL_HEADER = ("HTTP_X_FORWARDED_PROTO", "https")
SECURE_REDIRECT_EXEMPT = [r"^health"]
SECURE_CONTENT_TYPE_NOSNIFF = True
SECURE_REFERRER_POLICY = "same-origin"
if HTTPS and not CSRF_TRUSTED_ORIGINS:
    CSRF_TRUSTED_ORIGINS = [f"https://{h}" for h in ALLOWED_HOSTS if h not in {"*"} and not h.startswith(".")]

# Sessions: read from the site's Redis (one GET) and written through to the database, instead of one query per
# request (backend/sessions.py). The rate-limit counters stay in the per-process cache unless CACHE_URL names one.
if _env_bool("SESSIONS_IN_REDIS", True):
    CACHES = {**CACHES, "sessions": {"BACKEND": "django.core.cache.backends.redis.RedisCache", "LOCATION": REDIS_URL,
                                     "KEY_PREFIX": "sessions",
                                     "OPTIONS": {"socket_timeout": 0.5, "socket_connect_timeout": 0.5}}}
    SESSION_ENGINE = "backend.sessions"
    SESSION_CACHE_ALIAS = "sessions"
