"""A rater in Debian's Chromium: consent → qualification → three tasks → completion code.

The first task is submitted at once and rejected by the 20-second rule; the next ones are submitted
after the server clock was moved on (backend.raters.clock; the live server runs in this process), so
nothing here sleeps.
"""
import os
import re
import shutil
from pathlib import Path

import pytest
from playwright.sync_api import expect

from backend.raters import clock
from backend.raters.models import Assignment, Qualification, Task
from tests.backend.raters.helpers import gt_first
from tests.fixtures.studies import live_study

ROOT = Path(__file__).resolve().parents[2]
DOCS_IMG = ROOT / "docs" / "img"
BUNDLE = ROOT / "backend" / "static" / "frontend" / "rater.js"
UPDATE_DOCS = os.environ.get("MOTIONEVAL_UPDATE_DOCS_IMG") == "1"  # refreshes docs/img/rater_task.png
PLAYERS_SETTLED = ("window.motionEvalHooks?.players && window.motionEvalHooks?.players.length >= 1 && "
                   "window.motionEvalHooks?.players.every(p => p.state.ready || p.state.error || p.state.fallback)")


@pytest.fixture
def study(transactional_db, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    clock.reset()
    yield live_study(n_items=4, gold=1, requires_qualification=True, quiz_size=1, items_per_assignment=3,
                     ratings_per_item=1, invite_token="e2e-invite", completion_code="E2E-DONE-7",
                     title="Which description fits the motion?",
                     instructions="Watch each animation, then rank the six descriptions by how well they describe it.")
    clock.reset()


def current_task(page) -> Task:
    m = re.search(r"/task/(\d+)/$", page.url)
    assert m, page.url
    return Task.objects.select_related("item").get(pk=int(m.group(1)))


def settle_players(page):
    """Wait until the three.js player has loaded its clip (or said why it could not); without the built
    bundle (scripts/setup.sh builds it) the plain form is what a rater gets, and that is tested too."""
    if BUNDLE.exists():
        page.wait_for_function(PLAYERS_SETTLED, timeout=20_000)


def submit(page, ranking: str):
    page.fill("input[name=ranking]", ranking)
    page.get_by_role("button", name="Submit").click()


def test_consent_qualification_three_tasks_and_completion(page, live_server, study, screenshot):
    page.goto(f"{live_server.url}/r/{study.slug}/?invite=e2e-invite")
    # The rules come before the consent buttons.
    expect(page.get_by_text("At least 20 seconds per task")).to_be_visible()
    expect(page.get_by_text("Reloading the page does not restart the timer", exact=False)).to_be_visible()
    screenshot("rater_consent", full_page=True)
    page.get_by_role("button", name="I agree, start").click()

    # Qualification: one gold item, the reference must be ranked first.
    expect(page.get_by_text("Qualification question 1 of 1")).to_be_visible()
    quiz = current_task(page)
    assert quiz.purpose == Task.Purpose.QUIZ
    settle_players(page)
    screenshot("rater_quiz")
    submit(page, gt_first(quiz))

    # Task 1, answered at once: rejected by the 20-second rule, and the rater is told why.
    expect(page.get_by_text("Task 1 of 3")).to_be_visible()
    assert Qualification.objects.get().passed
    first = current_task(page)
    clock.advance(5)
    submit(page, "2,1,3,4,5,0")
    # The message says how long the rater took and what the rule is.
    expect(page.get_by_text("after the task was first shown, sooner than the 20 seconds this study requires",
                            exact=False)).to_be_visible()
    expect(page.get_by_text("Task 2 of 3")).to_be_visible()
    screenshot("rater_too_fast")
    first.refresh_from_db()
    assert first.status == Task.Status.REJECTED_TOO_FAST

    # Task 2 after 25 s on the server clock: accepted. A malformed answer first is refused with a message.
    second = current_task(page)
    assert second.item_id != first.item_id
    settle_players(page)
    page.fill("input[name=ranking]", "2,1,3,4,5,0")
    task_png = screenshot("rater_task", full_page=True)
    submit(page, "2,1,3,3,4,0")
    expect(page.get_by_text("3 is listed twice", exact=False).first).to_be_visible()
    expect(page.get_by_text("5 is missing", exact=False).first).to_be_visible()
    clock.advance(25)
    submit(page, gt_first(current_task(page)))
    expect(page.get_by_text("Task 3 of 3")).to_be_visible()
    second.refresh_from_db()
    assert second.status == Task.Status.ACCEPTED and second.seconds_taken >= 25

    # Task 3, accepted, and the completion code.
    third = current_task(page)
    clock.advance(21)
    submit(page, "0,1,2,3,4,5")
    expect(page.get_by_text("Your completion code")).to_be_visible()
    expect(page.locator(".completion-code")).to_have_text("E2E-DONE-7")
    expect(page.get_by_text("1 answer came sooner than 20 seconds", exact=False)).to_be_visible()
    screenshot("rater_done")
    third.refresh_from_db()
    assert third.status == Task.Status.ACCEPTED
    a = Assignment.objects.get()
    assert a.status == Assignment.Status.COMPLETED and a.completion_code == "E2E-DONE-7"
    assert [t.status for t in a.tasks.exclude(purpose=Task.Purpose.QUIZ)] == [
        Task.Status.REJECTED_TOO_FAST, Task.Status.ACCEPTED, Task.Status.ACCEPTED]
    if UPDATE_DOCS:
        DOCS_IMG.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(task_png, DOCS_IMG / "rater_task.png")

