"""Fixtures for the researcher pages: a researcher, a non-staff user, studies."""
import pytest

from backend.studies.models import Study


@pytest.fixture(autouse=True)
def _media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    settings.IMPORT_STAGING_DIR = tmp_path / "staging"


@pytest.fixture
def researcher(django_user_model):
    return django_user_model.objects.create_user("ada", password="pw-researcher-1", is_staff=True)


@pytest.fixture
def rc(client, researcher):
    """A test client logged in as a researcher."""
    client.force_login(researcher)
    return client


@pytest.fixture
def make_study(researcher):
    def make(**kw):
        kw.setdefault("slug", f"s{Study.objects.count() + 1}")
        kw.setdefault("title", "A study")
        return Study.objects.create(owner=researcher, **kw)
    return make
