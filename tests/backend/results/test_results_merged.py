"""Merged candidates in the results (issue 18, point 1): one shown candidate credits its place to every system
that produced it, as a tie; the page says how ties are treated, the exports say which rows were merged, and the
snapshot re-runs to the same data."""
import csv
import io
import json

import numpy as np
import pytest

from backend.raters.models import Assignment, Rater, Task
from backend.results.aggregation.io import from_snapshot, verify_snapshot
from backend.results.loading import load_study
from backend.studies.models import Candidate, Item, Study, System

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


@pytest.fixture(autouse=True)
def _fast(settings):
    settings.RESULTS_BOOTSTRAP = 100


@pytest.fixture
def merged_study(researcher):
    """Items I0, I1 with candidates of M-gt, M-beam, M-greedy; in I0 greedy said what beam said (merged)."""
    study = Study.objects.create(slug="merged", title="merged", owner=researcher, candidates_per_item=3)
    gt = System.objects.create(name="M-gt", kind="ground_truth")
    beam, greedy = System.objects.create(name="M-beam"), System.objects.create(name="M-greedy")
    orders = {0: [[0, 1], [1, 0], [0, 1]], 1: [[0, 1, 2], [2, 1, 0], [1, 0, 2]]}  # display indices, best first
    for i in (0, 1):
        item = Item.objects.create(study=study, external_id=f"I{i}")
        c_gt = Candidate.objects.create(item=item, system=gt, text=f"walks {i}")
        c_beam = Candidate.objects.create(item=item, system=beam, text=f"runs {i}")
        c_greedy = Candidate.objects.create(item=item, system=greedy, text=f"runs {i}." if i == 0 else f"hops {i}",
                                            merged_into=c_beam if i == 0 else None)
        shown = [c_gt.id, c_beam.id] if i == 0 else [c_gt.id, c_beam.id, c_greedy.id]
        for r, order in enumerate(orders[i]):
            rater = Rater.objects.get_or_create(provider="inhouse", external_id=f"m-r{r}")[0]
            a = Assignment.objects.get_or_create(study=study, rater=rater)[0]
            Task.objects.create(assignment=a, item=item, position=i, shown_order=shown, ranking=order,
                                ranked_candidates=[shown[k] for k in order], status="accepted")
    return study


def test_a_merged_candidate_puts_its_systems_in_one_place(merged_study):
    sd = load_study(merged_study)
    assert [s.name for s in sd.systems] == ["M-gt", "M-beam", "M-greedy"]
    d = sd.data
    first = d.items == 0
    # I0, rater 0 ranked the ground truth first, then the merged candidate (beam = greedy, tied second).
    assert d.rankings[first].tolist() == [[0, 1, 2], [1, 2, 0], [0, 1, 2]]
    assert d.ties[first].tolist() == [[False, False, True], [False, True, False], [False, False, True]]
    assert d.shared_positions[first].tolist() == [[1, 2, 2], [3, 1, 1], [1, 2, 2]]
    assert not d.tied_rankings[~first].any()


def test_page_states_the_tie_rule_and_exports_say_which_rows_were_merged(rc, merged_study):
    html = rc.get("/results/merged/").content.decode()
    assert 'data-message="ties"' in html and "3 of 6 rankings rank a merged candidate" in html
    rows = list(csv.DictReader(io.StringIO(rc.get("/results/merged/export/rankings.csv").content.decode())))
    beam0 = Candidate.objects.get(item__external_id="I0", system__name="M-beam").id
    merged_rows = [r for r in rows if r["merged"]]
    assert [r["item"] for r in merged_rows] == ["I0"] * 3 and {r["merged"] for r in merged_rows} == {f"{beam0}:M-beam=M-greedy"}
    assert merged_rows[0]["ranked_systems"] == "M-gt|M-beam=M-greedy"
    assert all(r["merged"] == "" for r in rows if r["item"] == "I1")
    js = json.loads(rc.get("/results/merged/export/rankings.json").content)
    assert js["tasks"][0]["merged"] == [f"{beam0}:M-beam=M-greedy"] and "merged lists" in js["notes"]
    hist = list(csv.reader(io.StringIO(rc.get("/results/merged/export/paper_histogram.csv").content.decode())))
    greedy = next(r for r in hist if r[0] == "M-greedy")
    # M-greedy: I0 shared 2nd, 1st, 2nd; I1 3rd, 1st, 3rd -> 1st 33.3 %, 2nd 33.3 %, 3rd 33.3 %.
    assert greedy[1:4] == ["33.3", "33.3", "33.3"]


def test_snapshot_carries_the_merges_and_reruns_to_the_same_data(rc, merged_study):
    snap = json.loads(rc.get("/results/merged/export/snapshot.json").content)
    assert verify_snapshot(snap)
    greedy0 = next(c for c in snap["content"]["candidates"] if c["system"] == "M-greedy" and c["item"] == "I0")
    assert greedy0["merged_into"] == Candidate.objects.get(item__external_id="I0", system__name="M-beam").id
    data, labels = from_snapshot(snap)
    sd = load_study(merged_study)
    assert labels == [s.name for s in sd.systems]
    np.testing.assert_array_equal(data.rankings, sd.data.rankings)
    np.testing.assert_array_equal(data.ties, sd.data.ties)
