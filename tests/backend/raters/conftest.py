import pytest

from backend.raters import clock


@pytest.fixture(autouse=True)
def _media_and_clock(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    clock.reset()
    yield
    clock.reset()
