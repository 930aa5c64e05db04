"""prepare_launch and the attention checks it builds from the media; checks marking a rater's work."""
import numpy as np
import pytest
from django.test import Client

from backend.raters import attention, launch, pool
from backend.raters.models import Assignment, Task
from backend.studies.models import Item, Study, System
from tests.fixtures.studies import live_study
from worker.motion.features import mirror_joints

from .helpers import answer, gt_first, gt_last, join, next_task

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


def test_prepare_launch_names_what_is_missing():
    study = live_study(n_items=0, provider=Study.Provider.PROLIFIC, requires_qualification=True, attention_check_rate=0.7)
    problems = " | ".join(launch.prepare_launch(study))
    assert "no items to rate" in problems
    assert "needs gold items" in problems
    assert "attention-check rate above 50%" in problems
    assert "missing: completed, failed attention check, no consent" in problems


def test_gold_items_need_one_ground_truth():
    study = live_study(gold=2, requires_qualification=True)
    gold = pool.gold_items(study).first()
    gold.candidates.filter(system__kind=System.Kind.GROUND_TRUTH).delete()
    assert any("gold items do not have exactly one ground-truth candidate" in p and gold.external_id in p
               for p in launch.prepare_launch(study))
    assert launch.prepare_launch(live_study(slug="s2", requires_qualification=True, quiz_size=0)) == []


def test_only_gold_items_is_not_launchable():
    study = live_study(n_items=0, gold=2)
    assert any("no items to rate" in p for p in launch.prepare_launch(study))


def test_launchable_study_without_checks_has_no_problems():
    assert launch.prepare_launch(live_study()) == []
    assert not Item.objects.exclude(check_kind="").exists()


def test_caption_checks_other_clip_and_left_right_swap():
    study = live_study(n_items=6, attention_check_rate=0.2, status=Study.Status.DRAFT)
    assert launch.prepare_launch(study) == []
    checks = list(pool.check_items(study).prefetch_related("candidates__system"))
    assert {c.check_kind for c in checks} == {Item.Check.OTHER_CLIP, Item.Check.LR_SWAP}
    gt_captions = {i.pk: attention.ground_truth(i).text for i in pool.regular_items(study)}
    for check in checks:
        source = check.check_source
        assert check.motion_id == source.motion_id and check.study_id == study.pk and not check.is_gold
        cands = list(check.candidates.all())
        assert len(cands) == 6
        distractor = [c for c in cands if c.system.kind == System.Kind.ATTENTION]
        assert len(distractor) == 1
        # The ground truth stays; exactly one non-GT candidate was replaced.
        assert attention.ground_truth(check).text == gt_captions[source.pk]
        assert {c.system_id for c in cands} - {distractor[0].system_id} < {c.system_id for c in source.candidates.all()}
        text = distractor[0].text
        if check.check_kind == Item.Check.LR_SWAP:
            assert attention.mentions_side(gt_captions[source.pk]) and text == attention.swap_left_right(gt_captions[source.pk])
        else:
            assert text in gt_captions.values() and text != gt_captions[source.pk]
    # Built once: a second launch check does not add more.
    assert launch.prepare_launch(study) == [] and pool.check_items(study).count() == len(checks)


def test_swap_left_right_keeps_case():
    assert attention.swap_left_right("Left hand, then the RIGHT foot; turns leftward") == "Right hand, then the LEFT foot; turns rightward"
    assert not attention.mentions_side("jumps twice") and attention.mentions_side("steps Right")


def test_motion_checks_frozen_reversed_and_mirrored_only_when_a_side_is_named():
    study = live_study(kind=Study.Kind.MOTION_RANKING, n_items=8, n_candidates=3, attention_check_rate=0.3)
    assert launch.prepare_launch(study) == []
    kinds = {}
    for check in pool.check_items(study).prefetch_related("candidates__system", "candidates__motion"):
        assert check.text == check.check_source.text
        gt = attention.ground_truth(check).motion
        bad = next(c for c in check.candidates.all() if c.system.kind == System.Kind.ATTENTION).motion
        original, made = attention.load_joints(gt), attention.load_joints(bad)
        assert made.shape == original.shape and bad.skeleton == gt.skeleton and bad.n_frames == gt.n_frames
        if check.check_kind == Item.Check.FROZEN:
            assert np.allclose(made, made[0][None])
        elif check.check_kind == Item.Check.REVERSED:
            assert np.allclose(made, original[::-1])
        else:
            assert check.check_kind == Item.Check.MIRRORED and attention.mentions_side(check.text)
            assert np.allclose(made, mirror_joints(original))
        kinds.setdefault(check.check_kind, []).append(check)
        # The clip carries nothing that tells a rater it is a check.
        assert "attention" not in bad.joints.name and str(bad.uid) not in (check.external_id or "")
    assert set(kinds) == {Item.Check.FROZEN, Item.Check.REVERSED, Item.Check.MIRRORED}


def test_publishing_runs_prepare_launch_and_goes_live():
    study = live_study(status=Study.Status.DRAFT, n_items=3, attention_check_rate=0.2, items_per_assignment=3)
    assert launch.publish(study) == []
    study.refresh_from_db()
    assert study.status == Study.Status.LIVE and pool.check_items(study).exists()
    broken = live_study(slug="s2", status=Study.Status.DRAFT, provider=Study.Provider.PROLIFIC, completion_code="C",
                        attention_check_rate=0.2)
    problems = launch.publish(broken)
    assert any("failed attention check, no consent" in p for p in problems)
    assert not pool.check_items(broken).exists()  # refused: nothing built


def _run(client, study, fail=()):
    """Take every task; attention checks listed in `fail` (by order among checks) are failed."""
    join(client, study)
    seen, checks = [], 0
    while (t := next_task(client, study)) is not None:
        seen.append(t)
        if t.purpose == Task.Purpose.ATTENTION:
            answer(client, t, gt_last(t) if checks in fail else gt_first(t))
            checks += 1
        else:
            answer(client, t)
    return seen


def test_checks_are_mixed_in_at_the_rate_never_first_and_passed_checks_are_accepted(client):
    study = live_study(n_items=8, items_per_assignment=3, attention_check_rate=0.25)
    assert launch.prepare_launch(study) == []
    tasks = _run(client, study)
    assert len(tasks) == 4 and [t.purpose for t in tasks].count(Task.Purpose.ATTENTION) == 1
    assert tasks[0].purpose == Task.Purpose.RATING
    check = next(t for t in tasks if t.purpose == Task.Purpose.ATTENTION)
    assert Task.objects.get(pk=check.pk).status == Task.Status.ACCEPTED
    # No rater sees an item and its attention check.
    rated = {t.item_id for t in tasks if t.purpose == Task.Purpose.RATING}
    assert check.item.check_source_id not in rated
    # Checks are not results.
    assert not pool.accepted_tasks(study).filter(purpose=Task.Purpose.ATTENTION).exists()
    assert pool.accepted_tasks(study).count() == 3


def test_a_failed_check_marks_the_work_and_warns(client):
    study = live_study(n_items=8, items_per_assignment=4, attention_check_rate=0.34, max_failed_checks=3)
    launch.prepare_launch(study)
    join(client, study)
    while (t := next_task(client, study)).purpose != Task.Purpose.ATTENTION:
        answer(client, t)
    response = answer(client, t, gt_last(t))
    t.refresh_from_db()
    assert t.status == Task.Status.FAILED_ATTENTION and "wrong candidate" in t.status_reason
    page = client.get(response["Location"], follow=True).content.decode()
    assert "failed an attention check" in page and "2 more failed checks will end the study" in page
    assert Assignment.objects.get().status == Assignment.Status.ACTIVE


def test_too_many_failed_checks_end_the_assignment_with_the_failed_code(client):
    study = live_study(n_items=8, items_per_assignment=3, attention_check_rate=0.25, max_failed_checks=1,
                       code_failed_attention="FAILED-7")
    launch.prepare_launch(study)
    tasks = _run(client, study, fail=(0,))
    a = Assignment.objects.get()
    assert a.status == Assignment.Status.FAILED_ATTENTION and a.completion_code == "FAILED-7"
    # The rater's ratings leave the results and their items go back to the pool.
    assert not pool.accepted_tasks(study).exists()
    assert all(Task.objects.get(pk=t.pk).status != Task.Status.ACCEPTED for t in tasks if t.purpose == Task.Purpose.RATING)
    page = client.get("/r/s1/done/").content.decode()
    assert "attention checks were failed" in page and "FAILED-7" in page
    other = Client()
    join(other, study)
    assert next_task(other, study) is not None
    # The check is not shown again after the assignment ended.
    assert client.get("/r/s1/next/")["Location"] == "/r/s1/done/"


def test_too_fast_check_is_too_fast_not_failed(client):
    study = live_study(n_items=8, items_per_assignment=3, attention_check_rate=0.25, max_failed_checks=1)
    launch.prepare_launch(study)
    join(client, study)
    while (t := next_task(client, study)).purpose != Task.Purpose.ATTENTION:
        answer(client, t)
    answer(client, t, gt_last(t), wait=2)
    assert Task.objects.get(pk=t.pk).status == Task.Status.REJECTED_TOO_FAST
    # Not ended by a failed check (the answer chose the next task: the assignment may be complete already).
    assert Assignment.objects.get().status in {Assignment.Status.ACTIVE, Assignment.Status.COMPLETED}
