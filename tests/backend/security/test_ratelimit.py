"""Rate limits on the rater, log-in and demo paths: 429 with Retry-After and a readable page (or JSON),
per client and per address, configurable, and a window that ends."""
import pytest
from django.core.cache import cache
from django.test import Client

from backend import ratelimit

pytestmark = [pytest.mark.django_db]


@pytest.fixture(autouse=True)
def _fresh(settings, monkeypatch):
    cache.clear()
    now = [1_000_000.0]
    monkeypatch.setattr(ratelimit, "clock", lambda: now[0])
    settings.RATE_LIMITS = {
        "login": {"paths": ["/accounts/login/"], "methods": ["POST"], "rate": "3/5m", "ip_rate": "5/5m"},
        "rater": {"paths": ["/r/"], "rate": "4/m", "ip_rate": "6/m"},
        "demo": {"paths": ["/demo/"], "json_paths": ["/demo/api/"], "rate": "2/m"},
    }
    yield now
    cache.clear()


def test_parse_rate():
    assert ratelimit.parse_rate("120/m") == (120, 60)
    assert ratelimit.parse_rate("10/5m") == (10, 300)
    assert ratelimit.parse_rate("3/20") == (3, 20)
    assert ratelimit.parse_rate("1/h") == (1, 3600)
    for bad in ["", "x/m", "0/m", "5/0", "5/d", "-1/m", "5m"]:
        with pytest.raises(ValueError, match="rate"):
            ratelimit.parse_rate(bad)


def test_rater_pages_answer_429_with_retry_after_and_a_readable_page(client, make_study, _fresh):
    make_study(slug="open", status="live")
    # The first visit (no cookie yet) counts against the address, the next four against the session.
    codes = [client.get("/r/open/").status_code for _ in range(7)]
    assert 429 not in codes[:5] and codes[5:] == [429, 429]
    r = client.get("/r/open/")
    assert r.status_code == 429 and 1 <= int(r["Retry-After"]) <= 60
    html = r.content.decode()
    assert "Too many requests" in html and 'id="retry-after"' in html and "Nothing you have already submitted" in html
    _fresh[0] += 61  # the window ends
    assert client.get("/r/open/").status_code != 429


def test_the_address_budget_catches_rotating_cookies(make_study):
    make_study(slug="open", status="live")
    codes = [Client(HTTP_COOKIE=f"sessionid=fake{i}").get("/r/open/").status_code for i in range(8)]
    assert codes[:6].count(429) == 0 and codes[6:] == [429, 429]


def test_clients_are_counted_apart(make_study):
    make_study(slug="open", status="live")
    a = Client(REMOTE_ADDR="10.0.0.1")
    b = Client(REMOTE_ADDR="10.0.0.2")
    assert [a.get("/r/open/").status_code for _ in range(6)][-1] == 429
    assert b.get("/r/open/").status_code != 429


def test_login_posts_are_limited_but_the_page_is_not(client, researcher):
    for _ in range(3):
        assert client.post("/accounts/login/", {"username": "researcher", "password": "wrong"}).status_code == 200
    r = client.post("/accounts/login/", {"username": "researcher", "password": "pw-researcher-1"})
    assert r.status_code == 429 and "Retry-After" in r  # even the right password waits: no guessing race
    assert client.get("/accounts/login/").status_code == 200


def test_json_clients_get_json(client, settings):
    for _ in range(2):
        client.get("/demo/api/generate", HTTP_ACCEPT="application/json")
    r = client.get("/demo/api/generate")
    assert r.status_code == 429 and r.json()["retry_after"] >= 1 and "Too many requests" in r.json()["error"]


def test_researcher_pages_and_clips_are_not_limited(rc, make_study):
    make_study(slug="mine")
    assert all(rc.get("/studies/mine/").status_code == 200 for _ in range(10))


def test_limits_can_be_switched_off(client, settings, make_study):
    settings.RATE_LIMITS_ENABLED = False
    make_study(slug="open", status="live")
    assert all(client.get("/r/open/").status_code != 429 for _ in range(10))


def test_proxy_count_reads_the_forwarded_address(settings, make_study):
    settings.RATE_LIMIT_PROXY_COUNT = 1
    make_study(slug="open", status="live")
    # Our proxy appends the address it saw; what the client wrote before it is not trusted.
    codes = [Client(HTTP_X_FORWARDED_FOR=f"198.51.100.{i}, 203.0.113.{i % 2}").get("/r/open/").status_code
             for i in range(8)]
    assert 429 not in codes  # two real clients behind the proxy, four cookie-less requests each
    codes = [Client(HTTP_X_FORWARDED_FOR=f"198.51.100.{i}, 203.0.113.5").get("/r/open/").status_code
             for i in range(8)]
    assert codes[-1] == 429  # a forged first hop does not make a new client


def test_a_bad_rate_in_settings_fails_at_start_up(settings):
    settings.RATE_LIMITS = {"rater": {"paths": ["/r/"], "rate": "lots"}}
    with pytest.raises(ValueError, match="lots"):
        ratelimit.RateLimitMiddleware(lambda r: None)
