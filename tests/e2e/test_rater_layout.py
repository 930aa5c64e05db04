"""The rater's task page in Chromium: at 1280x800 the motion, every candidate and the ranking field are on
screen together (caption and motion ranking); on a phone they stack; a refused ranking comes back with its
problems next to the field, focused and in view, the text kept; without JavaScript or WebGL the motion is
the pre-rendered poster and video, or an honest note while it is being made.

Screenshots go to artifacts/screenshots (and docs/img with MOTIONEVAL_UPDATE_DOCS_IMG=1)."""
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import expect

from backend.raters import clock
from backend.studies import previews
from backend.studies.models import MotionClip, Study
from tests.fixtures.studies import live_study as make_study

ROOT = Path(__file__).resolve().parents[2]
DOCS_IMG = ROOT / "docs" / "img"
SCREENSHOTS = ROOT / "artifacts" / "screenshots"  # as tests/e2e/conftest.py's screenshot fixture
UPDATE_DOCS = os.environ.get("MOTIONEVAL_UPDATE_DOCS_IMG") == "1"
# Predicates are functions, not expression strings: the page's Content-Security-Policy forbids eval.
SETTLED = ("() => window.motionEvalHooks?.players && window.motionEvalHooks?.players.length >= {n} && "
           "window.motionEvalHooks?.players.every(p => p.state.ready || p.state.error || p.state.fallback)")
pytestmark = pytest.mark.django_db(transaction=True)


@pytest.fixture
def media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    clock.reset()
    yield settings.MEDIA_ROOT
    clock.reset()


def start(page, base, slug):
    page.goto(f"{base}/r/{slug}/?invite=inv")
    page.get_by_role("button", name="I agree, start").click()
    expect(page).to_have_url(re.compile(r"/task/\d+/$"))


def in_view(page, locator, width, height):
    """Every element of `locator` lies wholly inside the viewport (no scrolling needed)."""
    boxes = locator.evaluate_all("els => els.map(e => { const r = e.getBoundingClientRect();"
                                 " return [r.left, r.top, r.right, r.bottom]; })")
    assert boxes, "nothing to check"
    return [b for b in boxes if not (b[0] >= 0 and b[1] >= 0 and b[2] <= width + 0.5 and b[3] <= height + 0.5)]


def keep(screenshot, name):
    path = screenshot(name)
    if UPDATE_DOCS:
        DOCS_IMG.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, DOCS_IMG / f"{name}.png")


def render_preview(clip):
    """Render the clip's real pyrender preview into media storage (what the worker task writes)."""
    from worker.render.preview import render_clip

    with clip.joints.open("rb") as f:
        joints = np.load(f, allow_pickle=False)
    prefix = Path(clip.joints.storage.path(previews.preview_prefix(clip)))
    prefix.parent.mkdir(parents=True, exist_ok=True)
    render_clip(joints[:20], clip.skeleton, str(prefix), formats=("mp4", "png"), size=160)
    assert previews.refresh(clip) == "ready"


def test_caption_task_fits_one_laptop_screen(page, live_server, media, screenshot):
    make_study(slug="cap", n_items=2, items_per_assignment=2, ratings_per_item=1, invite_token="inv",
               title="Which description fits the motion?")
    page.set_viewport_size({"width": 1280, "height": 800})
    start(page, live_server.url, "cap")
    page.wait_for_function(SETTLED.format(n=1), timeout=30_000)
    assert page.locator(".mp-view").count() == 1
    for what in (".mp-stage", ".mp-controls", "li[data-index]", "#ranking", "button[type=submit]"):
        assert in_view(page, page.locator(what), 1280, 800) == [], what
    assert page.locator("li[data-index]").count() == 6
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280
    keep(screenshot, "rater_task")


def test_motion_task_fits_one_laptop_screen_and_stacks_on_a_phone(page, live_server, media, screenshot):
    make_study(kind=Study.Kind.MOTION_RANKING, slug="mot", n_items=1, items_per_assignment=1, ratings_per_item=1,
               invite_token="inv", title="Which motion fits the description?")
    page.set_viewport_size({"width": 1280, "height": 800})
    start(page, live_server.url, "mot")
    page.wait_for_function(SETTLED.format(n=6), timeout=60_000)
    for what in (".motion-grid .mp-stage", ".motion-grid > .mp-controls", ".description", "li[data-index]",
                 "#ranking", "button[type=submit]"):
        assert in_view(page, page.locator(what), 1280, 800) == [], what
    assert page.locator(".motion-grid .mp-stage").count() == 6
    keep(screenshot, "rater_task_motion")

    page.set_viewport_size({"width": 390, "height": 844})  # a phone: stacked, nothing sideways
    grid = page.locator(".stimulus").bounding_box()
    form = page.locator(".ranking-form").bounding_box()
    assert form["y"] >= grid["y"] + grid["height"] - 1
    assert page.evaluate("document.documentElement.scrollWidth") <= 390
    assert page.locator(".motion-grid .mp-stage").first.bounding_box()["width"] >= 150
    keep(screenshot, "rater_task_phone")


def test_refused_ranking_shows_its_problems_focused_next_to_the_field(page, live_server, media, screenshot):
    make_study(slug="cap", n_items=2, items_per_assignment=2, ratings_per_item=1, invite_token="inv")
    page.set_viewport_size({"width": 1280, "height": 800})
    start(page, live_server.url, "cap")
    page.wait_for_function(SETTLED.format(n=1), timeout=30_000)
    page.fill("#ranking", "2,1,3,3")
    page.evaluate("document.querySelector('form[data-ranking-form]').submit()")  # past the widget: the server refuses
    errors = page.locator("#ranking-errors")
    expect(errors).to_contain_text("Your answer was not saved")
    expect(errors).to_contain_text("3 is listed twice.")
    expect(errors).to_contain_text("0, 4 and 5 are missing.")
    assert page.evaluate("document.activeElement.id") == "ranking"
    assert page.input_value("#ranking") == "2,1,3,3"  # the rater's text is kept
    assert in_view(page, errors, 1280, 800) == [] and in_view(page, page.locator("#ranking"), 1280, 800) == []
    assert page.get_attribute("#ranking", "aria-invalid") == "true"
    assert page.get_attribute("#ranking", "aria-describedby").split()[0] == "ranking-errors"
    assert page.get_attribute("#ranking-errors", "aria-live") == "polite"
    assert page.locator("[role=alert]").count() == 0  # announced once, through the focused field
    assert page.title().startswith("Not saved:")
    keep(screenshot, "rater_refused")
    page.fill("#ranking", "5 4 3 2 1 0")  # spaces are fine: the same grammar as the server's
    expect(errors).to_be_empty()
    expect(page.locator("li[data-index]").first).to_have_attribute("data-index", "5")


def test_without_javascript_the_motion_is_the_poster_and_video(browser, live_server, media):
    study = make_study(slug="cap", n_items=2, items_per_assignment=2, ratings_per_item=1, invite_token="inv")
    for item in study.items.all():
        render_preview(item.motion)
    context = browser.new_context(java_script_enabled=False, viewport={"width": 1280, "height": 800})
    try:
        page = context.new_page()
        start(page, live_server.url, "cap")
        video = page.locator(".motion-player video.mp-video")
        expect(video).to_be_visible()
        uid = re.search(r"/clips/([0-9a-f-]+)\.mp4", video.get_attribute("src")).group(1)
        assert video.get_attribute("poster") == f"/clips/{uid}.png"
        assert page.request.get(f"{live_server.url}/clips/{uid}.png").headers["content-type"] == "image/png"
        assert in_view(page, video, 1280, 800) == [] and in_view(page, page.locator("#ranking"), 1280, 800) == []
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "rater_no_js.png"))  # this context's page, not the fixture's
        if UPDATE_DOCS:
            shutil.copyfile(SCREENSHOTS / "rater_no_js.png", DOCS_IMG / "rater_no_js.png")
        # A clip whose preview is still being made says so instead of showing an empty box.
        MotionClip.objects.filter(uid=uid).update(preview_state="queued")
        for ext in ("mp4", "png"):
            Path(media / f"previews/{uid}.{ext}").unlink()
        page.reload()
        expect(page.locator(".motion-player .mp-note")).to_contain_text("being made")
    finally:
        context.close()


def test_without_webgl_the_served_preview_plays_with_its_poster(browser_type, browser_type_launch_args, live_server,
                                                               media):
    study = make_study(kind=Study.Kind.MOTION_RANKING, slug="mot", n_items=1, n_candidates=2, items_per_assignment=1,
                       ratings_per_item=1, invite_token="inv")
    first, second = [c.motion for c in study.items.get().candidates.order_by("id")]
    render_preview(first)
    MotionClip.objects.filter(pk=second.pk).update(preview_state="queued")
    args = [*browser_type_launch_args["args"], "--disable-webgl", "--disable-3d-apis"]
    browser = browser_type.launch(**{**browser_type_launch_args, "args": args})
    try:
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        start(page, live_server.url, "mot")
        page.wait_for_function(SETTLED.format(n=2), timeout=30_000)
        assert page.locator(".mp-view").count() == 0
        video = page.locator("video.mp-video")
        expect(video).to_have_count(1)
        assert video.get_attribute("poster") == f"/clips/{first.uid}.png"
        page.wait_for_function("() => document.querySelector('video.mp-video').readyState >= 2", timeout=15_000)
        notes = page.locator(".mp-note")
        assert any("still being made" in notes.nth(i).inner_text() for i in range(notes.count()))
    finally:
        browser.close()


# ---------------------------------------------------------------- issue 18: phones, keyboard, refusals, the countdown

PHONE = {"viewport": {"width": 390, "height": 844}, "has_touch": True, "is_mobile": True, "device_scale_factor": 2}


@pytest.fixture
def phone(browser, browser_context_args):
    context = browser.new_context(**{**browser_context_args, **PHONE})
    yield context.new_page()
    context.close()


def touch_gesture(page, points, hold_ms=0, step_ms=20):
    """A finger through the browser's own input pipeline (touch-action, scrolling and pointer events as on a
    phone): down at points[0], optionally resting hold_ms, moving through the rest, lifted at the last."""
    cdp = page.context.new_cdp_session(page)
    try:
        def send(kind, pts):
            cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": [{"x": x, "y": y} for x, y in pts]})

        send("touchStart", points[:1])
        if hold_ms:
            page.wait_for_timeout(hold_ms)
        for p in points[1:]:
            send("touchMove", [p])
            page.wait_for_timeout(step_ms)
        send("touchEnd", [])
        page.wait_for_timeout(300)
    finally:
        cdp.detach()


def steps(x, y0, y1, n=12):
    return [(x, y0 + (y1 - y0) * i / n) for i in range(n + 1)]


def centre(locator):
    b = locator.bounding_box()
    return b["x"] + b["width"] / 2, b["y"] + b["height"] / 2


ORDER = "() => [...document.querySelectorAll('li[data-index]')].map(li => li.dataset.index).join(',')"


def test_on_a_phone_a_swipe_over_a_caption_scrolls_and_the_handle_or_a_long_press_drags(phone, live_server, media):
    make_study(slug="cap", n_items=2, items_per_assignment=2, ratings_per_item=1, invite_token="inv")
    page = phone
    start(page, live_server.url, "cap")
    page.wait_for_function(SETTLED.format(n=1), timeout=30_000)
    assert page.get_attribute("#ranking", "inputmode") == "text"  # a keyboard with a space bar and a comma
    first = page.locator("li[data-index]").first
    first.evaluate("el => window.scrollTo(0, window.scrollY + el.getBoundingClientRect().top - 560)")
    page.wait_for_timeout(200)
    before = page.evaluate("window.scrollY")
    x, y = centre(first.locator(".text"))
    assert 500 < y < 844
    touch_gesture(page, steps(x - 60, y, y - 300))  # a vertical swipe starting on the caption's text
    assert page.evaluate("window.scrollY") > before + 100, "the page did not scroll"
    assert page.input_value("#ranking") == "" and page.evaluate(ORDER) == "0,1,2,3,4,5"
    assert page.locator("li[data-rank]").count() == 0

    # The handle (a finger-sized strip at the card's right edge) drags at once.
    first.scroll_into_view_if_needed()
    handle = first.locator(".rk-handle")
    expect(handle).to_be_visible()
    assert handle.bounding_box()["width"] >= 44
    hx, hy = centre(handle)
    third = page.locator("li[data-index]").nth(2)
    ty = third.bounding_box()["y"] + third.bounding_box()["height"] * 0.75
    touch_gesture(page, steps(hx, hy, ty))
    assert page.evaluate(ORDER) == "1,2,0,3,4,5"
    assert page.input_value("#ranking") == "1,2,0,3,4,5"
    expect(page.locator("li[data-index]").first).to_have_attribute("data-rank", "1st")
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / "rater_task_touch.png"))  # this context's page, not the fixture's
    if UPDATE_DOCS:
        shutil.copyfile(SCREENSHOTS / "rater_task_touch.png", DOCS_IMG / "rater_task_touch.png")

    # A long press on the text drags too.
    item = page.locator('li[data-index="5"]')
    item.scroll_into_view_if_needed()
    x, y = centre(item.locator(".text"))
    top = page.locator("li[data-index]").first.bounding_box()["y"]
    touch_gesture(page, [(x, y), *steps(x, y, top + 2)], hold_ms=700)
    assert page.evaluate(ORDER).startswith("5,")
    assert page.input_value("#ranking").startswith("5,")


def test_places_show_once_placed_and_a_skip_link_leads_the_keyboard_to_the_candidates(page, live_server, media):
    make_study(slug="cap", n_items=2, items_per_assignment=2, ratings_per_item=1, invite_token="inv")
    page.set_viewport_size({"width": 1280, "height": 800})
    start(page, live_server.url, "cap")
    page.wait_for_function(SETTLED.format(n=1), timeout=30_000)
    before = "el => getComputedStyle(el, '::before').content"
    assert page.locator("li[data-index]").first.evaluate(before) in ("none", "normal", '""')  # no ranking yet
    page.evaluate("document.activeElement && document.activeElement.blur()")
    presses = []
    for _ in range(4):
        page.keyboard.press("Tab")
        presses.append(page.evaluate("document.activeElement.textContent.trim().slice(0, 40)"))
        if page.evaluate("document.activeElement.textContent.trim()") == "Skip to the ranking":
            break
    assert presses[-1] == "Skip to the ranking", presses
    expect(page.locator("a.skip-link", has_text="Skip to the ranking")).to_be_in_viewport()
    page.keyboard.press("Enter")
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.dataset.index") == "0"  # the first candidate, past the player
    assert len(presses) <= 2
    page.keyboard.press("Alt+ArrowDown")
    assert page.locator("li[data-index]").first.evaluate(before) == '"1st"'
    assert page.input_value("#ranking") == "1,0,2,3,4,5"


def test_a_refused_ranking_keeps_the_player_and_the_place(page, live_server, media):
    make_study(slug="cap", n_items=2, items_per_assignment=2, ratings_per_item=1, invite_token="inv")
    page.set_viewport_size({"width": 1280, "height": 800})
    start(page, live_server.url, "cap")
    page.wait_for_function(SETTLED.format(n=1), timeout=30_000)
    page.evaluate("window.__samePage = true")
    page.wait_for_function("() => window.motionEvalHooks?.players[0].frame > 5", timeout=15_000)
    page.fill("#ranking", "2,1,3,3")
    with page.expect_response(lambda r: r.request.method == "POST") as posted:
        page.get_by_role("button", name="Submit").click()
    assert posted.value.status == 400
    errors = page.locator("#ranking-errors")
    expect(errors).to_contain_text("Your answer was not saved")
    expect(errors).to_contain_text("3 is listed twice.")
    assert page.evaluate("window.__samePage") is True  # no reload: the animation plays on
    assert page.evaluate("window.motionEvalHooks?.players[0].playing")
    expect(page.locator("h1")).to_be_in_viewport()  # the task heading stays where it was
    assert page.evaluate("document.activeElement.id") == "ranking"
    assert page.get_attribute("#ranking", "aria-invalid") == "true"
    assert page.get_attribute("#ranking", "aria-describedby").split()[0] == "ranking-errors"
    assert page.locator("[role=alert]").count() == 0
    assert page.title().startswith("Not saved:")
    clock.advance(30)
    page.fill("#ranking", "5 4 3 2 1 0")
    page.get_by_role("button", name="Submit").click()
    expect(page.get_by_text("Task 2 of 2")).to_be_visible()


def test_the_optional_countdown_shows_when_submit_becomes_possible(page, live_server, media):
    make_study(slug="cap", n_items=2, items_per_assignment=2, ratings_per_item=1, invite_token="inv", min_seconds=8,
               show_submit_countdown=True)
    page.set_viewport_size({"width": 1280, "height": 800})
    posts = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    start(page, live_server.url, "cap")
    posts.clear()
    button = page.get_by_role("button", name="Submit")
    expect(button).to_have_attribute("aria-disabled", "true")
    expect(page.locator("#submit-wait")).to_contain_text(re.compile(r"you can submit in [1-8] seconds?"))
    page.fill("#ranking", "0,1,2,3,4,5")
    page.press("#ranking", "Enter")  # Playwright's click would wait for the button to become enabled
    button.click(force=True)
    page.wait_for_timeout(300)
    assert posts == [] and "/task/" in page.url  # held back while the countdown runs: nothing sent
    expect(page.locator(".rk-status")).to_contain_text("you can submit in")
    expect(page.locator("#submit-wait")).to_have_text("You can submit now.", timeout=12_000)
    expect(button).not_to_have_attribute("aria-disabled", "true")
    button.click()
    expect(page.get_by_text("Task 2 of 2")).to_be_visible()
