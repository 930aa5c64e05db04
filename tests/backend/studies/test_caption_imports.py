"""Caption and description tables (CSV/JSON): preview, precise errors, nothing stored on error or preview."""
import json

import pytest

from backend.studies.models import Candidate, Item, System
from tests.fixtures import accounts

from .helpers import clip_record, confirm, problems, snapshot, upload

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

GOOD_CSV = (
    b"item_id,system,caption\n"
    b'000021,ground_truth,"a person walks forward, then turns left."\n'
    b"000021,tm2t_beam4,a person walks forward and turns.\n"
    b"000022,human,a person jumps twice.\n"
    b"000022,tm2t_beam4,someone jumps.\n"
)


@pytest.fixture
def cap(make_study):
    study = make_study(slug="cap", kind="caption_ranking", candidates_per_item=3)
    for ext in ("000021", "000022"):
        Item.objects.create(study=study, external_id=ext, motion=clip_record(f"{ext}.npy"))
    return study


def test_preview_stores_nothing_then_confirm_creates_exactly_the_preview(rc, cap):
    before = snapshot()
    r = upload(rc, "cap", "captions.csv", GOOD_CSV)
    assert r.status_code == 200, problems(r)
    plan = r.context["plan"]
    assert snapshot() == before
    preview = [(c.item_id, c.system, c.text) for c in plan.candidates]
    assert preview == [
        ("000021", "ground_truth", "a person walks forward, then turns left."),
        ("000021", "tm2t_beam4", "a person walks forward and turns."),
        ("000022", "human", "a person jumps twice."),
        ("000022", "tm2t_beam4", "someone jumps."),
    ]
    assert plan.new_systems == {"ground_truth": "ground_truth", "tm2t_beam4": "imported", "human": "ground_truth"}
    html = r.content.decode()
    assert "Confirm import" in html and "a person walks forward, then turns left." in html
    r2 = confirm(rc, "cap", r)
    assert r2.status_code == 302
    created = [(c.item.external_id, c.system.name, c.text) for c in Candidate.objects.order_by("id")]
    assert created == preview
    assert System.objects.get(name="human").kind == "ground_truth"
    assert System.objects.get(name="tm2t_beam4").kind == "imported"
    # The same file again: every row is now a duplicate of a stored candidate.
    r3 = upload(rc, "cap", "captions.csv", GOOD_CSV)
    assert r3.status_code == 400
    assert "captions.csv row 2: item “000021” already has a candidate from system “ground_truth”" in problems(r3)[0]


def test_confirm_twice_counts_once(rc, cap):
    r = upload(rc, "cap", "captions.csv", GOOD_CSV)
    confirm(rc, "cap", r)
    r2 = confirm(rc, "cap", r)
    assert r2.status_code == 302
    assert Candidate.objects.count() == 4


def test_systems_are_reused_by_name(rc, cap):
    System.objects.create(name="tm2t_beam4", kind="builtin")
    r = upload(rc, "cap", "captions.csv", GOOD_CSV)
    assert r.context["plan"].reused_systems == {"tm2t_beam4": "builtin"}
    confirm(rc, "cap", r)
    assert System.objects.filter(name="tm2t_beam4").count() == 1
    assert System.objects.get(name="tm2t_beam4").candidates.count() == 2


def test_json_captions(rc, cap):
    doc = [{"item_id": "000021", "system": "ground_truth", "caption": "walks"},
           {"item_id": 22, "system": "x", "caption": "jumps"}]
    r = upload(rc, "cap", "c.json", json.dumps(doc).encode())
    assert problems(r) == [("c.json entry 2: unknown item “22” (did you mean “000022”?): import its motion "
                           "(<item_id>.npy) first or put it in the same zip")]
    doc[1]["item_id"] = "000022"
    r = upload(rc, "cap", "c.json", json.dumps(doc).encode())
    assert r.status_code == 200
    confirm(rc, "cap", r)
    assert Candidate.objects.count() == 2


@pytest.mark.parametrize("data, expected", [
    (b"item,system,caption\n000021,a,b\n",
     "captions.csv row 1: missing column item_id; unknown column item. A caption table has the header: item_id,system,caption"),
    (b"item_id,caption\n000021,b\n", "captions.csv row 1: missing column system"),
    (b"item_id,system,caption,score\n000021,a,b,1\n", "captions.csv row 1: unknown column score"),
    (b"item_id,system,system,caption\n", "repeated column system"),
    (b"\n \n", "captions.csv: the file is empty"),
    (b"item_id,system,caption\n000021,a,\n", "captions.csv row 2: empty caption"),
    (b"item_id,system,caption\n000021,,text\n", "captions.csv row 2: system is empty"),
    (b"item_id,system,caption\n,a,text\n", "captions.csv row 2: item_id is empty"),
    (b"item_id,system,caption\nbad id!,a,text\n", "may only contain letters, digits"),
    (b"item_id,system,caption\n000099,a,text\n", "captions.csv row 2: unknown item “000099”"),
    (b"item_id,system,caption\n000021,a,x\n000021,a,y\n",
     "captions.csv row 3: duplicate of captions.csv row 2: item “000021”, system “a” appears twice"),
    (b"item_id,system,caption\n000021,a,walks, then runs\n",
     "captions.csv row 2: 4 fields, but the header has 3 (a caption that contains a comma must be in double quotes)"),
    (b"item_id,system,caption\n000021,a\n", "captions.csv row 2: 2 fields, but the header has 3"),
    ("item_id,system,caption\n000021,a,caf\xe9\n".encode("latin-1"),
     "captions.csv: not UTF-8 text: byte 0xe9 on line 2"),
    (b"item_id,system,caption\n000021,a,x\x00y\n", "NUL bytes"),
    (b'item_id,system,caption\n000021,a,"' + b"x" * 3000 + b'"\n', "caption is 3000 characters long; at most 2000"),
    (b"item_id,system,caption\n000021,a,1\n000021,b,2\n000021,c,3\n000021,d,4\n",
     "item “000021” would have 4 candidates, but the study shows 3 per item"),
    (b"item_id,system,caption\n000021,ground_truth,1\n000021,human,2\n",
     "item “000021” would have 2 ground-truth candidates (ground_truth, human); keep one"),
])
def test_csv_errors_store_nothing(rc, cap, data, expected):
    before = snapshot()
    r = upload(rc, "cap", "captions.csv", data)
    assert r.status_code == 400
    found = problems(r)
    assert any(expected in p for p in found), found
    assert r.context["token"] is None and "Confirm import" not in r.content.decode()
    assert 'id="problems"' in r.content.decode()
    assert snapshot() == before


def test_a_bad_row_blocks_the_good_ones(rc, cap):
    data = GOOD_CSV + b"000023,x,orphan\n"
    r = upload(rc, "cap", "captions.csv", data)
    assert problems(r) == [("captions.csv row 6: unknown item “000023” (did you mean “000022”?): import its motion "
                           "(<item_id>.npy) first or put it in the same zip")]
    assert Candidate.objects.count() == 0 and System.objects.count() == 0


@pytest.mark.parametrize("doc, expected", [
    (b"{not json", "c.json: not valid JSON: Expecting property name enclosed in double quotes at line 1, column 2"),
    (b'{"item_id": "a"}', "expected a JSON array of objects with keys item_id, system, caption; got a dict"),
    (b'["x"]', "c.json entry 1: expected an object"),
    (b'[{"item_id": "000021", "system": "a"}]', "c.json entry 1: missing key caption"),
    (b'[{"item_id": "000021", "system": "a", "caption": "b", "extra": 1}]', "unknown key extra"),
    (b'[{"item_id": "000021", "system": "a", "caption": 5}]', "c.json entry 1: caption must be a string; got 5"),
    (b'[{"item_id": "000021", "system": "a", "caption": "  "}]', "c.json entry 1: empty caption"),
    (b"[]", "c.json: nothing to import"),
])
def test_json_errors_store_nothing(rc, cap, doc, expected):
    before = snapshot()
    r = upload(rc, "cap", "c.json", doc)
    found = problems(r)
    assert any(expected in p for p in found), found
    assert snapshot() == before


def test_wrong_table_for_the_study_kind(rc, cap):
    r = upload(rc, "cap", "items.csv", b"item_id,text\n000021,a person walks\n")
    assert problems(r) == [("items.csv row 1: missing columns system, caption; unknown column text. "
                           "A caption table has the header: item_id,system,caption")]


def test_empty_upload_is_a_form_error(rc, cap):
    r = upload(rc, "cap", "captions.csv", b"")
    assert r.status_code == 400 and "The submitted file is empty." in r.context["form"].errors["file"]


def test_unsupported_file_type_and_oversized(rc, cap, settings):
    r = upload(rc, "cap", "notes.txt", b"hello")
    assert problems(r) == ["notes.txt: unsupported file type “.txt”: upload .csv, .json, .npy or .zip"]
    settings.MAX_UPLOAD_BYTES = 100
    r = upload(rc, "cap", "captions.csv", GOOD_CSV)
    assert r.status_code == 400
    assert "uploads are limited to 0.0 MiB (MAX_UPLOAD_BYTES)" in r.context["form"].errors["file"][0]
    assert snapshot()[1] == 0


def test_descriptions_for_motion_ranking(rc, make_study):
    make_study(slug="mot", kind="motion_ranking")
    data = b"item_id,text\nd1,a person waves with the left hand\nd2,a person sits down\n"
    r = upload(rc, "mot", "items.csv", data)
    assert r.status_code == 200
    assert [(i.external_id, i.text) for i in r.context["plan"].items.values()] == [
        ("d1", "a person waves with the left hand"), ("d2", "a person sits down")]
    assert Item.objects.count() == 0
    confirm(rc, "mot", r)
    assert list(Item.objects.order_by("id").values_list("external_id", "text")) == [
        ("d1", "a person waves with the left hand"), ("d2", "a person sits down")]
    # Same rows again: unchanged, nothing to do; a changed text is refused.
    r = upload(rc, "mot", "items.csv", data)
    assert "nothing to import" in problems(r)[0]
    r = upload(rc, "mot", "items.csv", b"item_id,text\nd1,another text\nd3,new one\nd3,twice\n")
    found = problems(r)
    assert "items.csv row 2: item “d1” exists already with a different description" in found[0]
    assert found[1] == "items.csv row 4: item “d3” is listed twice (first at items.csv row 3)"
    assert Item.objects.count() == 2


def test_imports_refused_once_live(rc, make_study):
    make_study(slug="live", status="live")
    r = rc.get("/studies/live/import/")
    assert r.status_code == 302
    r = upload(rc, "live", "captions.csv", GOOD_CSV)
    assert r.status_code == 302 and Candidate.objects.count() == 0


def test_changed_study_between_preview_and_confirm(rc, cap):
    r = upload(rc, "cap", "captions.csv", GOOD_CSV)
    sys_ = System.objects.create(name="tm2t_beam4")
    Candidate.objects.create(item=Item.objects.get(external_id="000022"), system=sys_, text="sneaky")
    r2 = confirm(rc, "cap", r)
    assert r2.status_code == 409
    assert Candidate.objects.count() == 1
    assert any("already has a candidate" in p for p in problems(r2))


def test_forged_or_foreign_token(rc, cap, make_study, client, django_user_model):
    r = rc.post("/studies/cap/import/confirm/", {"token": "../../etc/passwd", "digest": "x"})
    assert r.status_code == 302 and Candidate.objects.count() == 0
    r = upload(rc, "cap", "captions.csv", GOOD_CSV)
    token = r.context["token"]
    # Another study cannot use this preview, nor can another researcher's session.
    make_study(slug="other", kind="caption_ranking")
    rc.post("/studies/other/import/confirm/", {"token": token, "digest": r.context["digest"]})
    other = accounts.researcher("bob")
    from django.test import Client

    c2 = Client()
    c2.force_login(other)
    c2.post("/studies/cap/import/confirm/", {"token": token, "digest": r.context["digest"]})
    assert Candidate.objects.count() == 0


def test_cancel_discards_the_staged_upload(rc, cap, settings):
    r = upload(rc, "cap", "captions.csv", GOOD_CSV)
    assert len(list(settings.IMPORT_STAGING_DIR.glob("*.upload"))) == 1
    rc.post("/studies/cap/import/confirm/", {"token": r.context["token"], "cancel": "1"})
    assert list(settings.IMPORT_STAGING_DIR.glob("*.upload")) == []
    assert confirm(rc, "cap", r).status_code == 302 and Candidate.objects.count() == 0
