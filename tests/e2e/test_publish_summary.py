"""A researcher in Chromium (issue 18, points 1, 5 and 6): the study page names the merged identical captions and
says what generation can do for a study without items; Publish refuses settings the items cannot meet, with the
reason, then asks for confirmation on a summary; a rater sees the merged caption once."""
import re

import pytest
from playwright.sync_api import expect

from backend.raters import clock
from backend.studies.duplicates import merge_duplicates
from backend.studies.models import Item, Study, System
from tests.e2e.a11y import axe_violations, vnu_errors
from tests.e2e.conftest import log_in
from tests.fixtures.studies import live_study, make_study

pytestmark = pytest.mark.django_db(transaction=True)


@pytest.fixture
def study(transactional_db, settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    clock.reset()
    # 3 items, 5 items per assignment: the introduction would promise 5 tasks and the pool has 3.
    study = live_study(n_items=3, n_candidates=4, status=Study.Status.DRAFT, items_per_assignment=5, ratings_per_item=2,
                       invite_token="e2e-dup", title="Identical captions")
    item = Item.objects.get(study=study, external_id="item0")
    cands = list(item.candidates.order_by("id"))
    cands[2].text = cands[1].text.capitalize() + "."  # "TM2T greedy" said what "TM2T beam" said
    cands[2].save()
    merge_duplicates(study.items.all())
    yield study
    clock.reset()


def served(page) -> str:
    return page.evaluate("fetch(location.href).then(r => r.text())")


def test_refusal_then_summary_then_live_and_the_rater_sees_the_caption_once(page, live_server, study, researcher,
                                                                           tmp_path):
    base = live_server.url
    item = Item.objects.get(study=study, external_id="item0")
    shown_text = item.candidates.order_by("id")[1].text
    log_in(page, base)
    html, violations = {}, []
    html["study_merged"] = page.goto(f"{base}/studies/{study.slug}/").text()
    violations += axe_violations(page, "study_merged")
    merged = page.locator("#merged")
    expect(merged).to_contain_text("item0")
    expect(merged).to_contain_text("TM2T-beam4-Zq, TM2T-topk3-Zq")

    page.locator("#publish").click()
    expect(page).to_have_url(f"{base}/studies/{study.slug}/publish/")
    expect(page.locator("#publish-refused")).to_contain_text(
        "each assignment is set to 5 items, but the study has only 3 item(s) to rate")
    expect(page.locator("#publish-refused")).to_contain_text("set “items per assignment” to at most 3")
    expect(page.locator("#publish-confirm")).to_have_count(0)
    expect(page.locator("#merged-list")).to_contain_text("item0")
    html["publish_refused"] = served(page)
    violations += axe_violations(page, "publish_refused")

    page.get_by_role("link", name="Edit settings").click()
    page.fill("#id_items_per_assignment", "3")
    page.get_by_role("button", name=re.compile("Save")).click()
    page.locator("#publish").click()
    summary = page.locator("#publish-summary")
    expect(summary.locator("[data-key=items]")).to_contain_text("3")
    expect(summary.locator("[data-key=shown]")).to_contain_text("3–4")
    expect(summary.locator("[data-key=ratings_per_item]")).to_contain_text("6 ratings in all")
    expect(summary.locator("[data-key=raters]")).to_contain_text("2")
    # 2 s clips: max(20 s minimum, 2 s + 5 s × 3 captions) for item0 and 2 s + 5 s × 4 = 22 s for the others;
    # 3 tasks of 21.3 s on average.
    expect(summary.locator("[data-key=minutes]")).to_contain_text("about 1.1 min")
    html["publish_summary"] = served(page)
    violations += axe_violations(page, "publish_summary")
    page.locator("#publish-confirm").click()
    expect(page.locator("#study-status")).to_have_text("Live")
    assert violations == [], "\n".join(violations)
    errors = vnu_errors(html, tmp_path)
    assert errors == [], "\n".join(errors)

    # A rater: the item with the merged caption shows it once, among three candidates.
    rater = page.context.browser.new_context()
    rp = rater.new_page()
    rp.goto(f"{base}/r/{study.slug}/?invite=e2e-dup")
    rp.get_by_role("button", name="I agree, start").click()
    for _ in range(3):
        expect(rp.locator("ol.candidates")).to_be_visible()
        texts = [t.strip() for t in rp.locator("ol.candidates li .text").all_inner_texts()]
        assert len({t.lower().rstrip(".") for t in texts}) == len(texts), texts
        if any(t == shown_text for t in texts):
            assert len(texts) == 3
            break
        clock.advance(25)
        before = rp.url
        rp.fill("input[name=ranking]", ",".join(str(k) for k in range(len(texts))))
        rp.get_by_role("button", name="Submit").click()
        rp.wait_for_url(lambda url, before=before: url != before and "/task/" in url)
    else:
        raise AssertionError("the merged item was never shown")
    rater.close()


def test_a_study_without_items_says_what_generation_can_do(page, live_server, researcher):
    System.objects.create(name="TM2T beam 2", kind="builtin", generator="motion2text", checkpoint="tm2t_demo",
                          decoding={"beam": 2})
    make_study(slug="empty", title="Empty")
    log_in(page, live_server.url)
    page.goto(f"{live_server.url}/studies/empty/")
    card = page.locator("#generation")
    expect(card.locator("#generation-no-items")).to_contain_text("The study has no items yet")
    expect(card).not_to_contain_text("every item has its candidate")
