"""Rate limits on Django's cache (docs/security.md, "Rate limits").

Each scope in settings.RATE_LIMITS names URL path prefixes, the methods it counts and two budgets:
`rate` per client (the session cookie when the request carries one, else the address) and `ip_rate` per
address (so rotating cookies does not escape it). A budget is "N/S": N requests per S, where S is seconds or
a number with s/m/h ("120/m", "10/5m"). The window starts at a client's first counted request; once the
budget is spent the answer is 429 with Retry-After and a readable page (JSON for JSON clients).

`RateLimitMiddleware` applies the scopes by path. Views that want a finer budget (the demo's generate
endpoint, say) call `limited(request, "demo")`, which returns the 429 response to send, or None.

The counters live in the default cache: with the default per-process memory cache each gunicorn worker
counts on its own (the budget is then per worker); point CACHES at Redis for one count per site.
"""
from __future__ import annotations

import math
import re
import time

from django.conf import settings
from django.core.cache import cache
from django.http import JsonResponse
from django.shortcuts import render

_RATE = re.compile(r"^\s*(\d+)\s*/\s*(\d*)\s*([smh]?)\s*$")
_UNIT = {"": 1, "s": 1, "m": 60, "h": 3600}
clock = time.time  # tests replace it to step over a window


def parse_rate(text: str) -> tuple[int, int]:
    """'120/m' → (120, 60); '10/5m' → (10, 300); '3/20' → (3, 20)."""
    m = _RATE.match(str(text))
    if not m:
        raise ValueError(f"rate {text!r} is not N/S (e.g. 120/m, 10/5m, 30/60)")
    n, count, unit = int(m.group(1)), int(m.group(2) or 1), m.group(3)
    seconds = count * _UNIT[unit]
    if n < 1 or seconds < 1:
        raise ValueError(f"rate {text!r}: needs at least 1 request per at least 1 second")
    return n, seconds


def client_ip(request) -> str:
    """The caller's address; behind RATE_LIMIT_PROXY_COUNT trusted proxies, read from X-Forwarded-For."""
    proxies = int(getattr(settings, "RATE_LIMIT_PROXY_COUNT", 0))
    if proxies:
        hops = [h.strip() for h in request.META.get("HTTP_X_FORWARDED_FOR", "").split(",") if h.strip()]
        if len(hops) >= proxies:
            return hops[-proxies]
    return request.META.get("REMOTE_ADDR", "unknown")


def _spend(bucket: str, rate: str) -> int | None:
    """Count one request in `bucket`; the seconds to wait when its budget is spent, else None."""
    n, seconds = parse_rate(rate)
    now = clock()
    key = f"ratelimit:{bucket}"
    cache.add(key + ":t", now, seconds + 1)
    if cache.add(key, 1, seconds + 1):
        return None
    try:
        count = cache.incr(key)
    except ValueError:  # expired between add and incr
        cache.set(key, 1, seconds + 1)
        cache.set(key + ":t", now, seconds + 1)
        return None
    if count <= n:
        return None
    start = cache.get(key + ":t", now)
    if now - start >= seconds:  # the window is over (the cache kept the key a little longer): start again
        cache.set(key, 1, seconds + 1)
        cache.set(key + ":t", now, seconds + 1)
        return None
    return max(1, math.ceil(start + seconds - now))


def limited(request, scope: str):
    """The 429 response for `request` when `scope`'s budget is spent (counting this request), else None."""
    if not getattr(settings, "RATE_LIMITS_ENABLED", True):
        return None
    conf = settings.RATE_LIMITS[scope]
    ip = client_ip(request)
    cookie = request.COOKIES.get(settings.SESSION_COOKIE_NAME, "")
    waits = []
    if conf.get("rate"):
        client = f"s:{cookie[:64]}" if cookie else f"ip:{ip}"
        waits.append(_spend(f"{scope}:{client}", conf["rate"]))
    if conf.get("ip_rate"):
        waits.append(_spend(f"{scope}:addr:{ip}", conf["ip_rate"]))
    wait = max((w for w in waits if w), default=None)
    return None if wait is None else too_many(request, scope, wait)


def too_many(request, scope: str, wait: int):
    message = (f"Too many requests: please wait {wait} second{'s' if wait != 1 else ''} and try again. "
               "Nothing you have already submitted is lost.")
    wants_json = "json" in request.headers.get("Accept", "") or request.path.endswith(".json") \
        or request.path.startswith(tuple(settings.RATE_LIMITS[scope].get("json_paths", ())))
    if wants_json:
        resp = JsonResponse({"error": message, "retry_after": wait}, status=429)
    else:
        resp = render(request, "ratelimit.html", {"message": message, "wait": wait}, status=429)
    resp["Retry-After"] = str(wait)
    return resp


def scope_for(request) -> str | None:
    for scope, conf in settings.RATE_LIMITS.items():
        methods = conf.get("methods")
        if methods and request.method not in methods:
            continue
        if request.path.startswith(tuple(conf.get("paths", ()))):
            return scope
    return None


class RateLimitMiddleware:
    """Applies settings.RATE_LIMITS by path prefix, before any view work."""

    def __init__(self, get_response):
        self.get_response = get_response
        for conf in settings.RATE_LIMITS.values():  # a typo in a rate fails at start-up, not at the 121st request
            for key in ("rate", "ip_rate"):
                if conf.get(key):
                    parse_rate(conf[key])

    def __call__(self, request):
        scope = scope_for(request)
        if scope is not None:
            refused = limited(request, scope)
            if refused is not None:
                return refused
        return self.get_response(request)
