"""Publishing and closing: precise refusals that change nothing, and the raters' launch checks."""
import pytest
from django.urls import reverse

from backend.raters import launch
from backend.studies import publishing, status
from backend.studies.models import Candidate, Item, System

from .helpers import clip_record

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


def fill(study, n_items=2, n_cands=None, gt=True):
    n_cands = study.candidates_per_item if n_cands is None else n_cands
    gt_sys, _ = System.objects.get_or_create(name="ground_truth", defaults={"kind": "ground_truth"})
    for i in range(n_items):
        kw = {"motion": clip_record(f"i{i}.npy")} if study.kind == "caption_ranking" else {"text": f"description {i}"}
        item = Item.objects.create(study=study, external_id=f"i{i}", **kw)
        for k in range(n_cands):
            system = gt_sys if (gt and k == 0) else System.objects.get_or_create(name=f"sys{k}")[0]
            ckw = {"text": f"caption {i}.{k} about walking"} if study.kind == "caption_ranking" else {"motion": clip_record()}
            Candidate.objects.create(item=item, system=system, **ckw)


@pytest.fixture
def make_study(make_study):
    """These studies are small: one item per assignment unless a test says otherwise."""
    def make(**fields):
        fields.setdefault("items_per_assignment", 1)
        return make_study(**fields)
    return make


def publish(rc, study):
    """Open Publish's summary, then confirm it, as the researcher does."""
    url = reverse("rating:publish", args=[study.slug])
    summary = rc.get(url).context["summary"]
    r = rc.post(url, {"confirm": "1", "summary": summary.fingerprint}, follow=True)
    study.refresh_from_db()
    return [str(m) for m in r.context["messages"]]


def test_publish_a_complete_study_then_close_it(rc, make_study):
    study = make_study(slug="ok", candidates_per_item=3)
    fill(study)
    assert publish(rc, study) == ["The study is live: raters can start now."]
    assert study.status == "live" and study.published_at is not None
    r = rc.get(reverse("studies:detail", args=["ok"]))
    assert b'id="close"' in r.content and b'id="publish"' not in r.content
    r = rc.post(reverse("studies:close", args=["ok"]), follow=True)
    study.refresh_from_db()
    assert study.status == "closed" and study.closed_at is not None
    assert "Closed" in next(str(m) for m in r.context["messages"])
    # Neither can happen twice.
    assert status.close(study) == ["only a live study can be closed; this one is closed"]
    assert launch.publish(study) == ["the study is closed; only draft or ready studies can be published"]


def test_no_items(rc, make_study):
    study = make_study(slug="empty")
    assert publish(rc, study) == ["Not published: the study has no items yet: import motions or descriptions first."]
    assert study.status == "draft" and study.published_at is None


def test_fewer_and_more_candidates(rc, make_study):
    study = make_study(slug="few", candidates_per_item=3)
    fill(study, n_items=2, n_cands=2)
    msgs = publish(rc, study)
    assert msgs == ["Not published: 2 item(s) have fewer than 3 candidates: i0 (2), i1 (2)."]
    study.candidates_per_item = 2
    study.save()
    extra = Item.objects.get(external_id="i0")
    Candidate.objects.create(item=extra, system=System.objects.create(name="late"), text="x")
    assert publish(rc, study) == ["Not published: 1 item(s) have more than the 2 candidates shown per item: i0 (3)."]
    assert study.status == "draft"


def test_caption_items_need_motion_and_text(rc, make_study):
    study = make_study(slug="cap", candidates_per_item=2)
    fill(study, n_items=1)
    item = Item.objects.create(study=study, external_id="nomotion")
    Candidate.objects.create(item=item, system=System.objects.get(name="ground_truth"), text="a")
    Candidate.objects.create(item=item, system=System.objects.get(name="sys1"), text="")
    problems = publishing.structure_problems(study)
    assert problems == ["1 item(s) have no motion to show: nomotion",
                        "1 item(s) have candidates without a caption: nomotion"]


def test_motion_items_need_text_and_motions(rc, make_study):
    study = make_study(slug="mot", kind="motion_ranking", candidates_per_item=2)
    fill(study, n_items=1)
    item = Item.objects.create(study=study, external_id="notext")
    Candidate.objects.create(item=item, system=System.objects.get(name="ground_truth"), motion=clip_record())
    Candidate.objects.create(item=item, system=System.objects.get(name="sys1"))
    assert publishing.structure_problems(study) == ["1 item(s) have no description: notext",
                                                    "1 item(s) have candidates without a motion: notext"]


def test_engine_problems_refuse_and_roll_back(rc, make_study):
    study = make_study(slug="quiz", candidates_per_item=2, requires_qualification=True, quiz_size=3)
    fill(study)
    msgs = publish(rc, study)
    assert len(msgs) == 1 and msgs[0].startswith("Not published: ") and "gold items" in msgs[0]
    assert study.status == "draft"


def test_prolific_codes_are_required(rc, make_study):
    study = make_study(slug="pro", candidates_per_item=2, provider="prolific", completion_code="C1")
    fill(study)
    assert publish(rc, study) == [("Not published: Prolific studies need a completion code per outcome; missing: "
                                  "failed attention check, no consent.")]


def test_detail_page_shows_links_problems_and_seams(rc, make_study):
    study = make_study(slug="show", title="Show me", invite_token="abc123", candidates_per_item=3)
    fill(study, n_items=1, n_cands=2)
    html = rc.get(reverse("studies:detail", args=["show"])).content.decode()
    assert "http://testserver/r/show/?invite=abc123" in html
    assert "1 item(s) have fewer than 3 candidates: i0 (2)" in html
    assert 'href="/r/show/?preview=1"' in html and 'href="/results/show/"' in html
    assert 'id="generation"' in html and "Generate candidates" in html  # no broker here: the card says why
    assert "caption 0.1 about walking" in html and "sys1" in html
    study.provider = "prolific"
    study.save()
    html = rc.get(reverse("studies:detail", args=["show"])).content.decode()
    assert ("http://testserver/r/show/?PROLIFIC_PID={{%PROLIFIC_PID%}}&amp;STUDY_ID={{%STUDY_ID%}}"
            "&amp;SESSION_ID={{%SESSION_ID%}}") in html
    study.provider = "mturk"
    study.save()
    html = rc.get(reverse("studies:detail", args=["show"])).content.decode()
    assert "http://testserver/r/show/?workerId=WORKER_ID&amp;assignmentId=ASSIGNMENT_ID&amp;hitId=HIT_ID" in html


def test_builtin_systems_are_listed(rc, make_study):
    make_study(slug="b")
    System.objects.create(name="TM2T beam 4", kind="builtin", generator="motion2text", checkpoint="tm2t_t2m",
                          decoding={"beam": 4})
    html = rc.get(reverse("studies:detail", args=["b"])).content.decode()
    assert "TM2T beam 4" in html and "tm2t_t2m" in html and "motion → text" in html


def test_gold_items_are_marked_on_the_study_page(rc, make_study):
    study = make_study(slug="gold", candidates_per_item=2)
    fill(study, n_items=3)
    i0, i1, i2 = Item.objects.order_by("id")
    i2.is_gold = True
    i2.save()
    r = rc.post(reverse("studies:gold", args=["gold"]),
                {"listed": [i0.pk, i1.pk, i2.pk], "gold": [i0.pk, i1.pk], "page": "1"}, follow=True)
    assert "Saved: 2 gold item(s)" in next(str(m) for m in r.context["messages"])
    assert set(Item.objects.filter(is_gold=True)) == {i0, i1}
    # Items of another study cannot be touched through this one.
    other = make_study(slug="other")
    foreign = Item.objects.create(study=other, external_id="f", text="x")
    rc.post(reverse("studies:gold", args=["gold"]), {"listed": [foreign.pk], "gold": [foreign.pk]})
    foreign.refresh_from_db()
    assert not foreign.is_gold
    r = rc.post(reverse("studies:gold", args=["gold"]), {"listed": ["x"]}, follow=True)
    assert any("not filled in by this page" in str(m) for m in r.context["messages"])
    study.status = "live"
    study.save()
    rc.post(reverse("studies:gold", args=["gold"]), {"listed": [i0.pk], "gold": []})
    i0.refresh_from_db()
    assert i0.is_gold


def test_publish_refuses_settings_the_items_cannot_meet_and_asks_to_confirm_a_summary(rc, make_study):
    """Issue 18, point 5: 3 items and 5 items per assignment promised raters 5 tasks and gave them 3."""
    study = make_study(slug="three", candidates_per_item=2, items_per_assignment=5, ratings_per_item=2)
    fill(study, n_items=3)
    url = reverse("rating:publish", args=["three"])
    # A POST that confirms nothing publishes nothing: it leads to the summary.
    r = rc.post(url)
    study.refresh_from_db()
    assert r.status_code == 302 and r["Location"] == url and study.status == "draft"
    html = rc.get(url).content.decode()
    reason = ("each assignment is set to 5 items, but the study has only 3 item(s) to rate, and a rater never rates "
              "an item twice: set “items per assignment” to at most 3 or import more items")
    assert reason in html and 'id="publish-refused"' in html and 'id="publish-confirm"' not in html
    assert publish(rc, study) == [f"Not published: {reason}."]
    assert study.status == "draft"
    # Gold items are quiz questions, not items to rate.
    Item.objects.filter(external_id="i2").update(is_gold=True)
    study.items_per_assignment = 3
    study.save()
    assert publishing.structure_problems(study) == [(
        "each assignment is set to 3 items, but the study has only 2 item(s) to rate (1 gold item(s) are quiz "
        "questions only), and a rater never rates an item twice: set “items per assignment” to at most 2 or import "
        "more items")]
    Item.objects.filter(external_id="i2").update(is_gold=False)

    page = rc.get(url)
    s = page.context["summary"]
    assert (s.items, s.gold, s.ratings_per_item, s.ratings_wanted, s.tasks_per_assignment, s.raters_needed) == \
        (3, 0, 2, 6, 3, 2)
    # 2 s clips and 2 captions: 2 + 2 × 5 = 12 s, so the 20 s minimum; 3 tasks = 1 minute.
    assert (s.seconds_per_task, s.minutes_per_rater) == (20.0, 1.0) and s.problems == []
    html = page.content.decode()
    assert 'id="publish-confirm"' in html and "about 1.0 min" in html and 'data-key="raters">2 ' in html
    # A confirmation of another summary (the study changed since) is refused.
    r = rc.post(url, {"confirm": "1", "summary": "0" * 32}, follow=True)
    study.refresh_from_db()
    assert study.status == "draft" and "changed since that summary" in str(next(iter(r.context["messages"])))
    assert publish(rc, study) == ["The study is live: raters can start now."]


def test_a_minimum_time_as_long_as_the_timeout_is_refused(rc, make_study):
    study = make_study(slug="slow", candidates_per_item=2, min_seconds=120, assignment_timeout_minutes=2)
    fill(study, n_items=1)
    assert publishing.structure_problems(study) == [(
        "the minimum of 120 s per task is not shorter than the assignment timeout (2 min), so no task could be "
        "submitted in time: lower the minimum or raise the timeout")]


def test_the_study_page_leads_to_the_summary(rc, make_study):
    study = make_study(slug="lead", candidates_per_item=2)
    fill(study, n_items=1)
    html = rc.get(reverse("studies:detail", args=["lead"])).content.decode()
    assert f'id="publish" href="{reverse("rating:publish", args=["lead"])}"' in html
