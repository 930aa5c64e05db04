"""export_study, import_mturk_batch, seed_simulated_study, the snapshot round trip and the web-queue task."""
import json
from io import StringIO
from unittest import mock

import numpy as np
import pytest
from django.core.management import CommandError, call_command

from backend.raters.models import Assignment, Task
from backend.results import computing, service
from backend.results.aggregation import analyse
from backend.results.aggregation.io import from_snapshot, verify_snapshot
from backend.results.exports import snapshot
from backend.results.models import AggregateResult
from backend.results.simulated import build_simulated_study
from backend.results.tasks import aggregate_study
from backend.studies.models import Study

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]

BATCH = """HITId,AssignmentId,WorkerId,AssignmentStatus,WorkTimeInSeconds,AcceptTime,SubmitTime,Input.item_id,Input.text,Input.system_1,Input.candidate_1,Input.system_2,Input.candidate_2,Input.system_3,Input.candidate_3,Answer.ranking
H1,A1,W1,Approved,41,Tue Mar 08 02:11:36 PST 2022,Tue Mar 08 02:12:17 PST 2022,m1,a man walks,GT,a man walks,TM2T,a person walks,S2S,someone runs,"1,2,3"
H1,A2,W2,Approved,35,,,m1,a man walks,TM2T,a person walks,GT,a man walks,S2S,someone runs,"2,1,3"
H1,A3,W3,Rejected,4,,,m1,a man walks,S2S,someone runs,GT,a man walks,TM2T,a person walks,"1,2,3"
H2,A4,W1,Approved,50,,,m2,a woman jumps,GT,she jumps,S2S,she sits,TM2T,a woman jumps up,"1,3"
H2,A5,W2,Submitted,44,,,m2,a woman jumps,S2S,she sits,TM2T,a woman jumps up,GT,she jumps,"3,2,1"
"""


@pytest.fixture(autouse=True)
def _fast(settings):
    settings.RESULTS_BOOTSTRAP = 200


def test_seed_simulated_study_runs_twice(researcher):
    for _ in range(2):  # the second run replaces the first study (its tasks used to protect its items)
        call_command("seed_simulated_study", "--slug", "again", "--items", "4", "--owner", "researcher", stdout=StringIO())
    from backend.studies.models import Study

    study = Study.objects.get(slug="again")
    assert Study.objects.filter(slug="again").count() == 1
    assert Task.objects.filter(assignment__study=study).count() == Task.objects.count()


def test_seed_and_export_study(tmp_path, researcher):
    call_command("seed_simulated_study", "--slug", "seeded", "--items", "8", "--owner", "researcher", stdout=StringIO())
    out = StringIO()
    call_command("export_study", "seeded", "--out", str(tmp_path / "x"), stdout=out)
    names = {p.name for p in (tmp_path / "x").iterdir()}
    for n in ("rankings.csv", "rankings.json", "summary.csv", "summary.json", "paper_histogram.csv", "paper_histogram.tex",
              "paper_pairwise.csv", "paper_pairwise.tex", "snapshot.json", "rank_distribution.svg", "rank_distribution.png",
              "win_rate.png", "cd_diagram.svg"):
        assert n in names, n
    assert "wrote" in out.getvalue()
    snap = json.loads((tmp_path / "x" / "snapshot.json").read_text())
    assert verify_snapshot(snap)
    with pytest.raises(CommandError, match="no study"):
        call_command("export_study", "missing", "--out", str(tmp_path / "y"))


def test_snapshot_hash_and_reanalysis_match_the_page(researcher):
    study = build_simulated_study(researcher, slug="snap", n_items=12, seed=11)
    snap = json.loads(json.dumps(snapshot(study, computing.analysis_params(study))))
    assert verify_snapshot(snap)
    assert all(not k.startswith("prolific") for a in snap["content"]["assignments"] for k in [a["rater"]])
    data, labels = from_snapshot(snap)
    result, sd = service.get_results(study, inline=True)
    assert labels == result.payload["labels"]
    np.testing.assert_array_equal(np.sort(data.rankings, axis=0), np.sort(sd.data.rankings, axis=0))
    re = analyse(data, labels=labels, n_boot=200, seed=computing.analysis_params(study)["seed"])
    for a, b in zip(re["summary"], result.payload["summary"]):
        assert a["mean_rank"] == pytest.approx(b["mean_rank"])
        assert a["theta"] == pytest.approx(b["theta"], abs=1e-9)
    snap["content"]["tasks"][0]["status"] = "accepted" if snap["content"]["tasks"][0]["status"] != "accepted" else "abandoned"
    assert not verify_snapshot(snap)


def _write(tmp_path, text, name="batch.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_import_mturk_batch_creates_a_study_to_reanalyse(tmp_path, researcher, client):
    path = _write(tmp_path, BATCH)
    out = StringIO()
    call_command("import_mturk_batch", path, "--study", "legacy", "--create-study", "--owner", "researcher", stdout=out)
    assert "imported 5 rankings" in out.getvalue() and "1 rejected on MTurk" in out.getvalue()
    study = Study.objects.get(slug="legacy")
    tasks = Task.objects.filter(assignment__study=study)
    assert tasks.count() == 5
    t = tasks.get(events__mturk__assignment_id="A2")
    assert [c.system.name for c in t.candidates_in_order()] == ["TM2T", "GT", "S2S"]
    assert t.ranking == [1, 0, 2] and t.seconds_taken == 35
    first = tasks.get(events__mturk__assignment_id="A1")
    assert first.seconds_taken == 41
    assert tasks.get(events__mturk__assignment_id="A3").status == "rejected_by_researcher"
    assert len(tasks.get(events__mturk__assignment_id="A4").ranked_candidates) == 2      # partial list
    assert Assignment.objects.get(study=study, rater__external_id="W1").review == "approved"
    # Re-importing the same file changes nothing.
    out2 = StringIO()
    call_command("import_mturk_batch", path, "--study", "legacy", stdout=out2)
    assert "imported 0 rankings" in out2.getvalue() and "5 already imported" in out2.getvalue()
    assert Task.objects.filter(assignment__study=study).count() == 5
    # And the results page works on it, with the partial list and the rejection counted.
    client.force_login(researcher)
    html = client.get("/results/legacy/").content.decode()
    assert "<strong>4</strong> accepted rankings" in html and "1 rejected by researcher" in html
    assert "1 of 4 rankings are partial lists" in html


def test_import_refuses_a_bad_file_and_writes_nothing(tmp_path, researcher):
    Study.objects.create(slug="legacy2", title="x", owner=researcher)
    bad = BATCH.replace('"2,1,3"', '"2,2,3"').replace("H2,A5,W2,Submitted", "H2,A5,W2,Pending")
    err = StringIO()
    with pytest.raises(CommandError, match="2 problem"):
        call_command("import_mturk_batch", _write(tmp_path, bad), "--study", "legacy2", stderr=err)
    assert "row 2 (AssignmentId A2): Answer.ranking '2,2,3' lists 2 twice" in err.getvalue()
    assert "row 5 (AssignmentId A5): AssignmentStatus 'Pending'" in err.getvalue()
    assert not Task.objects.filter(assignment__study__slug="legacy2").exists()
    out = StringIO()
    call_command("import_mturk_batch", _write(tmp_path, bad), "--study", "legacy2", "--skip-bad-rows", stdout=out,
                 stderr=StringIO())
    assert "imported 3 rankings" in out.getvalue() and "2 rows skipped" in out.getvalue()
    with pytest.raises(CommandError, match="missing columns"):
        call_command("import_mturk_batch", _write(tmp_path, "HITId,Foo\n1,2\n", "x.csv"), "--study", "legacy2",
                     stderr=StringIO())
    with pytest.raises(CommandError, match="no study"):
        call_command("import_mturk_batch", _write(tmp_path, BATCH), "--study", "nope")


def test_import_no_create_requires_existing_items(tmp_path, researcher):
    Study.objects.create(slug="legacy3", title="x", owner=researcher)
    err = StringIO()
    with pytest.raises(CommandError):
        call_command("import_mturk_batch", _write(tmp_path, BATCH), "--study", "legacy3", "--no-create", stderr=err)
    assert "item 'm1' is not in study legacy3" in err.getvalue()


def test_web_queue_task_reports_progress_and_stores_the_result(researcher):
    study = build_simulated_study(researcher, slug="task", n_items=10, seed=2)
    sd = computing.load(study)
    calls = []
    with mock.patch.object(aggregate_study, "update_state", side_effect=lambda **kw: calls.append(kw)):
        out = aggregate_study.apply(args=[study.pk, sd.fingerprint]).get()
    assert out["status"] == "done"
    row = AggregateResult.objects.get(study=study, fingerprint=sd.fingerprint)
    assert row.status == "done" and row.payload["n_rankings"] == 30 and "rank_distribution" in row.figures
    assert calls and all(c["state"] == "PROGRESS" for c in calls)
    assert calls[-1]["meta"]["done"] == calls[-1]["meta"]["total"]
    assert row.done == row.total > 0
    # Idempotent: running again leaves the stored result alone.
    with mock.patch.object(aggregate_study, "update_state"):
        again = aggregate_study.apply(args=[study.pk, sd.fingerprint]).get()
    assert again.get("skipped")


def test_task_is_registered_with_the_backend_celery_app():
    from backend.celery import app

    app.loader.import_default_modules()
    assert "backend.results.aggregate_study" in app.tasks


def test_task_sends_through_the_backend_app_while_another_app_is_current():
    """A process that made another Celery app (a probe, a model-worker client) must still queue aggregations
    on the backend's broker: a shared_task would follow the current app and send them elsewhere."""
    from celery import Celery

    from backend.celery import app

    other = Celery("elsewhere")
    other.set_current()
    try:
        assert aggregate_study.app is app
    finally:
        app.set_current()


def test_task_for_data_that_changed_replaces_the_stale_row(researcher):
    study = build_simulated_study(researcher, slug="stale", n_items=6, seed=4)
    old = computing.load(study)
    stale = AggregateResult.objects.create(study=study, fingerprint=old.fingerprint, status="queued")
    Task.objects.filter(assignment__study=study, status="accepted").first().delete()
    with mock.patch.object(aggregate_study, "update_state"):
        out = aggregate_study.apply(args=[study.pk, old.fingerprint, old.params]).get()
    assert out["fingerprint"] != old.fingerprint
    assert not AggregateResult.objects.filter(pk=stale.pk).exists()
    assert AggregateResult.objects.get(study=study).payload["n_rankings"] == 17
