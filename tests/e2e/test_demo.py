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
READY = ("(n) => window.__motionPlayers && window.__motionPlayers.length >= n && "
         "window.__motionPlayers.every(p => p.state.ready || p.state.error || p.state.fallback)")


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
