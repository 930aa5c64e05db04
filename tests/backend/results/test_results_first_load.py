"""Issue 18, point 13: the aggregation writes what the results page needs (figures as SVG and the page's rows),
so the first load of a result renders stored data and does no analysis, fitting or figure work; and the page
shows realised model captions beside the model's words (point 2)."""
from unittest import mock

import pytest

from backend.results import computing, figures, service, views
from backend.results.models import AggregateResult
from backend.results.simulated import build_simulated_study
from backend.studies.models import Candidate, Study

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


@pytest.fixture(autouse=True)
def _fast(settings):
    settings.RESULTS_BOOTSTRAP = 100
    settings.RESULTS_INLINE_MAX_RANKINGS = 5000


def _boom(*_a, **_k):
    raise AssertionError("the first page load after aggregation must not compute")


HEAVY = [(computing, "compute_payload"), (computing, "analyse"), (computing, "render_all"),
         (computing, "rater_aware_payload"), (figures, "build"), (figures, "to_svg"), (figures, "render_all"),
         (figures, "_ranked_order"), (figures, "available"), (views, "page_data"), (views, "_rater_rows"),
         (views, "_rater_aware_context")]


def test_first_load_after_aggregation_renders_stored_rows(rc, researcher):
    study = build_simulated_study(researcher, slug="fast", n_items=12, raters_per_item=3, seed=5)
    cand = Candidate.objects.filter(item__study=study).exclude(text="").first() or \
        Candidate.objects.filter(item__study=study).first()
    Candidate.objects.filter(pk=cand.pk).update(text="a person walks forward for four steps",
                                                raw_text="a person walk forward for four step")
    result, _ = service.get_results(Study.objects.get(pk=study.pk), inline=True)  # the web queue's aggregation
    assert result.status == AggregateResult.Status.DONE
    page = result.payload["page"]
    assert page["summary"] and page["figures"] and page["raters"]
    with mock.patch.multiple("backend.results.computing", **{n: mock.DEFAULT for m, n in HEAVY if m is computing}) \
            as patched_c, \
            mock.patch.multiple("backend.results.figures", **{n: mock.DEFAULT for m, n in HEAVY if m is figures}) \
            as patched_f, \
            mock.patch.multiple("backend.results.views", **{n: mock.DEFAULT for m, n in HEAVY if m is views}) \
            as patched_v:
        for mocked in (*patched_c.values(), *patched_f.values(), *patched_v.values()):
            mocked.side_effect = _boom
        r = rc.get("/results/fast/")
    assert r.status_code == 200
    html = r.content.decode()
    for f in page["figures"]:
        assert f'data-figure="{f["name"]}"' in html
    assert html.count("<svg") >= len(page["figures"])
    for row in page["summary"]:
        assert row["name"] in html
    assert 'id="model-words"' in html and "a person walk forward for four step" in html


def test_a_result_stored_before_the_page_rows_still_renders(rc, researcher):
    study = build_simulated_study(researcher, slug="old", n_items=8, raters_per_item=3, seed=6)
    result, _ = service.get_results(study, inline=True)
    p = dict(result.payload)
    p.pop("page")
    AggregateResult.objects.filter(pk=result.pk).update(payload=p)
    html = rc.get("/results/old/").content.decode()
    assert 'data-figure="rank_distribution"' in html and 'id="model-words"' not in html
