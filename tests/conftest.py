"""Shared test set-up. Layer-specific fixtures live next to their tests (tests/<layer>/conftest.py)."""
import os

import pytest
from hypothesis import HealthCheck
from hypothesis import settings as hypothesis_settings

# Playwright's sync API runs an event loop in the test thread; Django's ORM must still be usable there.
os.environ.setdefault("DJANGO_ALLOW_ASYNC_UNSAFE", "true")

# Property-based tests (hypothesis): CI runs a bounded, reproducible number of examples; HYPOTHESIS_PROFILE=fuzz
# runs many more (docs/security.md, "Fuzzing"). Tests that set max_examples themselves keep theirs.
_QUIET = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
hypothesis_settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True, database=None,
                                     suppress_health_check=_QUIET)
hypothesis_settings.register_profile("fuzz", max_examples=2000, deadline=None, suppress_health_check=_QUIET)
hypothesis_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session", autouse=True)
def _unhashed_static_files():
    """The site names static files by content hash from collectstatic's manifest (backend/settings.py); tests
    render pages without a collectstatic run, and the live server serves /static/ from the finders, which know
    only the plain names: plain names here. tests/backend/test_static_manifest.py runs collectstatic with the
    site's storage and checks the hashed names it serves."""
    from django.conf import settings
    from django.test import override_settings

    storages = {**settings.STORAGES, "staticfiles": {"BACKEND": "django.contrib.staticfiles.storage.StaticFilesStorage"}}
    with override_settings(STORAGES=storages):
        yield


@pytest.fixture(autouse=True)
def _fresh_rate_limits():
    """Rate-limit counters (backend/ratelimit.py) live in the cache, which outlives a test: each test starts
    with none, so a long run of tests from one address is not throttled while each test still is."""
    from django.core.cache import cache

    cache.clear()


@pytest.fixture(autouse=True)
def _expiry_runs_at_once():
    """Rater requests throttle task expiry per study; every test starts with none remembered."""
    from backend.raters import pool

    pool.forget_expiry_runs()
    yield


@pytest.fixture(autouse=True)
def _no_preview_renders(settings):
    """Imports queue pyrender previews on the shared Redis in production; tests that need it turn it on."""
    settings.PREVIEWS_ON_IMPORT = False


# The demo's fixtures (a worker with tiny demo checkpoints), used by its integration and e2e tests.
pytest_plugins = ["tests.fixtures.demo_services"]


@pytest.fixture(scope="session")
def django_db_modify_db_settings(tmp_path_factory):
    """SQLite test databases live in a file (not in memory), so worker processes can open them too. It sits here,
    not in tests/integration/, because the first test that touches the database creates it for the whole session."""
    from django.conf import settings

    db = settings.DATABASES["default"]
    if db["ENGINE"].endswith("sqlite3"):
        db.setdefault("TEST", {})["NAME"] = str(tmp_path_factory.mktemp("db") / "test.sqlite3")
