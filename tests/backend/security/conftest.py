import pytest


@pytest.fixture(autouse=True)
def _fast_results(settings):
    """Results computed inline with few bootstrap resamples: the tests are about who gets them."""
    settings.RESULTS_BOOTSTRAP = 50
    settings.RESULTS_INLINE_MAX_RANKINGS = 5000
