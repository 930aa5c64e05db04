"""Every page and interactive state checked with axe-core (WCAG 2.1 A/AA: zero violations) and the served
HTML with the Nu Html Checker (zero errors); researcher pages must not scroll sideways at 320 px.

One walk through the product collects both: axe runs in the page as the rater or researcher sees it (player
mounted, a candidate picked up, a refused ranking, a message shown), vnu on the bytes the server sent."""
import pytest
from django.conf import settings
from django.test import Client
from playwright.sync_api import expect

from backend.raters import clock
from backend.results.simulated import build_simulated_study
from backend.studies.models import Study
from tests.e2e.a11y import axe_violations, vnu_errors
from tests.fixtures import accounts
from tests.fixtures.studies import live_study as make_study

pytestmark = pytest.mark.django_db(transaction=True)
PLAYERS_SETTLED = ("() => window.motionEvalHooks?.players && window.motionEvalHooks?.players.length >= 1 && "
                   "window.motionEvalHooks?.players.every(p => p.state.ready || p.state.error || p.state.fallback)")

SCROLL_WIDTH = "new Promise(r => requestAnimationFrame(() => r(document.documentElement.scrollWidth)))"
# The innermost elements reaching past the right edge of the viewport, to say what makes a page scroll sideways.
TOO_WIDE = """[...document.querySelectorAll('body, body *')].filter(e => e.getBoundingClientRect().right > innerWidth + 1
  && !(e.parentElement && e.parentElement.closest('table, .table-wrap, pre')))
  .slice(-6).map(e => e.tagName.toLowerCase() + (e.className ? '.' + String(e.className).split(' ')[0] : '')
  + ' ' + Math.round(e.getBoundingClientRect().right))"""


@pytest.fixture
def browser_context_args(browser_context_args):
    """axe-core is injected as an inline script, which the pages' Content-Security-Policy would block
    (tests/e2e/test_csp.py checks the policy itself)."""
    return {**browser_context_args, "bypass_csp": True}


@pytest.fixture
def product(settings, tmp_path, django_user_model):
    settings.MEDIA_ROOT = tmp_path / "media"
    settings.RESULTS_BOOTSTRAP = 200
    clock.reset()
    cap = make_study(slug="cap", n_items=3, items_per_assignment=2, ratings_per_item=1, invite_token="inv",
                     title="Which description fits the motion?")
    mot = make_study(kind=Study.Kind.MOTION_RANKING, slug="mot", n_items=2, items_per_assignment=1,
                     ratings_per_item=1, invite_token="inv", title="Which motion fits the description?")
    user = accounts.researcher("ada")
    Study.objects.filter(pk__in=[cap.pk, mot.pk]).update(owner=user)  # the walk sees them as their owner
    cap.refresh_from_db()
    build_simulated_study(user, slug="demo", n_items=6, raters_per_item=2, seed=3)
    yield {"cap": cap, "mot": mot, "user": user}
    clock.reset()


def staff_cookie(user, live_server):
    c = Client()
    c.force_login(user)
    return {"name": settings.SESSION_COOKIE_NAME, "value": c.cookies[settings.SESSION_COOKIE_NAME].value,
            "url": live_server.url}


class Walk:
    """Visits pages, keeps the served HTML for vnu and collects axe violations per state."""

    def __init__(self, page, base):
        self.page, self.base, self.html, self.violations = page, base, {}, []

    def settle(self):
        if self.page.locator(".motion-player").count():
            self.page.wait_for_function(PLAYERS_SETTLED, timeout=30_000)

    def visit(self, name, path, expect_status=200):
        response = self.page.goto(self.base + path)
        assert response.status == expect_status, (path, response.status)
        self.keep(name, response.text())
        return response

    def keep(self, name, html):
        self.html[name] = html
        self.settle()
        self.check(name)

    def check(self, state):
        self.violations += axe_violations(self.page, state)

    def submit(self, name, ranking):
        self.page.fill("input[name=ranking]", ranking)
        before = self.page.url
        with self.page.expect_response(lambda r: r.request.method == "POST") as posted:
            self.page.get_by_role("button", name="Submit").click()
        response = posted.value
        if "application/json" in response.headers.get("content-type", ""):  # the ranking widget's fetch
            if response.headers.get("x-submission-outcome") in ("invalid", "playback", "wait"):
                # Refused in place; vnu checks the page the server sends for the same refusal without JavaScript.
                self.page.wait_for_function("() => document.querySelector('#ranking-errors li')")
                html = self.page.evaluate("""() => fetch(location.href, {method: 'POST',
                    body: new FormData(document.querySelector('form[data-ranking-form]'))}).then(r => r.text())""")
            else:  # the widget opens the next page
                self.page.wait_for_function("u => location.href !== u", arg=before)
                self.page.wait_for_load_state("networkidle")
                html = self.page.evaluate("fetch(location.href).then(r => r.text())")
        elif 300 <= response.status < 400:  # a redirect: the page shown is the next GET
            self.page.wait_for_load_state("networkidle")
            html = self.page.evaluate("fetch(location.href).then(r => r.text())")
        else:
            self.page.wait_for_load_state()
            html = response.text()
        self.keep(name, html)


def test_every_page_and_state_is_accessible_and_valid(page, live_server, product, tmp_path):
    page.set_viewport_size({"width": 1280, "height": 800})
    walk = Walk(page, live_server.url)
    # --- rater: caption ranking
    walk.visit("rater_start", "/r/cap/?invite=inv")
    with page.expect_navigation():
        page.get_by_role("button", name="I agree, start").click()
    walk.keep("rater_task_caption", page.evaluate("fetch(location.href).then(r => r.text())"))
    page.locator("li[data-index]").first.focus()
    page.keyboard.press("Space")  # a candidate picked up
    expect(page.locator(".rk-grabbed")).to_have_count(1)
    walk.check("rater_task_picked_up")
    page.keyboard.press("Space")
    page.fill("input[name=ranking]", "1,1")  # the widget's own live check
    walk.check("rater_task_typing_error")
    walk.submit("rater_task_refused", "1,1,2")
    expect(page.locator("#ranking-errors")).to_contain_text("not saved")
    walk.submit("rater_task_too_fast_message", "0,1,2,3,4,5")  # shown at once: refused by the 20 s rule
    expect(page.locator(".messages")).to_be_visible()
    clock.advance(600)
    walk.submit("rater_after_accept", "0,1,2,3,4,5")
    clock.advance(600)
    for _ in range(3):
        if "/done/" in page.url:
            break
        walk.submit(f"rater_more_{_}", "0,1,2,3,4,5")
        clock.advance(600)
    assert "/done/" in page.url, page.url
    # --- rater: motion ranking (six synchronised players)
    walk.visit("rater_start_motion", "/r/mot/?invite=inv")
    with page.expect_navigation():
        page.get_by_role("button", name="I agree, start").click()
    walk.keep("rater_task_motion", page.evaluate("fetch(location.href).then(r => r.text())"))
    # --- rater: a study that shows when Submit becomes possible (the countdown, Submit held)
    make_study(slug="cnt", n_items=1, items_per_assignment=1, ratings_per_item=1, invite_token="inv",
               show_submit_countdown=True, min_seconds=600)
    walk.visit("rater_start_countdown", "/r/cnt/?invite=inv")
    with page.expect_navigation():
        page.get_by_role("button", name="I agree, start").click()
    expect(page.get_by_role("button", name="Submit")).to_have_attribute("aria-disabled", "true")
    walk.keep("rater_task_countdown", page.evaluate("fetch(location.href).then(r => r.text())"))
    walk.visit("rater_problem", "/r/cap/?invite=wrong", expect_status=403)
    # --- researcher
    walk.visit("login", "/accounts/login/")
    page.context.add_cookies([staff_cookie(product["user"], live_server)])
    cap = product["cap"]
    clip = cap.items.exclude(motion=None).first().motion
    wide = {}
    for name, path in [("home", "/"), ("studies", "/studies/"), ("study_new", "/studies/new/"),
                       ("study", "/studies/cap/"), ("study_edit", "/studies/cap/edit/"),
                       ("study_import", "/studies/cap/import/"), ("progress", "/studies/cap/progress/"),
                       ("work", "/studies/cap/work/"), ("results", "/results/demo/"),
                       ("clip", f"/clips/{clip.uid}/view")]:
        walk.visit(name, path)
        page.set_viewport_size({"width": 320, "height": 800})
        if page.evaluate(SCROLL_WIDTH) > 320:
            wide[name] = [page.evaluate(SCROLL_WIDTH), *page.evaluate(TOO_WIDE)]
        page.set_viewport_size({"width": 1280, "height": 800})
    assignment = cap.assignments.first()
    walk.visit("work_assignment", f"/studies/cap/work/{assignment.pk}/")

    assert walk.html["results"].count("<svg") >= 5  # the figures are inline, so vnu checks them too
    assert "<metadata>" not in walk.html["results"]
    assert walk.violations == [], "\n".join(walk.violations)
    errors = vnu_errors(walk.html, tmp_path)
    assert errors == [], "\n".join(errors)
    assert wide == {}, wide  # researcher pages do not scroll sideways on a 320 px phone
