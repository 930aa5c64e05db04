"""Identical candidates of one item (issue 18, point 1): one normalisation rule, found at import, after storing and
at Publish, merged by default so raters see one, credited to every system; the researcher sees the merges and can
keep identical candidates apart instead."""
import pytest
from django.urls import reverse

from backend.raters import launch, pool
from backend.studies import duplicates, publishing
from backend.studies.duplicates import merge_duplicates, normalise_caption
from backend.studies.models import Candidate, Item, Study, System

from .helpers import clip_record, confirm, problems, upload

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

CSV = (
    b"item_id,system,caption\n"
    b"i1,ground_truth,a person walks forward.\n"
    b"i1,TM2T beam 2,A person  walks forward\n"      # the same caption: case, spacing, final full stop
    b"i1,TM2T greedy,a person walks forward!\n"       # and again
    b"i1,TM2T sample,a person walks backward.\n"
    b"i2,ground_truth,someone jumps twice.\n"
    b"i2,TM2T beam 2,someone jumps.\n"
    b"i2,TM2T greedy,someone jumps\n"                 # identical to beam 2, not to the ground truth
    b"i2,TM2T sample,a person sits down.\n"
)


@pytest.fixture
def cap(make_study):
    study = make_study(slug="cap", kind="caption_ranking", candidates_per_item=4, items_per_assignment=2)
    for ext in ("i1", "i2"):
        Item.objects.create(study=study, external_id=ext, motion=clip_record(f"{ext}.npy"))
    return study


def shown_texts(item):
    return [Candidate.objects.get(pk=c).text for c in pool.base_order(item, item.study.seed)]


def test_one_normalisation_rule():
    same = ["a person walks forward.", "A person  walks forward", " a person walks forward!  ", "A PERSON WALKS FORWARD…",
            "a person\twalks\nforward ?"]
    assert {normalise_caption(t) for t in same} == {"a person walks forward"}
    assert normalise_caption("ａ person walks") == "a person walks"  # NFKC: full-width letters
    # Words, their order and punctuation inside still count.
    assert normalise_caption("walks, then runs") != normalise_caption("walks then runs")
    assert normalise_caption("a person walks forward") != normalise_caption("a person walks forwards")
    assert normalise_caption("...") == "" and normalise_caption(None) == ""


def test_import_previews_the_identical_captions_and_merges_them(rc, cap):
    r = upload(rc, "cap", "captions.csv", CSV)
    assert r.status_code == 200, problems(r)
    found = [str(d) for d in r.context["plan"].duplicates]
    assert found == ["i1: “a person walks forward.” from ground_truth, TM2T beam 2 and TM2T greedy",
                     "i2: “someone jumps.” from TM2T beam 2 and TM2T greedy"]
    assert 'id="plan-duplicates"' in r.content.decode()
    r2 = confirm(rc, "cap", r)
    assert r2.status_code == 302
    i1, i2 = Item.objects.order_by("external_id")
    # Every system keeps its candidate; the ground truth (else the first stored) is the one shown.
    assert i1.candidates.count() == 4 and i2.candidates.count() == 4
    assert sorted(shown_texts(i1)) == ["a person walks backward.", "a person walks forward."]
    assert sorted(shown_texts(i2)) == ["a person sits down.", "someone jumps twice.", "someone jumps."]
    gt = i1.candidates.get(system__name="ground_truth")
    assert set(gt.merged.values_list("system__name", flat=True)) == {"TM2T beam 2", "TM2T greedy"}
    # The researcher sees what was merged, and Publish does not refuse it.
    page = rc.get(reverse("studies:detail", args=["cap"])).content.decode()
    assert 'id="merged"' in page and "TM2T beam 2, TM2T greedy" in page and "merged: shown once" in page
    assert publishing.structure_problems(cap) == []
    summary = launch.launch_summary(cap)
    assert [str(d) for d in summary.merged] == found and (summary.shown_min, summary.shown_max) == (2, 3)


def test_publish_refuses_identical_candidates_shown_twice_until_merged(rc, cap):
    i1 = Item.objects.get(external_id="i1")
    for name, text in (("ground_truth", "a person walks."), ("beam2", "a person walks"), ("sample", "a person runs.")):
        Candidate.objects.create(item=i1, system=System.objects.get_or_create(name=name)[0], text=text)
    i2 = Item.objects.get(external_id="i2")
    for name, text in (("ground_truth", "jumps"), ("beam2", "sits"), ("sample", "kneels")):
        Candidate.objects.create(item=i2, system=System.objects.get(name=name), text=text)
    cap.candidates_per_item = 3
    cap.save()
    problems_now = publishing.structure_problems(cap)
    assert len(problems_now) == 1 and problems_now[0].startswith("1 item(s) would show the same caption twice")
    assert "i1: “a person walks.” from ground_truth and beam2" in problems_now[0]
    assert len(pool.base_order(i1, cap.seed)) == 3  # not merged yet: a rater would see it twice
    page = rc.get(reverse("studies:detail", args=["cap"])).content.decode()
    assert 'id="merge-duplicates"' in page and 'id="shown-twice"' in page
    r = rc.post(reverse("studies:merge_duplicates", args=["cap"]), follow=True)
    assert "Merged 1 identical candidate" in str(next(iter(r.context["messages"])))
    assert publishing.structure_problems(cap) == []
    assert sorted(shown_texts(i1)) == ["a person runs.", "a person walks."]
    assert merge_duplicates(i1) == 0  # idempotent


def test_keeping_duplicates_apart_is_the_researchers_explicit_choice(rc, cap):
    r = upload(rc, "cap", "captions.csv", CSV)
    confirm(rc, "cap", r)
    i1 = Item.objects.get(external_id="i1")
    form = {f: getattr(cap, f) for f in ("title", "slug", "kind", "candidates_per_item", "ratings_per_item",
                                         "items_per_assignment", "min_seconds", "assignment_timeout_minutes", "seed",
                                         "quiz_size", "quiz_pass_fraction", "qualify_min_approval_rate",
                                         "qualify_min_approved_tasks", "attention_check_rate", "max_failed_checks",
                                         "provider", "invite_token")}
    r = rc.post(reverse("studies:edit", args=["cap"]), {**form, "keep_duplicate_candidates": "on"}, follow=True)
    assert "3 identical candidates are now shown separately" in str(list(r.context["messages"])[-1])
    cap.refresh_from_db()
    assert cap.keep_duplicate_candidates and len(pool.base_order(i1, cap.seed)) == 4
    # Allowed explicitly: Publish does not refuse, and its summary lists what would be shown twice.
    assert publishing.structure_problems(cap) == []
    twice = launch.launch_summary(cap).shown_twice
    assert [d.item for d in twice] == ["i1", "i2"]
    html = rc.get(reverse("rating:publish", args=["cap"])).content.decode()
    assert 'id="twice-list"' in html and "keep duplicate candidates" in html
    assert merge_duplicates(i1) == 0  # the generation store leaves such a study alone
    # Back to the default: merged again.
    r = rc.post(reverse("studies:edit", args=["cap"]), form, follow=True)
    assert "3 identical candidates are now merged" in str(list(r.context["messages"])[-1])
    assert len(pool.base_order(i1, cap.seed)) == 2


def test_motions_are_identical_by_content_hash_and_merging_never_touches_a_live_study(make_study):
    study = make_study(slug="mot", kind="motion_ranking", candidates_per_item=3, items_per_assignment=1)
    item = Item.objects.create(study=study, external_id="d1", text="a person waves")
    gt = System.objects.create(name="ground_truth", kind="ground_truth")
    a, b = System.objects.create(name="t2m a"), System.objects.create(name="t2m b")
    same = "ab" * 32
    ca = Candidate.objects.create(item=item, system=a, motion=clip_record("a.npy", sha256=same))
    Candidate.objects.create(item=item, system=gt, motion=clip_record("gt.npy"))
    cb = Candidate.objects.create(item=item, system=b, motion=clip_record("b.npy", sha256=same))
    assert merge_duplicates([item.pk]) == 1
    cb.refresh_from_db()
    assert cb.merged_into_id == ca.pk  # neither is the ground truth: the first stored is shown
    assert len(pool.base_order(item, study.seed)) == 2
    report = duplicates.report(study)
    assert [d.systems for d in report["merged"]] == [["t2m a", "t2m b"]] and report["shown_twice"] == []
    # Once live, what raters see never changes.
    Candidate.objects.filter(pk=cb.pk).update(merged_into=None)
    study.status = Study.Status.LIVE
    study.save()
    assert merge_duplicates(Item.objects.filter(study=study)) == 0
    assert duplicates.unmerge(item) == 0


def test_attention_checks_show_what_their_item_shows(make_study):
    from backend.raters import attention

    study = make_study(slug="att", kind="caption_ranking", candidates_per_item=3, items_per_assignment=1)
    gt = System.objects.create(name="ground_truth", kind="ground_truth")
    a, b = System.objects.create(name="sa"), System.objects.create(name="sb")
    for k, (t_gt, t_a, t_b) in enumerate([("a person walks", "a person walks.", "someone kneels"),
                                          ("someone jumps", "someone waves", "a person sits")]):
        item = Item.objects.create(study=study, external_id=f"i{k}", motion=clip_record(f"{k}.npy"))
        Candidate.objects.create(item=item, system=gt, text=t_gt)
        Candidate.objects.create(item=item, system=a, text=t_a)
        Candidate.objects.create(item=item, system=b, text=t_b)
    merge_duplicates(Item.objects.filter(study=study))
    assert attention.build_attention_checks(study) == 2
    check = Item.objects.get(check_source__external_id="i0")
    texts = [normalise_caption(c.text) for c in check.candidates.all()]
    assert len(texts) == 2 and len(set(texts)) == 2  # the merged caption is not copied into the check
