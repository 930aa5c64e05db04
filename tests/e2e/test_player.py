"""The player, the synchronised grid and the ranking widget in Debian's Chromium (WebGL on SwiftShader).

Pages are served by a Playwright route from the built bundle (backend/static/frontend/) with clips
made by the Python encoder from a synthetic walking figure; the last tests go through Django itself.

Longer than ~400 lines on purpose: every player behaviour here shares the served bundle, the clip fixtures
and the page helpers of this file; split, each part would repeat them.
"""
import io
import json
import subprocess
import time
from pathlib import Path
from urllib.parse import parse_qs

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import expect

from backend.studies.playback_rules import check_full_playback
from tests.clipdata import patched_header
from worker.motion import clip_format
from worker.render.synthetic import walking_figure

ROOT = Path(__file__).resolve().parents[2]
BUILD = ROOT / "backend" / "static" / "frontend"
SCREENSHOTS = ROOT / "artifacts" / "screenshots"  # as tests/e2e/conftest.py's screenshot fixture
ORIGIN = "http://motioneval.test"
READY = ("window.motionEvalHooks?.players && window.motionEvalHooks?.players.length >= {n} && "
         "window.motionEvalHooks?.players.every(p => p.state.ready || p.state.error || p.state.fallback)")


@pytest.fixture(scope="session", autouse=True)
def frontend_build():
    """Build the bundle when it is missing or older than its sources (scripts/setup.sh normally has)."""
    sources = [p for p in (ROOT / "frontend" / "src").rglob("*") if p.is_file()]
    bundle = BUILD / "rater.js"
    if not bundle.exists() or bundle.stat().st_mtime < max(p.stat().st_mtime for p in sources):
        if not (ROOT / "frontend" / "node_modules").exists():
            subprocess.run(["npm", "ci", "--no-audit", "--no-fund"], cwd=ROOT / "frontend", check=True)
        subprocess.run(["npm", "run", "build"], cwd=ROOT / "frontend", check=True, capture_output=True)
    return bundle


class Site:
    """A fake origin served by Playwright: pages, clips and videos registered by the test."""

    def __init__(self, page):
        self.page = page
        self.files = {}
        self.posts = []
        page.route(f"{ORIGIN}/**", self._handle)

    def _handle(self, route):
        path = route.request.url[len(ORIGIN):].split("?")[0]
        if route.request.method == "POST":
            self.posts.append(parse_qs(route.request.post_data or ""))
            return route.fulfill(status=200, body="<p id=thanks>thanks</p>", content_type="text/html")
        if path.startswith("/static/frontend/") and (BUILD / path.rsplit("/", 1)[1]).exists():
            return route.fulfill(path=str(BUILD / path.rsplit("/", 1)[1]), content_type="text/javascript")
        if path in self.files:
            status, body, ctype = self.files[path]
            return route.fulfill(status=status, body=body, content_type=ctype)
        return route.fulfill(status=404, body="not found", content_type="text/plain")

    def clip(self, name, joints, skeleton="humanml3d", fps=20.0):
        self.files[f"/clips/{name}.mclip"] = (200, clip_format.encode(joints, skeleton, fps), clip_format.MEDIA_TYPE)
        return f"/clips/{name}.mclip"

    def raw(self, path, body, status=200, ctype="application/octet-stream"):
        self.files[path] = (status, body, ctype)
        return path

    def open(self, body, n=1, timeout=20000):
        html = (f'<!doctype html><html><head><meta charset="utf-8"><title>player test</title></head>'
                f'<body style="margin:16px;font-family:sans-serif">{body}'
                f'<script type="module" src="/static/frontend/rater.js"></script></body></html>')
        self.files["/page"] = (200, html, "text/html")
        self.page.goto(f"{ORIGIN}/page")
        self.page.wait_for_function(READY.format(n=n), timeout=timeout)
        return self.page


def player(url, label=None, video=None, skeleton="humanml3d", fps=20):
    attrs = f'data-clip-url="{url}" data-skeleton="{skeleton}" data-fps="{fps}"'
    if label is not None:
        attrs += f' data-label="{label}"'
    if video:
        attrs += f' data-fallback-video="{video}"'
    return f'<div class="motion-player" {attrs}></div>'


def states(page):
    return page.evaluate("window.motionEvalHooks?.players.map(p => p.state)")


def canvas_image(page, index=0) -> np.ndarray:
    png = page.locator(".mp-view").nth(index).screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


@pytest.fixture
def site(page):
    page.set_viewport_size({"width": 960, "height": 720})
    return Site(page)


WALK = walking_figure("humanml3d", 196, speed=0.6)


def test_canvas_draws_the_skeleton_and_moves_at_the_clip_rate(site, screenshot):
    page = site.open(player(site.clip("walk", WALK)))
    first = canvas_image(page)
    colours = {tuple(c) for c in first.reshape(-1, 3)[::7]}
    assert len(colours) > 50, "the canvas is blank"
    r, g, b = first.reshape(-1, 3).T
    assert ((b > r + 60) & (b > g + 20)).sum() > 30, "no left-side (blue) pixels"
    assert ((r > b + 60) & (r > g + 20)).sum() > 30, "no right-side (red-orange) pixels"
    clock = "[performance.now(), motionEvalHooks.players[0].controller.clock.position(performance.now()), motionEvalHooks.players[0].frame]"
    t0, p0, f0 = page.evaluate(clock)
    page.wait_for_timeout(2000)
    t1, p1, f1 = page.evaluate(clock)
    assert not np.array_equal(first, canvas_image(page)), "the canvas did not change between frames"
    assert f1 != f0
    assert abs((p1 - p0) / ((t1 - t0) / 1000) - 20) < 0.2, (p0, p1)  # clock-driven 20 fps
    screenshot("player")


def test_kit_clip_plays_at_12_5_fps_with_its_own_skeleton(site):
    kit = walking_figure("kit", 100, speed=0.5)
    page = site.open(player(site.clip("kit", kit, skeleton="kit", fps=12.5), skeleton="kit", fps=12.5))
    state = states(page)[0]
    assert (state["nFrames"], state["fps"]) == (100, 12.5)
    t0, p0 = page.evaluate("[performance.now(), motionEvalHooks.players[0].controller.clock.position(performance.now())]")
    page.wait_for_timeout(1500)
    t1, p1 = page.evaluate("[performance.now(), motionEvalHooks.players[0].controller.clock.position(performance.now())]")
    assert abs((p1 - p0) / ((t1 - t0) / 1000) - 12.5) < 0.2
    assert page.evaluate("motionEvalHooks.players[0].controller.slots[0].view.bones.length") == 20
    page.locator(".mp-play").click()
    page.locator(".mp-scrub").fill("40")
    page.wait_for_function("motionEvalHooks.players[0].frame === 40")
    shown = np.array(page.evaluate("motionEvalHooks.players[0].displayedJoint(15)"))  # right toe
    assert np.abs(shown - kit[40, 15]).max() < 0.0011
    assert page.locator(".mp-time").inner_text() == "frame 41 / 100 · 3.20 s"


def test_scrub_to_frame_k_shows_the_pose_of_frame_k(site):
    page = site.open(player(site.clip("walk", WALK)))
    page.locator(".mp-play").click()  # pause
    for k in (0, 57, 150, 195):
        page.locator(".mp-scrub").fill(str(k))
        page.wait_for_function(f"motionEvalHooks.players[0].frame === {k}")
        shown = np.array(page.evaluate("motionEvalHooks.players[0].displayedJoint(0)"))
        assert np.abs(shown - WALK[k, 0]).max() < 0.0011, (k, shown, WALK[k, 0])
        assert page.locator(".mp-time").inner_text() == f"frame {k + 1} / 196 · {k / 20:.2f} s"
    # the pixel under the left wrist (joint 20) of frame 195 is drawn in the left side's blue
    page.wait_for_timeout(200)
    spot = page.evaluate("motionEvalHooks.players[0].jointOnPage(20)")
    box = page.locator(".mp-view").bounding_box()
    img = canvas_image(page)
    x, y = round(spot["x"] - box["x"]), round(spot["y"] - box["y"])
    patch = img[max(0, y - 2):y + 3, max(0, x - 2):x + 3].reshape(-1, 3)
    assert any(b > r + 40 for r, _g, b in patch), patch
    assert states(page)[0]["playing"] is False


def test_keyboard_shortcuts(site):
    page = site.open(player(site.clip("walk", WALK)))
    page.locator(".motion-player").focus()
    page.keyboard.press(" ")
    assert states(page)[0]["playing"] is False
    frame = page.evaluate("motionEvalHooks.players[0].controller.clock.frame(performance.now())")  # where it paused
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowRight")
    page.wait_for_function(f"motionEvalHooks.players[0].frame === {(frame + 2) % 196}")
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(f"motionEvalHooks.players[0].frame === {(frame + 1) % 196}")
    page.keyboard.press("3")
    assert states(page)[0]["speed"] == 2
    page.keyboard.press("1")
    assert states(page)[0]["speed"] == 0.5
    page.keyboard.press("2")
    assert states(page)[0]["speed"] == 1
    page.keyboard.press("l")
    assert states(page)[0]["loop"] is False
    expect(page.locator(".mp-loop")).to_have_attribute("aria-pressed", "false")
    page.keyboard.press(" ")
    assert states(page)[0]["playing"] is True
    # the view: drag to orbit, R to reset
    before = canvas_image(page)
    page.locator(".mp-play").click()
    box = page.locator(".mp-view").bounding_box()
    page.mouse.move(box["x"] + 200, box["y"] + 200)
    page.mouse.down()
    page.mouse.move(box["x"] + 400, box["y"] + 260, steps=5)
    page.mouse.up()
    page.wait_for_timeout(300)
    orbited = canvas_image(page)
    assert np.abs(orbited - before).sum() > 0
    page.locator(".motion-player").focus()
    page.keyboard.press("r")
    page.wait_for_timeout(300)
    assert page.evaluate("motionEvalHooks.players[0].controller.viewState.zoom") == 1


def test_six_synchronised_players_stay_within_one_frame(site, screenshot):
    n = 400  # 20 s: no wrap-around during the 10 s measured
    body = '<div class="motion-grid" data-sync>' + "".join(
        player(site.clip(f"m{k}", walking_figure("humanml3d", n, speed=0.1 + 0.05 * k, turn=0.04 * k)), label=k)
        for k in range(6)) + "</div>"
    page = site.open(body, n=6)
    assert page.locator(".mp-scrub").count() == 1 and page.locator(".mp-view").count() == 6
    assert page.locator("canvas").count() == 1, "a grid draws every view with one WebGL context"
    # that canvas is opaque and covers the six stages, not the control bar under them (surface.js)
    box = page.locator(".mp-surface").bounding_box()
    stages = [page.locator(".mp-view").nth(k).bounding_box() for k in range(6)]
    assert abs(box["y"] - min(s["y"] for s in stages)) < 1
    assert abs(box["y"] + box["height"] - max(s["y"] + s["height"] for s in stages)) < 1
    assert box["y"] + box["height"] <= page.locator(".mp-controls").bounding_box()["y"] + 0.5
    assert page.evaluate("document.querySelector('.mp-surface').getContext('webgl2').getContextAttributes().alpha") is False
    assert page.locator(".mp-label").all_inner_texts() == [str(k) for k in range(6)]
    samples = []
    start = time.time()
    while time.time() - start < 10:
        samples.append(page.evaluate("motionEvalHooks.players.map(p => p.frame)"))
        page.wait_for_timeout(400)
    spreads = [max(s) - min(s) for s in samples]
    assert max(spreads) <= 1, spreads
    assert samples[-1][0] - samples[0][0] >= 150, "playback did not advance at ~20 fps"
    screenshot("player_grid")
    # one scrub bar moves all six
    page.locator(".mp-play").click()
    page.locator(".mp-scrub").fill("123")
    page.wait_for_function("motionEvalHooks.players.every(p => p.frame === 123)")
    # the root trace and follow-root toggles act on all six at once
    before = canvas_image(page, 4)
    page.locator(".mp-trace").click()
    expect(page.locator(".mp-trace")).to_have_attribute("aria-pressed", "true")
    page.wait_for_timeout(300)
    with_trace = canvas_image(page, 4)
    r, g, b = with_trace.reshape(-1, 3).T
    assert ((r > 200) & (g > 120) & (g < 190) & (b < 80)).sum() > 20, "no amber trace pixels"
    assert np.abs(with_trace - before).sum() > 0
    follow = page.locator(".mp-follow").get_attribute("aria-pressed")
    page.locator(".mp-follow").click()
    expect(page.locator(".mp-follow")).not_to_have_attribute("aria-pressed", follow)


RANKING = """
<form data-ranking-form data-n="6" method="post" action="/submit">
  <p>Rank the motions from best (first) to worst (last).</p>
  <ol>{items}</ol>
  <label>Ranking <input type="text" name="ranking" autocomplete="off"></label>
  <input type="hidden" name="events">
  <button type="submit">Submit</button>
</form>"""


def ranking_page(site, clip_frames=196):
    items = "".join(f'<li data-index="{k}">Caption number {k}</li>' for k in range(6))
    body = (f'<div style="width:420px">{player(site.clip("walk", WALK[:clip_frames]))}</div>'
            + RANKING.format(items=items))
    return site.open(body)


def order(page):
    return [int(x) for x in page.eval_on_selector_all("li[data-index]", "els => els.map(e => e.dataset.index)")]


def test_ranking_by_mouse(site, screenshot):
    page = ranking_page(site)
    field = page.locator('input[name="ranking"]')
    assert field.input_value() == ""
    page.locator("form").scroll_into_view_if_needed()
    src = page.locator('li[data-index="4"]').bounding_box()
    dst = page.locator('li[data-index="0"]').bounding_box()
    page.mouse.move(src["x"] + 30, src["y"] + src["height"] / 2)
    page.mouse.down()
    page.mouse.move(dst["x"] + 30, dst["y"] + 4, steps=8)
    page.mouse.up()
    assert order(page) == [4, 0, 1, 2, 3, 5]
    assert field.input_value() == "4,0,1,2,3,5"
    events = json.loads(page.locator('input[name="events"]').input_value())
    assert events["touched"] is True and events["input"] == "drag"
    assert events["log"][-1][1:] == ["rank", None, "4,0,1,2,3,5"]
    screenshot("player_ranking")


def test_ranking_by_keyboard(site):
    page = ranking_page(site)
    page.locator('li[data-index="3"]').focus()
    page.keyboard.press(" ")           # pick up
    page.keyboard.press("ArrowUp")
    page.keyboard.press("ArrowUp")
    page.keyboard.press("ArrowUp")
    page.keyboard.press(" ")           # drop
    page.keyboard.press("ArrowDown")   # focus moves, the order does not
    page.keyboard.press("Alt+ArrowDown")  # moves the focused item (0) one down
    assert order(page) == [3, 1, 0, 2, 4, 5]
    assert page.locator('input[name="ranking"]').input_value() == "3,1,0,2,4,5"
    # the shortcut keys of the player do nothing while the list has the focus
    assert states(page)[0]["playing"] is True
    assert json.loads(page.locator('input[name="events"]').input_value())["input"] == "keyboard"


def test_ranking_by_typing_and_submission_carries_the_events(site):
    page = ranking_page(site, clip_frames=30)  # 1.5 s: played through before we submit
    field = page.locator('input[name="ranking"]')
    field.fill("5, 4 3")
    assert "0, 1 and 2 are missing." in page.locator("#ranking-errors").inner_text()
    assert order(page) == [0, 1, 2, 3, 4, 5]
    field.fill("5,4,3,2,1,0")
    assert order(page) == [5, 4, 3, 2, 1, 0]
    assert page.locator("#ranking-errors").is_hidden()
    page.wait_for_function("motionEvalHooks.recorder.played().main.completed")
    page.get_by_role("button", name="Submit").click()
    page.wait_for_selector("#thanks")
    (posted,) = site.posts
    assert posted["ranking"] == ["5,4,3,2,1,0"]
    events = json.loads(posted["events"][0])
    assert events["touched"] is True and events["input"] == "typed"
    assert events["played"]["main"] == {"fraction": 1, "completed": True}
    assert [e[1] for e in events["log"]][:1] == ["play"]
    assert check_full_playback(events, ["main"]) == []  # the server's rule accepts what the browser sent


def test_hidden_page_pauses_so_unseen_frames_do_not_count(site):
    page = ranking_page(site)
    page.wait_for_timeout(500)
    hide = "v => { Object.defineProperty(document, 'hidden', {value: v, configurable: true}); document.dispatchEvent(new Event('visibilitychange')); }"
    page.evaluate(hide, True)
    assert states(page)[0]["playing"] is False
    position = "motionEvalHooks.players[0].controller.clock.position(performance.now())"
    paused_at = page.evaluate(position)
    page.wait_for_timeout(1500)
    assert page.evaluate(position) == paused_at
    page.evaluate(hide, False)
    assert states(page)[0]["playing"] is True
    log = json.loads(page.evaluate("JSON.stringify(motionEvalHooks.recorder)"))["log"]
    assert [e[1] for e in log[-2:]] == ["pause", "play"]


def test_unfinished_playback_is_refused_by_the_server_rule(site):
    page = ranking_page(site)
    page.wait_for_timeout(1000)
    page.locator(".mp-play").click()
    page.locator('input[name="ranking"]').fill("0,1,2,3,4,5")
    events = json.loads(page.locator('input[name="events"]').input_value())
    assert 0 < events["played"]["main"]["fraction"] < 0.5 and events["played"]["main"]["completed"] is False
    assert check_full_playback(events, ["main"])
    # scrubbing to the end does not count as watching it
    page.locator(".mp-scrub").fill("195")
    page.locator(".mp-play").click()
    page.wait_for_function("motionEvalHooks.recorder.played().main.completed")
    events = json.loads(page.evaluate("JSON.stringify(motionEvalHooks.recorder)"))
    assert check_full_playback(events, ["main"])


def test_bad_clips_show_a_clear_error_and_the_good_one_still_plays(site, screenshot):
    good = clip_format.encode(WALK[:40], "humanml3d", 20)
    corrupted = bytearray(good)
    corrupted[900] ^= 0x77
    nan = WALK[:40].copy()
    nan[7, 3] = np.nan
    cases = {
        "truncated": (site.raw("/clips/truncated.mclip", good[:2000]), "truncated: expected 5320 bytes, got 2000"),
        "corrupted": (site.raw("/clips/corrupted.mclip", bytes(corrupted)), "corrupted (checksum mismatch)"),
        "empty": (site.raw("/clips/empty.mclip", patched_header(good[:clip_format.HEADER_SIZE], t=0)), "no frames"),
        "nan": (site.raw("/clips/nan.mclip", clip_format.encode(nan, "humanml3d", 20, invalid="mark")),
                "missing (NaN) positions (first at frame 7)"),
        "refused": (site.raw("/clips/refused.mclip", "This clip cannot be played: the clip contains NaN.", 422,
                             "text/plain"), "the server answered 422: This clip cannot be played"),
        "missing": ("/clips/nosuch.mclip", "the server answered 404"),
    }
    body = "".join(player(url) for url, _ in cases.values()) + player(site.clip("good", WALK[:40]))
    page = site.open(body, n=7)
    errors = page.locator(".mp-error")
    assert errors.count() == 6
    for i, (_name, (_url, message)) in enumerate(cases.items()):
        text = errors.nth(i).inner_text()
        assert text.startswith("This motion cannot be played:") and message in text, text
        assert errors.nth(i).get_attribute("role") == "alert"
    good_state = states(page)[-1]
    assert good_state["ready"] and good_state["error"] is None
    screenshot("player_errors", full_page=True)


def test_reduced_motion_starts_paused_and_resizes_with_the_page(site):
    site.page.emulate_media(reduced_motion="reduce")
    page = site.open(player(site.clip("walk", WALK)))
    page.wait_for_timeout(500)
    assert states(page)[0]["playing"] is False and states(page)[0]["frame"] == 0
    width = page.locator(".mp-surface").evaluate("c => c.width")
    page.set_viewport_size({"width": 500, "height": 600})
    page.wait_for_function(f"document.querySelector('.mp-surface').width < {width}")
    page.locator(".mp-play").click()
    page.wait_for_function("motionEvalHooks.players[0].frame > 3")


@pytest.fixture(scope="module")
def preview_video(tmp_path_factory):
    from worker.render.preview import render_clip

    prefix = tmp_path_factory.mktemp("video") / "walk"
    (path,) = render_clip(WALK[:30], "humanml3d", prefix, formats=("mp4",), size=160)
    return Path(path).read_bytes()


def test_without_webgl_the_player_shows_the_video_and_says_so(browser_type, browser_type_launch_args,
                                                              preview_video):
    args = [*browser_type_launch_args["args"], "--disable-webgl", "--disable-3d-apis"]
    browser = browser_type.launch(**{**browser_type_launch_args, "args": args})
    try:
        page = browser.new_page(viewport={"width": 800, "height": 600})
        site = Site(page)
        video = site.raw("/clips/walk.mp4", preview_video, ctype="video/mp4")
        page = site.open(player(site.clip("walk", WALK[:30]), video=video) + player(site.clip("other", WALK[:30])), n=2)
        assert page.evaluate("!!document.createElement('canvas').getContext('webgl2')") is False
        notes = page.locator(".mp-note")
        assert "showing a pre-rendered video instead" in notes.nth(0).inner_text()
        assert "no pre-rendered video of this motion has been made yet" in notes.nth(1).inner_text()
        assert page.locator(".mp-view").count() == 0
        assert all(s["fallback"] for s in states(page))
        page.wait_for_function("document.querySelector('video.mp-video').currentTime > 0.3", timeout=15000)
        page.wait_for_function("motionEvalHooks.recorder.played().main?.completed", timeout=15000)
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "player_no_webgl.png"))
    finally:
        browser.close()


# --- through Django: the real clip URL, headers and page -----------------------------------------
@pytest.fixture
def django_clip(db, settings, tmp_path):
    from django.core.files.base import ContentFile

    from backend.studies.models import MotionClip

    settings.MEDIA_ROOT = tmp_path
    buf = io.BytesIO()
    np.save(buf, WALK)
    clip = MotionClip(skeleton="humanml3d", fps=20, n_frames=len(WALK), n_joints=22, sha256="1" * 64)
    clip.joints.save("walk.npy", ContentFile(buf.getvalue()), save=False)
    clip.save()
    return clip


@pytest.mark.django_db(transaction=True)
def test_django_clip_page_plays_the_served_clip(live_server, django_clip, page, screenshot):
    page.set_viewport_size({"width": 960, "height": 800})
    responses = []
    page.on("response", lambda r: responses.append(r) if r.url.endswith(".mclip") else None)
    page.goto(f"{live_server.url}/clips/{django_clip.uid}/view")
    page.wait_for_function(READY.format(n=1), timeout=20000)
    assert states(page)[0]["ready"] and states(page)[0]["nFrames"] == 196
    (resp,) = responses
    assert resp.headers["cache-control"] == "public, max-age=31536000, immutable" and resp.headers["etag"]
    assert resp.url == f"{live_server.url}/clips/{django_clip.uid}.mclip"
    page.locator(".mp-play").click()
    page.locator(".mp-scrub").fill("100")
    page.wait_for_function("motionEvalHooks.players[0].frame === 100")
    shown = np.array(page.evaluate("motionEvalHooks.players[0].displayedJoint(0)"))
    assert np.abs(shown - WALK[100, 0]).max() < 0.0011
    screenshot("player_django_page", full_page=True)
