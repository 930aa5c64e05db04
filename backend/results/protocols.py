"""Each study protocol's statistics from the loaded study (docs/results.md, "Protocols").

- pairwise: Davidson's Bradley–Terry with ties (aggregation/pairwise.py), the win / tie / both-bad matrix;
- best_of_n: Plackett–Luce top-1 (aggregation/best_of_n.py) and the all good / all bad shares per system;
- per-criterion (two or more criteria): every criterion's worths side by side and their rank correlation
  (aggregation/criteria.py), for every protocol, the ranking included;
- mixed designs (Study.compare_with, either direction): the rank correlation of system worths between the
  study and its protocol twin, systems matched by name and items by external id.

A ranking study with one criterion and no twin has none of these: its page is the ranking page as before.
Rows come from loading.load_study (accepted rating tasks on regular items); a task's answer to a criterion is
read with backend/raters/answers.answer_for.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from backend.raters import answers
from backend.studies.models import Study

from .aggregation import best_of_n as bn
from .aggregation import clean, criteria
from .aggregation import pairwise as pw
from .aggregation.data import RankingData
from .aggregation.metrics import metric_agreement
from .loading import StudyData, ranked_with_ties

CHOICE = (Study.Protocol.PAIRWISE, Study.Protocol.BEST_OF_N)


def is_choice(study) -> bool:
    return study.protocol in CHOICE


def needs_section(study) -> bool:
    return is_choice(study) or len(study.criteria or []) >= 2


def _answer(sd: StudyData, k: int, key: str):
    return answers.answer_for(SimpleNamespace(answer=sd.answers[k], ranking=None), key)


def _groups(sd: StudyData, cand) -> list[int]:
    return [s for s in sd.groups.get(cand, [sd.cand_sys.get(cand, -1)]) if s >= 0]


def ranking_data(sd: StudyData, key: str) -> RankingData:
    """One criterion's rankings (the first criterion's are sd.data itself)."""
    if key == answers.first_key(sd.study) and not is_choice(sd.study):
        return sd.data
    rows, ties, keep = [], [], []
    for k, shown in enumerate(sd.shown_ids):
        a = _answer(sd, k, key)
        if not isinstance(a, list):
            continue
        r, t = ranked_with_ties([shown[i] for i in a if 0 <= i < len(shown)], sd.groups, sd.cand_sys)
        rows.append(r)
        ties.append(t)
        keep.append(k)
    width = max([len(r) for r in rows] + [1])
    arr = np.full((len(rows), width), -1, dtype=np.int64)
    tie = np.zeros((len(rows), width), dtype=bool)
    for k, (r, t) in enumerate(zip(rows, ties)):
        arr[k, : len(r)], tie[k, : len(t)] = r, t
    return RankingData(rankings=arr, raters=sd.data.raters[keep], items=sd.data.items[keep], n_systems=sd.data.n_systems,
                       n_raters=sd.data.n_raters, n_items=sd.data.n_items, ties=tie if tie.any() else None)


def pairwise_data(sd: StudyData, key: str) -> pw.PairwiseData:
    """One row per system pair a task compared; a shown candidate standing for several systems (merged) splits
    the task's weight evenly over the pairs it implies."""
    recs = []
    code = {"same": "tie", "all_bad": "both_bad"}
    for k, shown in enumerate(sd.shown_ids):
        a = _answer(sd, k, key)
        if not isinstance(a, dict) or len(shown) != 2:
            continue
        left, right = _groups(sd, shown[0]), _groups(sd, shown[1])
        if not left or not right:
            continue
        verdict = a.get("verdict")
        outcome = ("left" if a.get("pick") == 0 else "right") if verdict == "pick" else code.get(verdict)
        if outcome is None:
            continue
        w = 1.0 / (len(left) * len(right))
        for s in left:
            for t in right:
                if s != t:
                    recs.append((s, t, outcome, int(sd.data.raters[k]), int(sd.data.items[k]), w))
    return pw.PairwiseData.from_records(recs, sd.data.n_systems)


def best_of_n_data(sd: StudyData, key: str) -> bn.BestOfNData:
    shown_col, verdict, pick, raters, items = [], [], [], [], []
    for k, shown in enumerate(sd.shown_ids):
        a = _answer(sd, k, key)
        if not isinstance(a, dict) or a.get("verdict") not in bn.VERDICTS:
            continue
        kept = [(i, _groups(sd, c)) for i, c in enumerate(shown)]
        kept = [(i, g) for i, g in kept if g]
        if len(kept) < 2:
            continue
        p = next((j for j, (i, _) in enumerate(kept) if i == a.get("pick")), -1) if a["verdict"] == "pick" else -1
        if a["verdict"] == "pick" and p < 0:
            continue
        shown_col.append([g for _, g in kept])
        verdict.append(bn.VERDICTS[a["verdict"]])
        pick.append(p)
        raters.append(int(sd.data.raters[k]))
        items.append(int(sd.data.items[k]))
    return bn.BestOfNData(shown=shown_col, verdict=verdict, pick=pick, raters=raters, items=items,
                          n_systems=sd.data.n_systems)


def worth_model(sd: StudyData, key: str) -> criteria.WorthModel:
    if sd.study.protocol == Study.Protocol.PAIRWISE:
        d = pairwise_data(sd, key)
        point, stat = pw.point_and_statistic(d, pw.fit(d) if d.m else None)
    elif sd.study.protocol == Study.Protocol.BEST_OF_N:
        d = best_of_n_data(sd, key)
        point, stat = bn.point_and_statistic(d, bn.fit(d) if d.m else None)
    else:
        return criteria.ranking_model(ranking_data(sd, key))
    return criteria.WorthModel(raters=d.raters, items=d.items, stat=stat, point=point)


def _per_item_scores(sd: StudyData, key: str) -> np.ndarray:
    """(n_items, n) the human per-item score, higher = better: the share of comparisons won (ties half) for
    pairwise, the share of showings picked for best of N; NaN where the system was not compared."""
    n_items, n = sd.data.n_items, sd.data.n_systems
    num, den = np.zeros((n_items, n)), np.zeros((n_items, n))
    if sd.study.protocol == Study.Protocol.PAIRWISE:
        d = pairwise_data(sd, key)
        for a, b, o, i, w in zip(d.left, d.right, d.outcome, d.items, d.weight):
            if o == pw.BOTH_BAD:
                continue
            for s, won in ((a, o == pw.LEFT), (b, o == pw.RIGHT)):
                den[i, s] += w
                num[i, s] += w * (1.0 if won else 0.5 if o == pw.TIE else 0.0)
    else:
        d = best_of_n_data(sd, key)
        inc, picked = d.incidence, d.picked
        for t, i in enumerate(d.items):
            den[i] += inc[t]
            num[i] += picked[t]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, np.nan)


def metric_rows(sd: StudyData, key: str, theta: np.ndarray) -> list[dict]:
    """Kendall τ between the human ordering and each automatic metric, as the ranking page's table."""
    if not sd.metrics:
        return []
    human_item = -_per_item_scores(sd, key)    # metric_agreement reads lower = better
    rows = []
    for mt in sd.metrics:
        ma = metric_agreement(mt["name"], human_item, -np.asarray(theta, float), np.asarray(mt["item"], float),
                              higher_is_better=mt.get("higher_is_better", True), metric_system=mt.get("system"))
        rows.append({"metric": ma.metric, "higher_is_better": ma.higher_is_better, "item_tau_mean": ma.item_tau_mean,
                     "item_tau_n": ma.item_tau_n, "item_tau_ci": list(ma.item_tau_ci), "system_tau": ma.system_tau,
                     "system_p": ma.system_p, "system_n": ma.system_n, "system_values": ma.metric_system_values})
    return rows


def _criterion_summary(sd: StudyData, key: str, labels, p: dict) -> dict:
    kw = {"n_boot": p["n_boot"], "scheme": p["scheme"], "seed": p["seed"], "level": p["level"]}
    if sd.study.protocol == Study.Protocol.PAIRWISE:
        return pw.summarise(pairwise_data(sd, key), labels, **kw)
    return bn.summarise(best_of_n_data(sd, key), labels, **kw)


def _twin_alignment(sd: StudyData, twin: StudyData, labels) -> tuple[criteria.WorthModel, list[int]]:
    """The twin's first-criterion worth model with its raters as new clusters and its items mapped onto this
    study's by external id (unmatched items: new clusters), and the index of each of our systems in its theta."""
    model = worth_model(twin, answers.first_key(twin.study))
    ours = {it.external_id: k for k, it in enumerate(sd.items) if it.external_id}
    extra: dict = {}
    item_map = []
    for it in twin.items:
        if it.external_id in ours:
            item_map.append(ours[it.external_id])
        else:
            item_map.append(extra.setdefault(it.id, len(sd.items) + len(extra)))
    item_map = np.asarray(item_map + [0], dtype=np.int64)
    model.items = item_map[np.asarray(model.items, dtype=np.int64)] if len(model.items) else model.items
    model.raters = np.asarray(model.raters, dtype=np.int64) + max(sd.data.n_raters, 1)
    names = {s.name: j for j, s in enumerate(twin.systems)}
    return model, [names.get(name, -1) for name in labels]


def payload(sd: StudyData, twin_data: list | None = None) -> dict | None:
    """The protocol section of the results payload (JSON-ready), or None for a plain ranking study."""
    study = sd.study
    twin_data = list(twin_data or [])
    if not needs_section(study) and not twin_data:
        return None
    p = sd.params
    labels = [s.name for s in sd.systems] or ["(no systems yet)"]
    crits = answers.criteria(study)
    keys = [c.key for c in crits]
    out = {"protocol": study.protocol, "protocol_label": study.get_protocol_display(), "choice": is_choice(study),
           "criteria": [{"key": c.key, "question": c.question} for c in crits], "by_criterion": {},
           "comparison": None, "mixed": [], "metrics": []}
    if is_choice(study):
        for key in keys:
            out["by_criterion"][key] = _criterion_summary(sd, key, labels, p)
        first = out["by_criterion"][keys[0]]
        theta = np.array([np.nan if r["theta"] is None else r["theta"] for r in first["systems"]], float)
        out["metrics"] = metric_rows(sd, keys[0], theta)
    boot = {"n_boot": p["n_boot"], "scheme": p["scheme"], "seed": p["seed"], "level": p["level"]}
    if len(keys) >= 2:
        models = {k: worth_model(sd, k) for k in keys}
        out["comparison"] = criteria.compare(models, {k: list(range(len(labels))) for k in keys}, labels, **boot)
    for twin in twin_data:
        ours = worth_model(sd, keys[0])
        theirs, align = _twin_alignment(sd, twin, labels)
        own_key, twin_key = f"{study.slug} ({study.protocol})", f"{twin.study.slug} ({twin.study.protocol})"
        cmp = criteria.compare({own_key: ours, twin_key: theirs},
                               {own_key: list(range(len(labels))), twin_key: align}, labels, **boot)
        shared = {it.external_id for it in sd.items} & {it.external_id for it in twin.items}
        out["mixed"].append({"study": twin.study.slug, "title": twin.study.title, "protocol": twin.study.protocol,
                             "protocol_label": twin.study.get_protocol_display(), "n_shared_items": len(shared),
                             "n_twin_rows": twin.n_accepted, **cmp})
    return clean(out)
