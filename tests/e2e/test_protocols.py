"""The choice protocols end to end in Debian's Chromium (issue 19): a researcher creates a pairwise caption study
and a per-criterion best-of-3 motion study with the form, imports candidates, publishes; raters answer on a
desktop (keyboard) and on a 390×844 touch phone (taps; a swipe over a choice scrolls and chooses nothing); the
answers are stored and the results page loads.

The server clock (backend.raters.clock) is moved on instead of sleeping through the minimum time.
"""
import csv
import io
import json
import re

import pytest
from playwright.sync_api import expect

from backend.raters import clock
from backend.raters.models import Task
from backend.studies.models import Study
from tests.backend.studies.motion_files import fk_joints, npy_bytes, zip_bytes
from tests.e2e.a11y import axe_violations, vnu_errors
from tests.e2e.conftest import SCREENSHOTS, log_in

pytestmark = pytest.mark.django_db(transaction=True)

PHONE = {"viewport": {"width": 390, "height": 844}, "has_touch": True, "is_mobile": True, "device_scale_factor": 2}


@pytest.fixture
def media(transactional_db, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    settings.IMPORT_STAGING_DIR = tmp_path / "staging"
    clock.reset()
    yield tmp_path
    clock.reset()


@pytest.fixture
def phone(browser, browser_context_args):
    context = browser.new_context(**{**browser_context_args, **PHONE})
    yield context.new_page()
    context.close()


def create(page, base, title, kind, protocol, *, shown="", criteria="", candidates=3):
    page.goto(f"{base}/studies/new/")
    page.get_by_label(kind).check()
    page.fill("#id_title", title)
    page.get_by_label(protocol).check()
    page.fill("#id_shown_per_task", shown)
    page.fill("#id_criteria", criteria)
    page.fill("#id_candidates_per_item", str(candidates))
    page.fill("#id_ratings_per_item", "2")
    page.fill("#id_items_per_assignment", "2")
    page.fill("#id_attention_check_rate", "0")
    page.get_by_role("button", name="Create study").click()
    expect(page.get_by_role("heading", name=re.compile(re.escape(title)))).to_be_visible()
    return Study.objects.get(title=title)


def import_zip(page, base, study, tmp_path, files):
    path = tmp_path / f"{study.slug}.zip"
    path.write_bytes(zip_bytes(files))
    page.goto(f"{base}/studies/{study.slug}/import/")
    page.set_input_files("#id_file", str(path))
    page.get_by_role("button", name="Preview").click()
    page.get_by_role("button", name="Confirm import").click()
    expect(page.locator(".msg-success")).to_contain_text("Imported")


def publish(page, base, study, protocol_words):
    page.goto(f"{base}/studies/{study.slug}/")
    page.locator("#publish").click()
    expect(page.locator("#publish-summary [data-key=protocol]")).to_contain_text(protocol_words)
    page.locator("#publish-confirm").click()
    expect(page.locator("#study-status")).to_have_text("Live")


def start(page, base, study):
    study.refresh_from_db()
    page.goto(f"{base}/r/{study.slug}/?invite={study.invite_token}")
    page.get_by_role("button", name="I agree, start").click()
    expect(page.locator("form[data-choice-form]")).to_be_visible()
    # The widget is mounted (the bundle is built): its keys and checks are what is tested.
    page.wait_for_function("document.querySelector('form[data-choice-form]').dataset.choiceReady !== undefined")


def shot(page, name):
    """artifacts/screenshots/<name>.png, full page (kept by CI)."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / f"{name}.png"), full_page=True)


def current_task(page) -> Task:
    m = re.search(r"/task/(\d+)/$", page.url)
    assert m, page.url
    return Task.objects.get(pk=int(m.group(1)))


def exported_lines(page, base, study, name) -> list[dict]:
    """An export of the results page, fetched with the researcher's session, as JSON lines."""
    response = page.request.get(f"{base}/results/{study.slug}/export/{name}")
    assert response.status == 200, response.status
    return [json.loads(line) for line in response.text().splitlines() if line.strip()]


def submit(page):
    clock.advance(25)
    page.get_by_role("button", name="Submit").click()


CAPTIONS = (b"item_id,system,caption\n"
            b"c1,ground_truth,a person walks forward.\nc1,tm2t,someone walks.\nc1,t2m,a man waves.\n"
            b"c2,ground_truth,a person runs quickly.\nc2,tm2t,a man jogs ahead.\nc2,t2m,someone sits down.\n")


def test_pairwise_caption_study_on_desktop_and_phone(page, phone, live_server, media, researcher, browser_context_args):
    base = live_server.url
    log_in(page, base)
    study = create(page, base, "Pairs of captions", "Caption ranking (motion → text)",
                   "Pairwise (A or B, about the same, both bad)")
    import_zip(page, base, study, media, {"c1.npy": npy_bytes(fk_joints(40, seed=1)),
                                          "c2.npy": npy_bytes(fk_joints(50, seed=2)), "captions.csv": CAPTIONS})
    publish(page, base, study, "Pairwise")

    # Desktop, keyboard only: Tab into the question, B chooses the right-hand caption; Submit without an answer
    # first is stopped with the server's sentence.
    desk = page.context.browser.new_context(**browser_context_args)
    rater = desk.new_page()
    start(rater, base, study)
    expect(rater.locator(".choice-pick")).to_have_count(2)
    expect(rater.get_by_role("radio")).to_have_count(4)
    expect(rater.get_by_role("group", name="Which description matches the motion better?")).to_be_visible()
    rater.get_by_role("button", name="Submit").click()
    expect(rater.locator("#ranking-errors")).to_contain_text("Please choose A or B, “About the same” or “Both bad”.")
    assert current_task(rater).status == Task.Status.PENDING
    rater.get_by_role("radio").first.focus()
    rater.keyboard.press("b")
    expect(rater.get_by_role("radio").nth(1)).to_be_checked()
    shot(rater, "protocol_pairwise_desktop")
    # Accessible (axe) and valid HTML (vnu), as every rater page.
    violations = axe_violations(rater, "pairwise_task")
    served = {"pairwise_task": rater.evaluate("fetch(location.href).then(r => r.text())")}
    first = current_task(rater)
    submit(rater)
    expect(rater.get_by_text("Task 2 of 2")).to_be_visible()
    first.refresh_from_db()
    assert first.status == Task.Status.ACCEPTED and first.answer == {"overall": {"verdict": "pick", "pick": 1}}
    second = current_task(rater)
    rater.get_by_role("radio", name="Both bad").check()
    submit(rater)
    expect(rater.get_by_text("Your completion code", exact=False)).to_be_visible()
    second.refresh_from_db()
    assert second.answer == {"overall": {"verdict": "all_bad", "pick": None}}
    desk.close()
    assert violations == [] and vnu_errors(served, media) == []

    # A phone: nothing sideways, a swipe over a choice scrolls and chooses nothing, a tap chooses.
    start(phone, base, study)
    assert phone.evaluate("document.documentElement.scrollWidth") <= 390
    option = phone.locator(".choice-verdict").first
    option.scroll_into_view_if_needed()
    box = option.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    cdp = phone.context.new_cdp_session(phone)
    cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": x, "y": y}]})
    for i in range(1, 11):
        cdp.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [{"x": x, "y": y - 25 * i}]})
        phone.wait_for_timeout(15)
    cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
    cdp.detach()
    phone.wait_for_timeout(300)
    assert phone.locator("input[type=radio]:checked").count() == 0
    tall = [b["height"] for b in (o.bounding_box() for o in phone.locator(".choice-option").all())]
    assert min(tall) >= 44  # finger-sized
    phone.locator(".choice-verdict", has_text="About the same").tap()
    expect(phone.get_by_role("radio", name="About the same")).to_be_checked()
    shot(phone, "protocol_pairwise_phone")
    task = current_task(phone)
    submit(phone)
    expect(phone.get_by_text("Task 2 of 2")).to_be_visible()
    task.refresh_from_db()
    assert task.answer == {"overall": {"verdict": "same", "pick": None}}
    assert len(task.shown_order) == 2

    # Two raters per item, on the first two slots of the counterbalanced design: between them every one of the
    # item's three candidates is shown (backend/raters/pool.py, choice_window).
    for item in study.items.all():
        tasks = list(Task.objects.filter(item=item))
        assert sorted(t.shift for t in tasks) == [0, 1]
        assert {pk for t in tasks for pk in t.shown_order} == set(item.candidates.values_list("id", flat=True))

    # Results: the pairwise section (Davidson's worths, the answers counted), and the exports a trainer reads.
    assert page.goto(f"{base}/results/{study.slug}/").status == 200
    section = page.locator("#protocol[data-protocol=pairwise]")
    expect(section).to_contain_text("Bradley–Terry with ties (Davidson 1970)")
    expect(section.locator("caption").first).to_contain_text("3 answers")
    pairs = exported_lines(page, base, study, "preferences.jsonl")
    assert sorted(p["label"] for p in pairs) == ["both_bad", "preferred", "tie"]  # pick B, both bad, about the same
    assert all(p["derivation"] == "pairwise" and p["chosen"] and p["rejected"] and p["motion"] for p in pairs)
    assert len({p["rater"] for p in pairs}) == 2  # the desktop rater and the phone, hashed
    rows = list(csv.DictReader(io.StringIO(page.request.get(f"{base}/results/{study.slug}/export/answers.csv").text())))
    assert sorted(r["verdict"] for r in rows if r["status"] == "accepted") == ["all_bad", "pick", "same"]


MOTIONS = {"items.csv": b"item_id,text\nd1,a person walks forward\nd2,a person jumps twice\n",
           **{f"d{i}{suffix}.npy": npy_bytes(fk_joints(30 + k, seed=10 * i + k))
              for i in (1, 2) for k, suffix in enumerate(["", "__tm2t", "__t2m"])}}


def test_best_of_three_motion_study_with_two_questions(page, phone, live_server, media, researcher, browser_context_args):
    base = live_server.url
    log_in(page, base)
    study = create(page, base, "Best of three motions", "Motion ranking (text → motion)",
                   "Best of N (choose one of 2–4, all good, all bad)", shown="3",
                   criteria="matches: Which motion matches the description best?\nnatural: Which motion looks most natural?")
    import_zip(page, base, study, media, MOTIONS)
    publish(page, base, study, "2 questions per task")

    desk = page.context.browser.new_context(**browser_context_args)
    rater = desk.new_page()
    start(rater, base, study)
    # Three players side by side in one synchronised grid, and one question block per criterion.
    expect(rater.locator(".motion-grid[data-sync] .motion-player")).to_have_count(3)
    expect(rater.locator("fieldset[data-question]")).to_have_count(2)
    expect(rater.get_by_role("group", name=re.compile("Which motion looks most natural"))).to_be_visible()
    matches = rater.locator("fieldset[data-question=matches]")
    matches.get_by_role("radio").first.focus()
    rater.keyboard.press("3")
    expect(matches.get_by_role("radio").nth(2)).to_be_checked()
    rater.get_by_role("button", name="Submit").click()  # the second question is not answered yet
    expect(rater.locator("#ranking-errors")).to_contain_text("“Which motion looks most natural?”: Please choose A, B or C")
    expect(rater.locator("fieldset[data-question=natural] input").first).to_be_focused()
    rater.locator("fieldset[data-question=natural]").get_by_role("radio", name="All good").check()
    shot(rater, "protocol_best_of_3_desktop")
    assert axe_violations(rater, "best_of_3_task") == []
    assert vnu_errors({"best_of_3_task": rater.evaluate("fetch(location.href).then(r => r.text())")}, media) == []
    task = current_task(rater)
    submit(rater)
    expect(rater.get_by_text("Task 2 of 2")).to_be_visible()
    task.refresh_from_db()
    assert task.answer == {"matches": {"verdict": "pick", "pick": 2}, "natural": {"verdict": "all_good", "pick": None}}
    desk.close()

    start(phone, base, study)
    assert phone.evaluate("document.documentElement.scrollWidth") <= 390
    phone.locator("fieldset[data-question=matches] .choice-pick").first.tap()
    phone.locator("fieldset[data-question=natural] .choice-verdict", has_text="All bad").tap()
    shot(phone, "protocol_best_of_3_phone")
    task = current_task(phone)
    submit(phone)
    expect(phone.get_by_text("Task 2 of 2")).to_be_visible()
    task.refresh_from_db()
    assert task.answer == {"matches": {"verdict": "pick", "pick": 0}, "natural": {"verdict": "all_bad", "pick": None}}

    # The researcher reads the answers in words on the review page; the results page loads.
    page.goto(f"{base}/studies/{study.slug}/work/{task.assignment_id}/")
    expect(page.locator("td.answer").first).to_contain_text("Which motion looks most natural? all bad")
    assert page.goto(f"{base}/results/{study.slug}/").status == 200
    expect(page.locator("#protocol[data-protocol=best_of_n]")).to_contain_text("Plackett–Luce top-1")
    expect(page.locator("#protocol .protocol-criterion")).to_have_count(2)  # the two questions side by side
    pairs = exported_lines(page, base, study, "preferences.jsonl")
    # A pick of 3 shown gives 2 pairs; "all good" / "all bad" mark each of the 3 shown pairs.
    by = {(p["criterion"], p["label"]): 0 for p in pairs}
    for p in pairs:
        by[(p["criterion"], p["label"])] += 1
    assert by == {("matches", "preferred"): 4, ("natural", "all_good"): 3, ("natural", "all_bad"): 3}
    clip_url = re.compile(r"^/.*/[0-9a-f-]{36}\.mclip$")  # motions by their clip URL, the description as the prompt
    assert all(p["derivation"] == "best_of_n" and clip_url.match(p["chosen"]) and p["prompt"] for p in pairs)


def test_per_criterion_ranking_one_widget_per_question(page, live_server, media):
    from tests.fixtures.studies import live_study
    study = live_study(n_items=2, n_candidates=3, items_per_assignment=1, ratings_per_item=1, invite_token="pc",
                       criteria=[{"key": "matches", "question": "Which matches the motion?"},
                                 {"key": "fluent", "question": "Which reads most naturally?"}])
    page.goto(f"{live_server.url}/r/{study.slug}/?invite=pc")
    page.get_by_role("button", name="I agree, start").click()
    page.wait_for_function("document.querySelector('form[data-ranking-form]').dataset.rankingReady !== undefined")
    blocks = page.locator("[data-ranking-block]")
    expect(blocks).to_have_count(2)
    expect(page.get_by_role("group", name="1. Which matches the motion?")).to_be_visible()
    # The keyboard moves a caption in the first question's list only; its field follows.
    first = blocks.nth(0).locator("li[data-index]").first
    first.focus()
    page.keyboard.press("Space")
    page.keyboard.press("ArrowDown")
    page.keyboard.press("Space")
    expect(blocks.nth(0).locator("input[name=ranking-matches]")).to_have_value("1,0,2")
    expect(blocks.nth(1).locator("input[name=ranking-fluent]")).to_have_value("")
    blocks.nth(1).locator("input[name=ranking-fluent]").fill("2 1 0")
    expect(blocks.nth(1).locator("li[data-index]").first).to_have_attribute("data-index", "2")
    shot(page, "protocol_ranking_two_questions")
    task = current_task(page)
    submit(page)
    expect(page.get_by_text("Your completion code", exact=False)).to_be_visible()
    task.refresh_from_db()
    assert task.answer == {"matches": [1, 0, 2], "fluent": [2, 1, 0]} and task.ranking == [1, 0, 2]
