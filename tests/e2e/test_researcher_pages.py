"""A researcher in Chromium: log in, create a study with the keyboard, import a zip of motions and
captions through the preview, publish, and watch the progress page."""
import re

import pytest
from playwright.sync_api import expect

from tests.backend.studies.motion_files import fk_joints, npy_bytes, zip_bytes
from tests.fixtures import accounts

pytestmark = pytest.mark.django_db(transaction=True)


@pytest.fixture(autouse=True)
def _media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    settings.IMPORT_STAGING_DIR = tmp_path / "staging"


def test_researcher_creates_imports_and_publishes(page, live_server, researcher, tmp_path, screenshot):
    base = live_server.url
    page.goto(f"{base}/studies/")
    expect(page).to_have_url(re.compile(r"/accounts/login/\?next=/studies/"))
    page.fill("#id_username", accounts.RESEARCHER)
    page.fill("#id_password", accounts.RESEARCHER_PASSWORD)
    page.keyboard.press("Enter")
    expect(page.get_by_role("heading", name="No studies yet")).to_be_visible()
    screenshot("researcher-empty-list")

    page.get_by_role("link", name="Create your first study").click()
    expect(page.locator("#id_title")).to_be_focused()
    page.keyboard.type("Walking captions")
    page.fill("#id_candidates_per_item", "2")
    page.fill("#id_ratings_per_item", "1")
    page.fill("#id_items_per_assignment", "2")
    page.fill("#id_min_seconds", "-5")
    page.get_by_role("button", name="Create study").click()
    expect(page.locator("#error-summary")).to_be_focused()
    expect(page.locator("#error-summary")).to_contain_text("greater than or equal to 0")
    page.fill("#id_min_seconds", "20")
    page.get_by_role("button", name="Create study").click()
    expect(page.get_by_role("heading", name=re.compile("Walking captions"))).to_be_visible()
    expect(page.locator(".problems")).to_contain_text("the study has no items yet")

    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"item,system,caption\nx,y,z\n")
    page.get_by_role("link", name="Import items & candidates").click()
    page.set_input_files("#id_file", str(bad))
    page.get_by_role("button", name="Preview").click()
    expect(page.locator("#problems")).to_contain_text("missing column item_id; unknown column item")
    expect(page.get_by_role("button", name="Confirm import")).to_have_count(0)

    good = tmp_path / "walks.zip"
    good.write_bytes(zip_bytes({
        "000021.npy": npy_bytes(fk_joints(40, seed=1)),
        "000022.npy": npy_bytes(fk_joints(50, seed=2)),
        "captions.csv": b"item_id,system,caption\n000021,ground_truth,a person walks forward.\n"
                        b"000021,tm2t,someone walks.\n000022,ground_truth,a person walks quickly.\n"
                        b"000022,tm2t,a man strides ahead.\n",
    }))
    page.set_input_files("#id_file", str(good))
    page.get_by_role("button", name="Preview").click()
    expect(page.locator("#summary")).to_contain_text("2 items, 4 candidates, 2 motion clips and 2 new systems")
    expect(page.locator("#plan-candidates")).to_contain_text("a man strides ahead.")
    screenshot("researcher-import-preview")
    page.get_by_role("button", name="Confirm import").click()
    expect(page.locator(".msg-success")).to_contain_text("Imported walks.zip: 2 item(s), 4 candidate(s)")
    expect(page.locator(".ok")).to_contain_text("complete")
    expect(page.locator("#link-1")).to_have_value(re.compile(rf"{re.escape(base)}/r/walking-captions/\?invite=.+"))

    page.locator("#publish").click()
    # Publish asks for confirmation on a summary: 2 items × 1 rating, 2 items per rater: 1 rater.
    expect(page.locator("#publish-summary [data-key=raters]")).to_contain_text("1")
    expect(page.locator("#publish-duplicates")).to_contain_text("every item shows distinct candidates")
    page.locator("#publish-confirm").click()
    expect(page.locator("#study-status")).to_have_text("Live")
    screenshot("researcher-study-live")
    page.get_by_role("link", name="Progress").click()
    expect(page.locator("#ratings-wanted")).to_have_text("2")
    expect(page.locator("#coverage tr[data-item='000022']")).to_be_visible()
