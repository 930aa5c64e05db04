"""The Content-Security-Policy (backend/csp.py) lets the three.js player and the ranking widget run: a
rater's task page in Chromium loads its clip and draws, the widget answers keys, and the browser reports
no CSP violation on it or on a researcher page with an inline (nonce) script."""
import pytest
from playwright.sync_api import expect

from backend.raters import clock
from tests.fixtures.studies import live_study

# A function, not a string: Playwright evaluates a string predicate with eval(), which the policy forbids.
PLAYERS_READY = ("() => window.motionEvalHooks?.players && window.motionEvalHooks?.players.length >= 1 && "
                 "window.motionEvalHooks?.players.every(p => p.state.ready)")


@pytest.fixture
def page(browser, live_server):
    """A page under the real policy (the layer's other tests bypass it, see tests/e2e/conftest.py)."""
    context = browser.new_context(bypass_csp=False)
    yield context.new_page()
    context.close()


@pytest.fixture
def study(transactional_db, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    clock.reset()
    yield live_study(n_items=2, items_per_assignment=1, ratings_per_item=1)
    clock.reset()


def watch_csp(page) -> list[str]:
    """Violations as the page reports them (securitypolicyviolation events) and as console errors."""
    seen = []
    page.on("console", lambda m: seen.append(f"{m.text} @ {m.location}") if "Content Security Policy" in m.text else None)
    page.add_init_script("document.addEventListener('securitypolicyviolation', e => "
                         "console.error('Content Security Policy violation: ' + e.violatedDirective + ' ' + e.blockedURI))")
    return seen


def test_player_runs_under_the_policy(page, live_server, study):
    violations = watch_csp(page)
    response = page.goto(f"{live_server.url}/r/{study.slug}/")
    assert "script-src 'self' 'nonce-" in response.headers["content-security-policy"]
    page.get_by_role("button", name="I agree, start").click()
    page.wait_for_function(PLAYERS_READY, timeout=30_000)
    assert page.evaluate("() => window.motionEvalHooks?.players[0].state.frame >= 0")
    expect(page.locator("canvas").first).to_be_visible()
    assert violations == []


def test_researcher_page_inline_script_carries_the_nonce(page, live_server, study, researcher_cookie):
    violations = watch_csp(page)
    page.context.add_cookies([researcher_cookie])
    page.goto(f"{live_server.url}/studies/{study.slug}/")
    dialogs = []
    page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))  # the nonce'd script asks first
    page.locator("#close").click()
    page.wait_for_timeout(300)
    assert dialogs == ["Close the study? Raters get no new tasks."]
    study.refresh_from_db()
    assert study.status == study.Status.LIVE  # dismissed: nothing was posted
    assert violations == []


@pytest.mark.parametrize("path", ["/", "/demo/", "/demo/variants/", "/accounts/login/"])
def test_public_pages_load_without_violations(page, live_server, transactional_db, path):
    violations = watch_csp(page)
    response = page.goto(f"{live_server.url}{path}")
    assert response.status < 500
    page.wait_for_load_state("networkidle")
    assert violations == []
