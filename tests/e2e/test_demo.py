"""A demo visitor in Chromium: the landing page, a prompt typed and queued behind other work (queue position
and progress shown), two samples playing side by side (canvas pixels change), "describe this motion", the
BVH and .npy downloads parsed, a bad upload explained, the permanent link and the token gallery.
Runs against a live server and a real `models` worker with tiny random-weight demo checkpoints."""
import io
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import expect

from worker.motion.bvh import bvh_to_joints

pytestmark = [pytest.mark.django_db(transaction=True), pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]
READY = ("(n) => window.motionEvalHooks?.players && window.motionEvalHooks?.players.length >= n && "
         "window.motionEvalHooks?.players.every(p => p.state.ready || p.state.error || p.state.fallback)")


@pytest.fixture(scope="module", autouse=True)
def frontend_build():
    bundle = ROOT / "backend" / "static" / "frontend" / "demo.js"
    sources = [p for p in (ROOT / "frontend" / "src").rglob("*") if p.is_file()]
    if not bundle.exists() or bundle.stat().st_mtime < max(p.stat().st_mtime for p in sources):
        import subprocess
        subprocess.run(["npm", "run", "build"], cwd=ROOT / "frontend", check=True, capture_output=True)


@pytest.fixture(scope="session")
def demo_services(demo_services_shipped):
    """The browser test runs on the shipped demo models when the repository has them."""
    return demo_services_shipped


def canvas_png(locator) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(locator.screenshot())).convert("RGB"), dtype=np.int16)


def test_visitor_generates_describes_and_downloads(page, live_server, demo_backend, screenshot, tmp_path):
    base = live_server.url
    page.set_viewport_size({"width": 1280, "height": 900})
    page.goto(f"{base}/")
    expect(page.get_by_role("heading", name="MotionEval")).to_be_visible()
    page.wait_for_function(READY, arg=1, timeout=30_000)
    expect(page.get_by_role("link", name="Researcher pages")).to_have_attribute("href", "/studies/")
    screenshot("demo-landing")

    # the token gallery keeps the one worker busy for a few seconds, so the visitor's request queues behind it
    page.goto(f"{base}/demo/tokens/")
    expect(page.locator("#result-status")).to_contain_text(re.compile("Queued|Running|Computing"))

    page.goto(f"{base}/demo/")
    page.get_by_role("button", name="a person jumps forward twice then waves").click()
    expect(page.locator("#prompt")).to_have_value("a person jumps forward twice then waves")
    page.get_by_label("2", exact=True).check()
    page.get_by_role("button", name="Generate").click()
    status = page.locator("#t2m-status")
    expect(status).to_contain_text(re.compile(r"Queued: \d+ request\(s\) ahead|Queued: yours is next|Running"),
                                   timeout=20_000)
    expect(status.locator("progress")).to_be_visible()
    screenshot("demo-progress")

    cards = page.locator("#t2m-results .demo-card")
    expect(cards).to_have_count(2, timeout=120_000)
    page.wait_for_function(READY, arg=2, timeout=30_000)
    expect(cards.first.locator(".demo-length")).to_contain_text(re.compile(r"\d+\.\d s · \d+ frames at 20 fps"))
    canvas = cards.first.locator(".mp-view")
    before = canvas_png(canvas)
    time.sleep(0.6)
    after = canvas_png(canvas)
    assert np.abs(before - after).max() > 40, "the canvas did not change between frames: not playing"
    page.locator("#t2m-results .demo-prompt").scroll_into_view_if_needed()
    screenshot("demo-results")
    shutil.copy(Path(screenshot("demo-results")), ROOT / "docs" / "img" / "demo.png")

    cards.first.get_by_role("button", name="Describe this motion").click()
    expect(cards.first.locator(".caption-beam")).not_to_be_empty(timeout=60_000)
    expect(cards.first.locator(".caption-samples li")).to_have_count(3)
    screenshot("demo-described")

    with page.expect_download() as dl:
        cards.first.get_by_role("link", name="BVH").click()
    bvh_path = tmp_path / "motion.bvh"
    dl.value.save_as(bvh_path)
    bvh = bvh_to_joints(bvh_path.read_text())
    with page.expect_download() as dl:
        cards.first.get_by_role("link", name=".npy joints").click()
    npy_path = tmp_path / "motion.npy"
    dl.value.save_as(npy_path)
    joints = np.load(npy_path, allow_pickle=False)
    assert joints.ndim == 3 and joints.shape[1:] == (22, 3)
    # BVH keeps one length per bone: the root path comes back exactly, joints of stretching bones within mm on average
    assert np.abs(bvh[:, 0] - joints[:, 0]).max() < 1e-3 and np.abs(bvh - joints).mean() < 0.01

    bad = tmp_path / "notes.npy"
    bad.write_text("these are my notes, not a motion")
    page.set_input_files("#upload-file", str(bad))
    page.get_by_role("button", name="Describe the upload").click()
    expect(page.locator("#m2t-status [role=alert]")).to_contain_text("not a NumPy .npy/.npz file")

    page.get_by_label("Corpus clip (MotionEval-Synth)").select_option(index=1)
    page.get_by_role("button", name="Describe this clip").click()
    expect(page.locator("#m2t-results .caption-beam")).not_to_be_empty(timeout=60_000)
    raw = page.locator("#m2t-results details.caption-raw")  # the model's own words, one click away
    raw.locator("summary").click()
    expect(raw.locator(".caption-raw-beam")).not_to_be_empty()

    link = page.locator("#t2m-results .demo-permalink a").get_attribute("href")
    page.goto(f"{base}{link}")
    expect(page.locator("#results .demo-card")).to_have_count(2, timeout=30_000)
    expect(page.locator(".demo-prompt-text")).to_have_text("“a person jumps forward twice then waves”")
    screenshot("demo-permalink")

    page.goto(f"{base}/demo/tokens/")
    expect(page.locator(".token").first).to_be_visible(timeout=120_000)
    page.wait_for_function(READY, arg=12, timeout=60_000)
    expect(page.locator("figcaption").first).to_contain_text("codebook entries are never used")
    screenshot("demo-tokens")


def test_html_in_a_prompt_stays_inert(page, live_server, demo_backend):
    page.goto(f"{live_server.url}/demo/")
    page.fill("#prompt", '<img src=x onerror="window.__pwned=1"> a person waves <script>window.__pwned=2</script>')
    page.get_by_role("button", name="Generate").click()
    expect(page.locator(".demo-prompt-text")).to_contain_text("<img src=x", timeout=60_000)
    assert page.evaluate("window.__pwned") is None


# ---------------------------------------------------------------- issue 18: layout and feedback (no model worker needed)

PHONE = {"viewport": {"width": 390, "height": 844}, "has_touch": True, "is_mobile": True}


def fake_token_gallery(n_codes=24):
    """A finished token gallery, as the worker would have stored it (usage counts and decoded segments)."""
    from django.conf import settings
    from django.core.files.base import ContentFile
    from django.core.files.storage import default_storage

    from backend.demo import jobs, tokens
    from backend.demo.models import DemoRequest
    from worker.render.synthetic import walking_figure

    params = {"checkpoint": settings.DEMO_T2M_CHECKPOINT, "corpus_clips": 300}
    usage = [100 - 4 * i if i < 20 else 0 for i in range(n_codes)]  # the top token: 100 of 1,240 uses, "8.06 %"
    req = DemoRequest.objects.create(
        kind=DemoRequest.Kind.TOKENS, key=jobs.request_key(DemoRequest.Kind.TOKENS, params), params=params,
        visitor="test", status=DemoRequest.Status.DONE,
        result={"checkpoint": params["checkpoint"], "n_codes": n_codes, "unit": 4, "fps": 20, "skeleton": "humanml3d",
                "usage": usage, "corpus_clips": 300})
    segments = np.stack([walking_figure("humanml3d", 4, speed=0.5 + 0.01 * i) for i in range(n_codes)])
    buf = io.BytesIO()
    np.save(buf, segments.astype(np.float32), allow_pickle=False)
    default_storage.save(tokens.segments_name(req), ContentFile(buf.getvalue()))
    return req


@pytest.fixture
def own_media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    return settings.MEDIA_ROOT


def test_token_cards_hold_their_players_and_usage_stays_on_one_line(page, live_server, own_media):
    fake_token_gallery()
    page.set_viewport_size({"width": 1280, "height": 800})
    page.goto(f"{live_server.url}/demo/tokens/")
    cards = page.locator(".token")
    expect(cards).to_have_count(12)
    page.wait_for_function(READY, arg=12, timeout=60_000)
    boxes = cards.evaluate_all("""cards => cards.map(card => {
        const c = card.getBoundingClientRect(), p = card.querySelector('.motion-player').getBoundingClientRect();
        const share = card.querySelector('.token-share');
        return {card: [c.left, c.right], player: [p.left, p.right],
                shareLines: share ? share.getClientRects().length : 0, text: card.querySelector('figcaption').textContent};
    })""")
    for b in boxes:
        assert b["card"][0] <= b["player"][0] and b["player"][1] <= b["card"][1], b  # the player inside its card
        assert b["player"][1] - b["player"][0] >= 160, b
        assert b["shareLines"] == 1, b  # "(8.06 %)" never breaks before the "%"
    assert "(8.06\u00a0%)" in boxes[0]["text"]
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280


def fake_generate_result(live_server):
    motion = {"uid": "00000000-0000-0000-0000-00000000000a", "text": "", "n_frames": 40, "fps": 20, "duration_s": 2.0,
              "skeleton": "humanml3d",
              "player": {"data-clip-url": "/clips/00000000-0000-0000-0000-00000000000a.mclip",
                         "data-skeleton": "humanml3d", "data-fps": "20", "data-preview": "none"},
              "downloads": {k: "/demo/none" for k in ("npy", "features", "bvh", "mp4", "gif")},
              "previews": {"status": "/demo/none", "render": "/demo/none", "mp4": False, "gif": False},
              "describe": "/demo/api/describe"}
    return {"uid": "00000000-0000-0000-0000-0000000000aa", "kind": "generate", "status": "done", "params": {},
            "notices": [], "error": "", "url": "/demo/r/00000000-0000-0000-0000-0000000000aa/", "poll": "/demo/none",
            "queue_position": 0, "progress": {}, "waiting_message": "",
            "texts": [{"text": "a person waves", "motions": [motion, dict(motion, uid=motion["uid"][:-1] + "b")]}]}


def test_a_new_result_is_brought_into_view_and_an_over_long_prompt_is_flagged(page, live_server, own_media):
    page.set_viewport_size({"width": 1280, "height": 800})
    page.route("**/demo/api/health", lambda route: route.fulfill(json={"workers_up": True, "checkpoints": {}}))
    page.route("**/demo/api/generate", lambda route: route.fulfill(json=fake_generate_result(live_server)))
    page.goto(f"{live_server.url}/demo/")
    results = page.locator("#t2m-results")
    assert results.bounding_box()["y"] > 600  # the result lands low on the page, below the form

    # The counter warns, visibly and for screen readers, when the prompt is longer than the demo takes.
    page.fill("#prompt", "x" * 2000)
    counter = page.locator(".demo-count")
    expect(counter).to_have_text("2000 / 300 characters: 1700 over the limit")
    assert counter.evaluate("el => getComputedStyle(el).color") == "rgb(179, 38, 30)"
    expect(page.locator("#prompt")).to_have_attribute("aria-invalid", "true")
    assert "prompt-count" in page.get_attribute("#prompt", "aria-describedby")
    expect(page.locator(".demo-count-live")).to_contain_text("1700 characters over the 300-character limit")
    page.fill("#prompt", "a person waves")
    expect(counter).to_have_text("14 / 300 characters")
    expect(page.locator("#prompt")).not_to_have_attribute("aria-invalid", "true")

    expect(page.get_by_text("Ctrl+Enter in the text box also generates.")).to_be_visible()  # a keyboard
    page.get_by_role("button", name="Generate").click()
    expect(results.locator(".demo-card")).to_have_count(2)
    expect(results.locator(".demo-prompt")).to_be_in_viewport()
    expect(results.locator(".demo-card").first).to_be_in_viewport(ratio=1)
    assert page.evaluate("window.scrollY") > 0


def test_on_a_phone_the_demo_hides_the_keyboard_shortcut(browser, browser_context_args, live_server, own_media):
    context = browser.new_context(**{**browser_context_args, **PHONE})
    try:
        page = context.new_page()
        page.route("**/demo/api/health", lambda route: route.fulfill(json={"workers_up": True, "checkpoints": {}}))
        page.goto(f"{live_server.url}/demo/")
        expect(page.get_by_role("button", name="Generate")).to_be_visible()
        expect(page.get_by_text("Ctrl+Enter in the text box also generates.")).to_be_hidden()
    finally:
        context.close()
