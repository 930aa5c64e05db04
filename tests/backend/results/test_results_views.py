"""The results page and its endpoints through the Django test client."""
import csv
import io
import json
import re
from unittest import mock

import pytest

from backend.raters.models import Assignment, Rater, Task
from backend.results.models import AggregateResult, MetricScore
from backend.results.simulated import build_simulated_study
from backend.studies.models import Candidate, Item, Study, System

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]
NAN = re.compile(r"\bnan\b|\binf\b", re.IGNORECASE)
FIGS = ["rank_distribution", "mean_rank", "pl_worth", "win_rate", "cd_diagram", "agreement", "position_bias",
        "metric_agreement"]


@pytest.fixture(autouse=True)
def _fast(settings):
    settings.RESULTS_BOOTSTRAP = 200
    settings.RESULTS_INLINE_MAX_RANKINGS = 5000


@pytest.fixture
def demo(researcher):
    return build_simulated_study(researcher, slug="demo", n_items=20, raters_per_item=3, seed=3)


def _page(client, slug):
    r = client.get(f"/results/{slug}/")
    assert r.status_code == 200
    html = r.content.decode()
    assert not NAN.search(html), NAN.search(html)
    return html


def test_login_and_staff_required(client, django_user_model, demo):
    r = client.get("/results/demo/")
    assert r.status_code == 302 and "/accounts/login/" in r["Location"]
    client.force_login(django_user_model.objects.create_user("rater", password="x-123456"))
    assert client.get("/results/demo/").status_code == 403
    assert client.get("/results/demo/export/rankings.csv").status_code == 403
    assert client.get("/results/demo/progress/").status_code == 403


def test_unknown_study_is_404(rc):
    assert rc.get("/results/nope/").status_code == 404


def test_full_page_has_every_figure_and_counts_excluded_work(rc, demo):
    html = _page(rc, "demo")
    for name in FIGS:
        assert f'data-figure="{name}"' in html, name
        assert f"/results/demo/figures/{name}.svg" in html and f"/results/demo/figures/{name}.png" in html
    assert html.count("<svg") >= len(FIGS)
    assert "<strong>60</strong> accepted rankings enter the results" in html
    assert "3 rejected: too fast" in html and "2 abandoned" in html and "2 rejected by researcher" in html
    assert "Attention checks: 12 answered, 1 failed" in html
    assert "60 accepted rankings" in html            # each figure says what is behind it
    assert "Kendall&#x27;s W" in html or "Kendall's W" in html
    assert "Ground truth" in html
    # The result is stored: a second view does not recompute.
    assert AggregateResult.objects.filter(study=demo, status="done").count() == 1
    with mock.patch("backend.results.service.run_and_store") as run:
        _page(rc, "demo")
        run.assert_not_called()


def test_new_work_invalidates_the_stored_result(rc, demo):
    _page(rc, "demo")
    t = Task.objects.filter(assignment__study=demo, status="accepted", purpose="rating").first()
    t.status = Task.Status.REJECTED_BY_RESEARCHER
    t.save()
    html = _page(rc, "demo")
    assert "<strong>59</strong> accepted rankings" in html
    assert "3 rejected by researcher" in html


def test_empty_study(rc, researcher):
    Study.objects.create(slug="empty", title="Empty", owner=researcher)
    html = _page(rc, "empty")
    assert 'id="empty-state"' in html and "No accepted rankings yet" in html
    assert "<svg" not in html


def test_study_with_only_excluded_work(rc, demo):
    Task.objects.filter(assignment__study=demo, status="accepted", purpose="rating").update(status="rejected_too_fast")
    html = _page(rc, "demo")
    assert "No accepted rankings yet" in html
    assert "63 rejected: too fast" in html


def _tiny_study(owner, slug, systems, rankings, partial_ok=True):
    study = Study.objects.create(slug=slug, title=slug, owner=owner)
    syss = [System.objects.get_or_create(name=n)[0] for n in systems]
    for i, rks in enumerate(rankings):
        item = Item.objects.create(study=study, external_id=f"I{i}")
        cands = [Candidate.objects.create(item=item, system=s, text=s.name) for s in syss]
        for r, order in enumerate(rks):
            rater = Rater.objects.get_or_create(provider="inhouse", external_id=f"{slug}-r{r}")[0]
            a = Assignment.objects.get_or_create(study=study, rater=rater)[0]
            shown = [c.id for c in cands]
            Task.objects.create(assignment=a, item=item, position=i, shown_order=shown, ranking=order,
                                ranked_candidates=[shown[k] for k in order], status="accepted")
    return study


def test_one_system(rc, researcher):
    _tiny_study(researcher, "one", ["Solo"], [[[0], [0]], [[0]]])
    html = _page(rc, "one")
    assert "Only one system has been ranked (Solo)" in html
    assert "Nothing to compare yet" in html
    assert rc.get("/results/one/export/paper_histogram.tex").status_code == 409
    assert rc.get("/results/one/export/rankings.csv").status_code == 200


def test_never_ranked_system_and_partial_lists(rc, researcher):
    # Four systems have candidates; no ranking lists P-Never, and some list only two of the other three.
    _tiny_study(researcher, "partial", ["P-A", "P-B", "P-C", "P-Never"],
                [[[0, 1, 2], [1, 0]], [[0, 2], [2, 0, 1]], [[1, 0, 2], [0, 1, 2]]])
    html = _page(rc, "partial")
    assert "Never ranked: P-Never" in html
    assert "2 of 6 rankings are partial lists" in html
    assert 'data-figure="rank_distribution"' in html


def test_figure_downloads(rc, demo):
    _page(rc, "demo")
    svg = rc.get("/results/demo/figures/win_rate.svg")
    assert svg.status_code == 200 and svg["Content-Type"] == "image/svg+xml"
    assert svg.content.startswith(b"<?xml") and b"<svg" in svg.content
    png = rc.get("/results/demo/figures/rank_distribution.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert rc.get("/results/demo/figures/nope.svg").status_code == 404
    assert rc.get("/results/demo/figures/win_rate.gif").status_code == 404


def test_exports(rc, demo):
    r = rc.get("/results/demo/export/rankings.csv")
    rows = list(csv.DictReader(io.StringIO(r.content.decode())))
    assert len(rows) == Task.objects.filter(assignment__study=demo).count()
    ok = [x for x in rows if x["in_results"] == "1"]
    assert len(ok) == 60
    assert {x["status"] for x in rows} >= {"accepted", "rejected_too_fast", "abandoned"}
    first = ok[0]
    assert len(first["shown_systems"].split("|")) == 6 and len(first["ranked_systems"].split("|")) == 6
    js = json.loads(rc.get("/results/demo/export/rankings.json").content)
    assert len(js["tasks"]) == len(rows)
    summary = list(csv.DictReader(io.StringIO(rc.get("/results/demo/export/summary.csv").content.decode())))
    assert len(summary) == 6 and all(float(s["mean_rank_lo"]) <= float(s["mean_rank"]) <= float(s["mean_rank_hi"]) for s in summary)
    sj = json.loads(rc.get("/results/demo/export/summary.json").content)
    assert sj["friedman"]["n_items"] == 20
    hist = rc.get("/results/demo/export/paper_histogram.csv").content.decode().splitlines()
    assert hist[0].startswith("system,1st,2nd,3rd,4th,5th,6th,mean_rank")
    tex = rc.get("/results/demo/export/paper_histogram.tex").content.decode()
    assert "\\begin{tabular}" in tex and "\\toprule" in tex and "Ground truth" in tex
    ptex = rc.get("/results/demo/export/paper_pairwise.tex").content.decode()
    assert "\\scriptsize[" in ptex
    pcsv = list(csv.reader(io.StringIO(rc.get("/results/demo/export/paper_pairwise.csv").content.decode())))
    assert pcsv[0][1].startswith("vs ") and len(pcsv) == 7
    a, b = float(pcsv[1][2]), float(pcsv[2][1])
    assert a + b == pytest.approx(100, abs=0.11)
    snap = json.loads(rc.get("/results/demo/export/snapshot.json").content)
    assert snap["format"] == "motioneval-study-snapshot" and len(snap["sha256"]) == 64
    assert rc.get("/results/demo/export/other.txt").status_code == 404
    for x in ("rankings.csv", "rankings.json", "summary.csv", "paper_pairwise.tex", "snapshot.json"):
        resp = rc.get(f"/results/demo/export/{x}")
        assert "attachment" in resp["Content-Disposition"]
        assert not NAN.search(resp.content.decode())


def _upload(client, text, direction="auto"):
    f = io.BytesIO(text.encode())
    f.name = "scores.csv"
    return client.post("/results/demo/metrics/", {"scores": f, "direction": direction}, follow=True)


def test_metric_upload_good_and_bad(rc, demo):
    MetricScore.objects.filter(study=demo).delete()
    r = _upload(rc, "item,system,metric,value\nM001,Ground truth,CIDEr,1.2\nM001,TM2T beam 4,CIDEr,0.8\n"
                              "M002,Ground truth,CIDEr,0.9\nM002,TM2T beam 4,CIDEr,1.1\n,Ground truth,FID,0.1\n,TM2T beam 4,FID,0.5\n")
    html = r.content.decode()
    assert "Stored 6 scores for CIDEr, FID" in html
    assert MetricScore.objects.get(study=demo, metric="FID", system__name="Ground truth").higher_is_better is False
    assert MetricScore.objects.get(study=demo, metric="CIDEr", item__external_id="M001", system__name="Ground truth").higher_is_better
    assert "CIDEr" in html and 'data-figure="metric_agreement"' in html
    bad = _upload(rc, "item,system,metric,value\nM999,Ground truth,X,1\nM001,Nobody,X,2\nM001,Ground truth,X,abc\n")
    text = bad.content.decode()
    assert "Nothing was stored" in text and "unknown item &#x27;M999&#x27;" in text
    assert "Nobody" in text and "not a finite number" in text
    assert not MetricScore.objects.filter(metric="X").exists()
    missing = _upload(rc, "a,b\n1,2\n")
    assert "missing column" in missing.content.decode()
    r = rc.post("/results/demo/metrics/delete/", {"metric": "CIDEr"}, follow=True)
    assert "Deleted 4 scores of CIDEr" in r.content.decode()


def test_large_study_goes_to_the_web_queue_with_progress(rc, demo, settings):
    settings.RESULTS_INLINE_MAX_RANKINGS = 10
    fake = mock.Mock(id="task-123")
    with mock.patch("backend.results.tasks.aggregate_study.apply_async", return_value=fake) as send:
        html = _page(rc, "demo")
    send.assert_called_once()
    assert send.call_args.kwargs["queue"] == "web"
    assert 'id="progress-card"' in html and "Compute here instead" in html
    row = AggregateResult.objects.get(study=demo)
    assert row.status == "queued" and row.task_id == "task-123"
    row.done, row.total = 300, 1000
    row.save()
    with mock.patch("celery.result.AsyncResult") as ar:
        ar.return_value.info = {"done": 450, "total": 1000}
        p = rc.get(f"/results/demo/progress/?result={row.pk}").json()
    assert p["status"] == "queued" and p["done"] == 450 and p["fraction"] == pytest.approx(0.45) and not p["ready"]
    # Reloading does not queue twice.
    with mock.patch("backend.results.tasks.aggregate_study.apply_async") as send2:
        _page(rc, "demo")
        send2.assert_not_called()
    # "Compute here instead".
    r = rc.post("/results/demo/compute/", follow=True)
    assert 'data-figure="rank_distribution"' in r.content.decode()
    assert rc.get(f"/results/demo/progress/?result={row.pk}").json()["ready"]


def test_no_broker_is_a_clear_failure_with_a_way_out(rc, demo, settings):
    settings.RESULTS_INLINE_MAX_RANKINGS = 10
    with mock.patch("backend.results.tasks.aggregate_study.apply_async", side_effect=ConnectionRefusedError("no redis")):
        html = _page(rc, "demo")
    assert "Could not reach the task queue" in html and 'id="failed-card"' in html


def test_rater_table_links_to_review(rc, demo):
    html = _page(rc, "demo")
    assert 'id="raters"' in html and "prolific:demo-P001" in html
    a = Assignment.objects.filter(study=demo).first()
    assert f'href="/studies/demo/work/{a.pk}/"' in html
