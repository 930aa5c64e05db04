"""Fixtures of the backend layer: media and import staging in a temporary folder, the researcher account,
a client logged in as the researcher, and empty studies (builders in tests/fixtures/)."""
import pytest

from tests.fixtures import accounts, studies


@pytest.fixture(autouse=True)
def _media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    settings.IMPORT_STAGING_DIR = tmp_path / "staging"


@pytest.fixture
def researcher(db):
    return accounts.researcher()


@pytest.fixture
def rc(client, researcher):
    """A test client logged in as the researcher."""
    client.force_login(researcher)
    return client


@pytest.fixture
def make_study(researcher):
    return studies.make_study
