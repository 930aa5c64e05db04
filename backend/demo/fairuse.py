"""Fair use of the demo: who a visitor is (a salted hash of their address, nothing stored in clear), how
many new requests they may make, how long a prompt may be. The limits are settings (docs/demo.md)."""
import hashlib
from dataclasses import dataclass
from datetime import timedelta

from django.conf import settings
from django.utils import timezone

from backend.demo.models import DemoRequest


class Refused(Exception):
    """A request the demo will not queue; ``status`` is the HTTP status, ``retry_after`` seconds or None."""

    def __init__(self, message: str, status: int = 429, retry_after: int | None = None):
        super().__init__(message)
        self.status, self.retry_after = status, retry_after


def client_address(request) -> str:
    if settings.DEMO_TRUST_X_FORWARDED_FOR and request.headers.get("X-Forwarded-For"):
        return request.headers["X-Forwarded-For"].split(",")[0].strip()
    return request.META.get("REMOTE_ADDR", "")


def visitor_id(request) -> str:
    return hashlib.sha256(f"{settings.SECRET_KEY}|demo-visitor|{client_address(request)}".encode()).hexdigest()[:32]


@dataclass(frozen=True)
class Prompt:
    text: str
    notices: list[str]


def clean_prompt(raw, max_chars: int | None = None) -> Prompt:
    """Whitespace collapsed; over-long prompts cut at a word boundary with a notice. Empty is refused."""
    max_chars = max_chars or settings.DEMO_MAX_PROMPT_CHARS
    if not isinstance(raw, str):
        raise Refused("The prompt must be text.", status=400)
    text = " ".join(raw.split())
    if not text:
        raise Refused("Type a description of a motion first (the prompt is empty).", status=400)
    notices = []
    if len(text) > max_chars:
        cut = text[:max_chars + 1].rsplit(" ", 1)[0] if " " in text[:max_chars + 1] else text[:max_chars]
        notices.append(f"Your prompt has {len(text):,} characters; only the first {len(cut):,} were used "
                       f"(the demo takes at most {max_chars:,}).")
        text = cut
    return Prompt(text, notices)


def check_allowed(visitor: str):
    """Raise Refused when this visitor, or the demo as a whole, has too much waiting or asked too often."""
    pending = DemoRequest.objects.filter(status__in=[DemoRequest.Status.QUEUED, DemoRequest.Status.RUNNING],
                                         kind__in=[DemoRequest.Kind.GENERATE, DemoRequest.Kind.DESCRIBE])
    if pending.filter(visitor=visitor).count() >= settings.DEMO_QUEUE_CAP_PER_VISITOR:
        raise Refused(f"You already have {settings.DEMO_QUEUE_CAP_PER_VISITOR} requests waiting; wait for them "
                      "to finish before asking for more.", retry_after=5)
    if pending.count() >= settings.DEMO_QUEUE_CAP:
        raise Refused("The demo is busy: its queue is full. Try again in a minute.", status=503, retry_after=60)
    since = timezone.now() - timedelta(seconds=settings.DEMO_RATE_WINDOW_S)
    recent = DemoRequest.objects.filter(visitor=visitor, created_at__gte=since).order_by("created_at")
    if recent.count() >= settings.DEMO_RATE_LIMIT:
        oldest = recent.first().created_at
        wait = int((oldest - since).total_seconds()) + 1
        raise Refused(f"You have made {settings.DEMO_RATE_LIMIT} requests in the last "
                      f"{settings.DEMO_RATE_WINDOW_S // 60} minutes, the most the demo allows; try again in "
                      f"{wait} s. Results you already asked for stay available.", retry_after=wait)
