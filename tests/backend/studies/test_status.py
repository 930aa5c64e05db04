"""The study's status moves (backend/studies/status.py): every allowed move, every refused one, and readiness
following what stops publishing (an import, a merge, a settings change, the end of generation)."""
import itertools

import pytest

from backend.studies import status
from backend.studies.imports.applying import import_now
from backend.studies.models import Candidate, Item, Study, System

from .helpers import clip_record
from .motion_files import fk_joints, npy_bytes, zip_bytes

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

S = Study.Status
ALLOWED = {
    (S.DRAFT, S.READY), (S.DRAFT, S.GENERATING),
    (S.READY, S.DRAFT), (S.READY, S.GENERATING), (S.READY, S.LIVE),
    (S.GENERATING, S.DRAFT), (S.GENERATING, S.READY),
    (S.LIVE, S.CLOSED),
}
REFUSED = [pair for pair in itertools.product(S.values, repeat=2) if pair not in ALLOWED]


def fill(study, n_items=2):
    """Caption-ranking items with the study's number of candidates, one of them ground truth: ready to publish."""
    gt, _ = System.objects.get_or_create(name="ground_truth", defaults={"kind": "ground_truth"})
    for i in range(n_items):
        item = Item.objects.create(study=study, external_id=f"i{i}", motion=clip_record(f"i{i}.npy"))
        for k in range(study.candidates_per_item):
            system = gt if k == 0 else System.objects.get_or_create(name=f"sys{k}")[0]
            Candidate.objects.create(item=item, system=system, text=f"caption {i}.{k} about walking")


@pytest.fixture
def study(make_study):
    return make_study(slug="st", candidates_per_item=2, items_per_assignment=1)


def test_the_table_is_the_documented_life_cycle():
    assert {(a, b) for a, targets in status.MOVES.items() for b in targets} == ALLOWED
    assert set(status.MOVES) == set(S.values)
    assert status.EDITABLE == (S.DRAFT, S.READY)


@pytest.mark.parametrize("current,to", sorted(ALLOWED))
def test_each_allowed_move(study, current, to):
    Study.objects.filter(pk=study.pk).update(status=current)
    study.refresh_from_db()
    status.move(study, to)
    study.refresh_from_db()
    assert study.status == to
    assert (study.published_at is not None) == (to == S.LIVE)
    assert (study.closed_at is not None) == (to == S.CLOSED)


@pytest.mark.parametrize("current,to", REFUSED)
def test_each_refused_move_changes_nothing(study, current, to):
    Study.objects.filter(pk=study.pk).update(status=current)
    study.refresh_from_db()
    with pytest.raises(status.StatusRefused, match="cannot become"):
        status.move(study, to)
    study.refresh_from_db()
    assert study.status == current and study.published_at is None and study.closed_at is None


@pytest.mark.parametrize("value,editable", [(S.DRAFT, True), (S.READY, True), (S.GENERATING, False),
                                            (S.LIVE, False), (S.CLOSED, False)])
def test_is_editable(value, editable):
    assert Study(status=value).is_editable is editable


def test_readiness_follows_what_stops_publishing(study):
    assert status.refresh_readiness(study) == S.DRAFT  # no items
    fill(study)
    assert status.refresh_readiness(study) == S.READY
    study.refresh_from_db()
    assert study.status == S.READY
    Candidate.objects.filter(item__external_id="i0").first().delete()  # an item now lacks a candidate
    assert status.refresh_readiness(study) == S.DRAFT
    assert Study.objects.get(pk=study.pk).status == S.DRAFT


@pytest.mark.parametrize("value", [S.GENERATING, S.LIVE, S.CLOSED])
def test_readiness_leaves_other_statuses_alone(study, value):
    fill(study)
    Study.objects.filter(pk=study.pk).update(status=value)
    study.refresh_from_db()
    assert status.refresh_readiness(study) == value


def test_a_fully_imported_study_is_ready(make_study):
    mot = make_study(slug="mot", kind="motion_ranking", candidates_per_item=2, items_per_assignment=1)
    import_now(mot, "d.csv", b"item_id,text\nd1,a person walks\n")
    assert Study.objects.get(pk=mot.pk).status == S.DRAFT  # a description without its motions
    import_now(mot, "m.zip", zip_bytes({"d1__ground_truth.npy": npy_bytes(fk_joints(10, seed=1)),
                                        "d1__tm2t.npy": npy_bytes(fk_joints(12, seed=2))}))
    assert Study.objects.get(pk=mot.pk).status == S.READY


def test_merging_identical_candidates_makes_a_study_ready(rc, make_study):
    cap = make_study(slug="cap", candidates_per_item=2, items_per_assignment=1, keep_duplicate_candidates=True)
    fill(cap, n_items=1)
    Candidate.objects.filter(system__name="sys1").update(text="Caption 0.0 about walking")  # the same caption
    assert status.refresh_readiness(cap) == S.READY  # kept apart, as the setting says
    Study.objects.filter(pk=cap.pk).update(keep_duplicate_candidates=False)
    cap.refresh_from_db()
    assert status.refresh_readiness(cap) == S.DRAFT  # now it would be shown twice
    rc.post(f"/studies/{cap.slug}/merge-duplicates/")
    assert Study.objects.get(pk=cap.pk).status == S.READY


def test_generation_start_and_finish(study):
    assert status.start_generating(study.pk)
    study.refresh_from_db()
    assert study.status == S.GENERATING
    assert not status.start_generating(study.pk)  # already generating
    assert status.finish_generating(study) == S.DRAFT  # nothing to publish yet
    fill(study)
    status.start_generating(study.pk)
    study.refresh_from_db()
    assert status.finish_generating(study) == S.READY
    Study.objects.filter(pk=study.pk).update(status=S.LIVE)
    assert not status.start_generating(study.pk)
    assert Study.objects.get(pk=study.pk).status == S.LIVE


def test_go_live_and_close(study):
    fill(study)
    study.refresh_from_db()
    assert study.status == S.DRAFT  # made directly, readiness not refreshed: go_live refreshes it
    status.go_live(study)
    assert Study.objects.get(pk=study.pk).status == S.LIVE
    assert status.close(study) == []
    assert study.status == S.CLOSED and study.closed_at is not None
    assert status.close(study) == ["only a live study can be closed; this one is closed"]


def test_go_live_refuses_a_study_that_is_not_ready(study):
    with pytest.raises(status.StatusRefused):
        status.go_live(study)  # no items
    assert Study.objects.get(pk=study.pk).status == S.DRAFT
