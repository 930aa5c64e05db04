"""The server clock of the rater flow.

Every rule that depends on time (the 20-second rule, task expiry, completion times) reads `now()` from
here and never `timezone.now()` directly, so tests can move time instead of sleeping:

    from backend.raters import clock
    clock.advance(25)            # everything after this sees the clock 25 s later
    with clock.frozen():          # time stands still inside the block
        ...
    clock.reset()                 # back to the real clock

The offset is process-wide on purpose: Django's live test server runs in a thread of the test process,
so a Playwright test that advances the clock moves the server's clock too.
"""
import threading
from contextlib import contextmanager
from datetime import datetime, timedelta

from django.utils import timezone

_lock = threading.Lock()
_offset = timedelta(0)
_frozen_at: datetime | None = None


def now() -> datetime:
    """The current time (timezone-aware), shifted by whatever tests asked for."""
    base = _frozen_at if _frozen_at is not None else timezone.now()
    return base + _offset


def advance(seconds: float) -> datetime:
    """Move the clock forward (or back, with a negative number) and return the new time."""
    global _offset
    with _lock:
        _offset += timedelta(seconds=seconds)
    return now()


def reset() -> None:
    """Back to the real clock."""
    global _offset, _frozen_at
    with _lock:
        _offset = timedelta(0)
        _frozen_at = None


@contextmanager
def frozen(at: datetime | None = None):
    """Stop the clock (at `at`, or at the current time) for the duration of the block."""
    global _frozen_at, _offset
    with _lock:
        saved = (_frozen_at, _offset)
        _frozen_at, _offset = (at if at is not None else now()), timedelta(0)
    try:
        yield
    finally:
        with _lock:
            _frozen_at, _offset = saved
