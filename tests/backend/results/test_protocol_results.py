"""Each protocol's results: studies with accepted answers made directly with the domain models (Task.answer as
backend/raters/answers.py stores it), aggregated, and the page and the exports read back."""
import csv
import io
import itertools
import json
import re

import numpy as np
import pytest

from backend.raters.models import Assignment, Rater, Task
from backend.results import computing
from backend.studies.models import Candidate, Item, Study, System
from tests.fixtures.clips import make_clip

pytestmark = pytest.mark.django_db


@pytest.fixture(autouse=True)
def _fast(settings):
    settings.RESULTS_BOOTSTRAP = 100

WORTH = {"P-good": 1.2, "P-mid": 0.2, "P-bad": -1.0, "P-worst": -1.6}


def systems(names=tuple(WORTH)):
    return [System.objects.get_or_create(name=n)[0] for n in names]


def make(owner, slug, protocol, n_items=8, n_raters=6, criteria=(), shown=None, merged=False, seed=0,
         compare_with=None, flip=(), raters=None, kind="caption_ranking"):
    """A published study of `protocol` whose raters answer by a Plackett–Luce model of WORTH (criteria in
    `flip` answer with the worths reversed); with `merged`, item I0's P-worst candidate is P-bad's output."""
    study = Study.objects.create(slug=slug, title=slug, owner=owner, protocol=protocol, status="published", kind=kind,
                                 criteria=[{"key": k, "question": f"Which {k}?"} for k in criteria],
                                 shown_per_task=shown, compare_with=compare_with, seed=seed)
    rng = np.random.default_rng(seed)
    syss = systems()
    keys = list(criteria) or ["overall"]
    for i in range(n_items):
        motion = kind == "motion_ranking"
        item = Item.objects.create(study=study, external_id=f"I{i}", text=f"a person does thing {i}",
                                   motion=None if motion else make_clip(seed=i))
        cands = [Candidate.objects.create(item=item, system=s, text="" if motion else f"{s.name} says {i}",
                                          motion=make_clip(seed=10 * i + j) if motion else None)
                 for j, s in enumerate(syss)]
        if merged and i == 0:
            cands[3].merged_into = cands[2]
            cands[3].save()
        visible = [c for c in cands if c.merged_into_id is None]
        for r in range(n_raters):
            rater = Rater.objects.get_or_create(provider="inhouse", external_id=f"{raters or slug}-r{r}")[0]
            a = Assignment.objects.get_or_create(study=study, rater=rater)[0]
            if protocol == "pairwise":
                pairs = list(itertools.combinations(visible, 2))
                show = list(pairs[(r + i) % len(pairs)])
                if r % 2:
                    show.reverse()
            elif protocol == "best_of_n":
                k = shown or 3
                start = (r + i) % len(visible)
                show = [visible[(start + j) % len(visible)] for j in range(k)]
            else:
                show = list(visible)
                rng.shuffle(show)
            answer = {key: _answer(protocol, show, rng, sign=-1 if key in flip else 1) for key in keys}
            first = answer[keys[0]]
            ranking = first if protocol == "ranking" else None
            Task.objects.create(assignment=a, item=item, position=i, shown_order=[c.id for c in show],
                                ranking=ranking, ranked_candidates=None if ranking is None else [show[k].id for k in ranking],
                                answer=answer, status="accepted")
    return study


def _answer(protocol, show, rng, sign=1):
    worth = np.array([sign * WORTH[c.system.name] for c in show])
    if protocol == "ranking":
        return [int(k) for k in np.argsort(-(worth + rng.gumbel(size=len(show))))]
    u = rng.random()
    if protocol == "pairwise":
        if u < 0.1:
            return {"verdict": "same", "pick": None}
        if u < 0.2:
            return {"verdict": "all_bad", "pick": None}
    elif u < 0.1:
        return {"verdict": "all_good", "pick": None}
    elif u < 0.2:
        return {"verdict": "all_bad", "pick": None}
    p = np.exp(worth) / np.exp(worth).sum()
    return {"verdict": "pick", "pick": int(rng.choice(len(show), p=p))}



def _page(rc, slug):
    html = rc.get(f"/results/{slug}/").content.decode()
    assert 'data-result-status="done"' in html
    return html


def _prefs(rc, slug):
    resp = rc.get(f"/results/{slug}/export/preferences.jsonl")
    assert resp.status_code == 200 and resp["Content-Type"].startswith("application/jsonl")
    return [json.loads(line) for line in resp.content.decode().splitlines()]


def _accepted(slug):
    return Task.objects.filter(assignment__study__slug=slug, status="accepted")


def test_pairwise_study_page_and_exports(rc, researcher):
    make(researcher, "pw", "pairwise", n_items=10, n_raters=8)
    html = _page(rc, "pw")
    assert 'data-protocol="pairwise"' in html and "Davidson 1970" in html
    assert "No accepted rankings yet" not in html and 'id="summary"' not in html
    assert "<strong>80</strong> accepted answers enter the results" in html
    worth_rows = re.findall(r'<tr data-system="([^"]+)">', html)
    assert worth_rows[0] == "P-good" and worth_rows[-1] == "P-worst" and len(worth_rows) == 4
    assert 'data-figure="protocol_worth"' in html and 'data-figure="protocol_shares"' in html
    assert "pairwise-matrix" in html and 'data-position="pairwise"' in html
    # every rater has a tau with the others' consensus in the raters table
    raters = html[html.index('id="raters"'):]
    assert "with the worths fitted without them" in raters
    assert len(re.findall(r'<td class="n">[+−-]?\d\.\d\d <span class="ci">\(\d+\)</span></td>', raters)) == 8
    svg = rc.get("/results/pw/figures/protocol_worth.svg")
    assert svg.status_code == 200 and b"<svg" in svg.content
    assert 'href="/results/pw/export/preferences.jsonl"' in html and 'href="/results/pw/export/answers.csv"' in html
    pairs = _prefs(rc, "pw")
    assert len(pairs) == _accepted("pw").count()           # one record per pairwise answer
    labels = {p["label"] for p in pairs}
    assert labels <= {"preferred", "tie", "both_bad"} and "preferred" in labels
    assert {p["derivation"] for p in pairs} == {"pairwise"}
    p = pairs[0]
    assert set(p) == {"study", "item", "motion", "chosen", "rejected", "chosen_system", "rejected_system", "label",
                      "derivation", "criterion", "rater", "task"}
    t = Task.objects.get(pk=p["task"])
    shown = [Candidate.objects.get(pk=c) for c in t.shown_order]
    a = t.answer["overall"]
    if a["verdict"] == "pick":
        assert p["chosen"] == shown[a["pick"]].text and p["rejected"] == shown[1 - a["pick"]].text
        assert p["chosen_system"] == shown[a["pick"]].system.name
    assert p["motion"].startswith("/clips/") and re.fullmatch(r"[0-9a-f]{16}", p["rater"])
    rows = list(csv.DictReader(io.StringIO(rc.get("/results/pw/export/answers.csv").content.decode())))
    assert len(rows) == 80 and {r["verdict"] for r in rows} <= {"pick", "same", "all_bad"}
    summary = json.loads(rc.get("/results/pw/export/protocol_summary.json").content)
    assert summary["protocol"] == "pairwise" and summary["by_criterion"]["overall"]["model"] == "davidson"
    # the ranking-only exports say why they are empty instead of failing
    assert rc.get("/results/pw/export/summary.csv").status_code == 409
    # the frozen snapshot carries the protocol and every answer
    snap = json.loads(rc.get("/results/pw/export/snapshot.json").content)["content"]
    assert snap["study"]["protocol"] == "pairwise" and snap["tasks"][0]["answer"]["overall"]["verdict"]


def test_best_of_n_study_page_and_pairs(rc, researcher):
    make(researcher, "bon", "best_of_n", shown=3, n_items=10, n_raters=8)
    html = _page(rc, "bon")
    assert 'data-protocol="best_of_n"' in html and "All good" in html and "All bad" in html
    assert re.findall(r'<tr data-system="([^"]+)">', html)[0] == "P-good"
    assert 'data-position="best_of_n"' in html
    pairs = _prefs(rc, "bon")
    expected = 0
    for t in _accepted("bon"):
        expected += 2 if t.answer["overall"]["verdict"] == "pick" else 3   # N − 1 picks, or all C(3, 2) pairs
    assert len(pairs) == expected
    assert {p["label"] for p in pairs} == {"preferred", "all_good", "all_bad"}
    summary = json.loads(rc.get("/results/bon/export/protocol_summary.json").content)["by_criterion"]["overall"]
    shares = {r["label"]: r["all_bad_share"] for r in summary["systems"]}
    assert all(0 <= v <= 1 for v in shares.values())


def test_ranking_pairs_per_task_and_hashed_raters(rc, researcher):
    make(researcher, "rk1", "ranking", n_items=5, n_raters=4, merged=True, raters="same")
    make(researcher, "rk2", "ranking", n_items=5, n_raters=4, raters="same")
    pairs = _prefs(rc, "rk1")
    per_task = {}
    for p in pairs:
        per_task[p["task"]] = per_task.get(p["task"], 0) + 1
        assert p["label"] == "preferred" and p["derivation"] == "ranking"
    for t in _accepted("rk1"):
        n = len(t.shown_order)
        assert per_task[t.id] == n * (n - 1) // 2     # I0 shows 3 (one merged), the others 4
    merged = [p for p in pairs if "=" in (p["chosen_system"] + p["rejected_system"])]
    assert merged and all("P-bad=P-worst" in (p["chosen_system"], p["rejected_system"]) for p in merged)
    # the same rater: one pseudonym within a study, another in the other study
    again = _prefs(rc, "rk1")
    assert [p["rater"] for p in again] == [p["rater"] for p in pairs]
    other = _prefs(rc, "rk2")
    rater_of = {t.id: t.assignment.rater_id for t in Task.objects.filter(assignment__study__slug__in=["rk1", "rk2"])}
    by_rater1 = {rater_of[p["task"]]: p["rater"] for p in pairs}
    by_rater2 = {rater_of[p["task"]]: p["rater"] for p in other}
    assert by_rater1.keys() == by_rater2.keys() and len(set(by_rater1.values())) == 4
    assert all(by_rater1[r] != by_rater2[r] for r in by_rater1)
    # a plain ranking study keeps its page: no protocol section
    html = _page(rc, "rk2")
    assert 'id="protocol"' not in html and 'id="summary"' in html
    assert rc.get("/results/rk2/export/protocol_summary.json").status_code == 409


def test_per_criterion_side_by_side_and_their_correlation(rc, researcher):
    make(researcher, "crit", "ranking", criteria=("text", "natural"), flip=("natural",), n_items=8, n_raters=6)
    html = _page(rc, "crit")
    assert 'id="criteria"' in html and "Which text?" in html and 'id="summary"' in html
    assert 'id="protocol"' not in html and "below are for the first question, “Which text?”" in html
    summary = json.loads(rc.get("/results/crit/export/protocol_summary.json").content)
    pair = summary["comparison"]["pairs"][0]
    assert pair["tau"] == pytest.approx(-1.0) and pair["tau_ci"][1] < 0
    pairs = _prefs(rc, "crit")
    assert {p["criterion"] for p in pairs} == {"text", "natural"}
    assert len(pairs) == 2 * 6 * _accepted("crit").count()


def test_pairwise_criteria(rc, researcher):
    make(researcher, "pwc", "pairwise", criteria=("text", "natural"), n_items=8, n_raters=8)
    summary = json.loads(rc.get("/results/pwc/export/protocol_summary.json").content)
    assert set(summary["by_criterion"]) == {"text", "natural"} and summary["comparison"]["pairs"][0]["n_systems"] == 4
    html = _page(rc, "pwc")
    assert html.count('class="protocol-criterion"') == 2 and 'id="criteria"' in html


def test_mixed_design_shows_agreement_on_both_studies(rc, researcher):
    ranking = make(researcher, "mix-rank", "ranking", n_items=8, n_raters=6)
    make(researcher, "mix-pair", "pairwise", n_items=8, n_raters=8, compare_with=ranking, seed=1)
    for slug, twin in (("mix-rank", "mix-pair"), ("mix-pair", "mix-rank")):
        html = _page(rc, slug)
        assert f'data-twin="{twin}"' in html and "8 shared" in html
        mixed = json.loads(rc.get(f"/results/{slug}/export/protocol_summary.json").content)["mixed"][0]
        assert mixed["pairs"][0]["n_systems"] == 4 and mixed["pairs"][0]["tau"] > 0
    # new answers in the twin change this study's results
    before = computing.load(ranking).fingerprint
    Task.objects.filter(assignment__study__slug="mix-pair").first().delete()
    assert computing.load(ranking).fingerprint != before


def test_motion_study_pairs_are_clips_for_a_prompt(rc, researcher):
    make(researcher, "mot", "pairwise", n_items=3, n_raters=2, kind="motion_ranking")
    p = _prefs(rc, "mot")[0]
    assert "prompt" in p and "motion" not in p and p["prompt"].startswith("a person does thing")
    assert p["chosen"].startswith("/clips/") and p["chosen"].endswith(".mclip") and p["chosen"] != p["rejected"]


def test_export_study_writes_the_protocol_files(tmp_path, researcher):
    from django.core.management import call_command

    make(researcher, "offline", "best_of_n", shown=2, n_items=4, n_raters=3)
    call_command("export_study", "offline", "--out", str(tmp_path), "--no-figures", stdout=io.StringIO())
    lines = (tmp_path / "preferences.jsonl").read_text().splitlines()
    assert len(lines) == 12 and all(json.loads(x)["derivation"] == "best_of_n" for x in lines)  # best of 2: one pair
    assert json.loads((tmp_path / "protocol_summary.json").read_text())["protocol"] == "best_of_n"
    assert (tmp_path / "answers.csv").read_text().count("\n") == 13


@pytest.mark.parametrize("protocol", ["pairwise", "best_of_n"])
def test_kendall_tau_against_a_metric_for_choice_protocols(rc, researcher, protocol):
    from backend.results.models import MetricScore

    study = make(researcher, f"met-{protocol}", protocol, shown=3, n_items=10, n_raters=8)
    # a metric that orders the systems as WORTH does (higher is better), per item and overall
    for item in study.items.all():
        for s in systems():
            MetricScore.objects.create(study=study, metric="good-metric", item=item, system=s, value=WORTH[s.name],
                                       higher_is_better=True)
    summary = json.loads(rc.get(f"/results/met-{protocol}/export/protocol_summary.json").content)
    row = summary["metrics"][0]
    assert row["metric"] == "good-metric" and row["system_n"] == 4 and row["system_tau"] == pytest.approx(1.0)
    assert row["item_tau_n"] == 10 and row["item_tau_mean"] > 0.3
    html = _page(rc, f"met-{protocol}")
    assert "good-metric" in html
    assert 'data-figure="metric_agreement"' in html and "share of comparisons won or of showings picked" in html


@pytest.mark.parametrize("protocol, criteria", [("pairwise", ()), ("best_of_n", ()), ("pairwise", ("a", "b")),
                                                ("ranking", ("a", "b"))])
def test_a_study_without_answers_says_so(rc, researcher, protocol, criteria):
    make(researcher, "empty", protocol, n_items=2, n_raters=0, criteria=criteria)
    html = _page(rc, "empty")
    assert "<strong>0</strong> accepted" in html
    if protocol != "ranking":
        assert 'data-message="protocol_not_fitted"' in html and "NaN" not in html
    assert _prefs(rc, "empty") == []
    assert rc.get("/results/empty/export/protocol_summary.json").status_code == 200


def test_only_ties_and_both_bad_cannot_order_the_systems(rc, researcher):
    study = make(researcher, "ties", "pairwise", n_items=3, n_raters=4)
    for t in Task.objects.filter(assignment__study=study):
        t.answer = {"overall": {"verdict": "same" if t.id % 2 else "all_bad", "pick": None}}
        t.save()
    html = _page(rc, "ties")
    assert 'data-message="protocol_not_fitted"' in html and 'data-figure="protocol_worth"' not in html
    labels = {p["label"] for p in _prefs(rc, "ties")}
    assert labels == {"tie", "both_bad"}
