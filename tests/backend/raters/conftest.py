import pytest

from backend.raters import clock


@pytest.fixture(autouse=True)
def _clock():
    """Every test starts on the real clock (tests move it to skip the minimum seconds per task)."""
    clock.reset()
    yield
    clock.reset()
