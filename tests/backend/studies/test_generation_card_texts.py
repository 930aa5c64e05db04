"""The study page's "Generate candidates" card says what is true and what to do (issue 18, point 6)."""
import pytest
from django.urls import reverse

from backend.studies.models import Candidate, Item, Study, System

from .helpers import clip_record

pytestmark = [pytest.mark.django_db]


@pytest.fixture
def builtin(db):
    return System.objects.create(name="TM2T beam 2", kind="builtin", generator="motion2text", checkpoint="tm2t_demo",
                                 decoding={"beam": 2})


def card(rc, slug) -> str:
    html = rc.get(reverse("studies:detail", args=[slug])).content.decode()
    start = html.index('id="generation"')
    return html[start:html.index("</section>", start)]


def test_a_study_without_items_says_so_instead_of_every_item_has_its_candidate(rc, make_study, builtin):
    make_study(slug="empty")
    text = card(rc, "empty")
    assert "every item has its candidate" not in text
    assert 'id="generation-no-items"' in text and "The study has no items yet" in text
    assert 'href="/studies/empty/import/"' in text and "no items to fill yet" in text


def test_filled_items_say_no_item_lacks_it(rc, make_study, builtin):
    study = make_study(slug="full", candidates_per_item=2)
    item = Item.objects.create(study=study, external_id="i0", motion=clip_record())
    Candidate.objects.create(item=item, system=builtin, text="a person walks")
    text = card(rc, "full")
    assert "generation-no-items" not in text
    assert "no item lacks it: every item with a motion has its candidate or is being generated" in text


def test_generating_reads_as_for_now_and_live_says_why(rc, make_study, builtin):
    study = make_study(slug="gen", status=Study.Status.GENERATING)
    text = card(rc, "gen")
    assert "can no longer be generated" not in text
    assert "Candidates are being generated now" in text and "draft or ready again" in text
    study.status = Study.Status.LIVE
    study.save()
    text = card(rc, "gen")
    assert "The study is live: what its items show is fixed once it is published" in text
