"""Re-run the analysis from a frozen study snapshot (the JSON export), without Django.

    import json
    from backend.results.aggregation import analyse
    from backend.results.aggregation.io import from_snapshot, verify_snapshot
    snap = json.load(open("snapshot.json"))
    assert verify_snapshot(snap)
    data, labels = from_snapshot(snap)
    result = analyse(data, labels=labels, seed=snap["content"]["study"]["seed"])

The rules match the results page: rating tasks with status "accepted" on regular items (no attention
check); attention-check distractor systems are left out; a candidate other candidates were merged into
(their "merged_into") puts all their systems in its place, tied.
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

from .data import RankingData

KIND_ORDER = {"ground_truth": 0, "builtin": 1, "imported": 2, "attention": 3}


def verify_snapshot(snap: dict) -> bool:
    body = json.dumps(snap["content"], sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    return hashlib.sha256(body).hexdigest() == snap.get("sha256")


def from_snapshot(snap: dict) -> tuple[RankingData, list[str]]:
    c = snap["content"]
    items = [it for it in c["items"] if not it.get("check_kind")]
    item_index = {it["external_id"]: k for k, it in enumerate(sorted(items, key=lambda x: x["id"]))}
    kinds = {s["name"]: s["kind"] for s in c["systems"]}
    used = {cd["system"] for cd in c["candidates"] if cd["item"] in item_index and kinds.get(cd["system"]) != "attention"}
    systems = sorted(used, key=lambda n: (KIND_ORDER.get(kinds.get(n), 9), n.lower()))
    sys_index = {n: k for k, n in enumerate(systems)}
    cand_sys = {cd["id"]: sys_index.get(cd["system"], -1) for cd in c["candidates"]}
    groups = {cid: [s] if s >= 0 else [] for cid, s in cand_sys.items()}
    for cd in c["candidates"]:
        into, s = cd.get("merged_into"), cand_sys[cd["id"]]
        if into is not None and into in groups and s >= 0 and s not in groups[into]:
            groups[into].append(s)
    groups = {cid: g[:1] + sorted(g[1:]) for cid, g in groups.items()}
    ties_rows = []
    raters = {a["rater"]: k for k, a in enumerate(c["assignments"])}
    rows, rr, ii, shown, secs = [], [], [], [], []
    for t in sorted(c["tasks"], key=lambda t: t["id"]):
        if t["purpose"] != "rating" or t["status"] != "accepted" or t["item"] not in item_index:
            continue
        ranked = t.get("ranked_candidates")
        if ranked is None and t.get("ranking") is not None:
            ranked = [t["shown_order"][i] for i in t["ranking"]]
        row, tie, seen = [], [], set()
        listed = {cand_sys.get(x, -1) for x in ranked or []}
        for x in ranked or []:
            own = cand_sys.get(x, -1)
            members = [s for s in groups.get(x, [own]) if s >= 0 and s not in seen and (s == own or s not in listed)]
            for k, s in enumerate(members):
                row.append(s)
                tie.append(k > 0)
                seen.add(s)
        rows.append(row)
        ties_rows.append(tie)
        shown.append([s for s in (cand_sys.get(x, -1) for x in t.get("shown_order") or []) if s >= 0])
        rr.append(raters[t["rater"]])
        ii.append(item_index[t["item"]])
        secs.append(np.nan if t.get("seconds") is None else t["seconds"])
    m = len(rows)
    arr = np.full((m, max([len(r) for r in rows] + [1])), -1, dtype=np.int64)
    ties = np.zeros(arr.shape, dtype=bool)
    for k, r in enumerate(rows):
        arr[k, : len(r)] = r
        ties[k, : len(r)] = ties_rows[k]
    sh = np.full((m, max([len(r) for r in shown] + [1])), -1, dtype=np.int64)
    for k, r in enumerate(shown):
        sh[k, : len(r)] = r
    data = RankingData(rankings=arr, raters=np.asarray(rr, dtype=np.int64), items=np.asarray(ii, dtype=np.int64),
                       n_systems=max(len(systems), 1), n_raters=len(raters), n_items=len(item_index), shown=sh,
                       seconds=np.asarray(secs, dtype=float), ties=ties if ties.any() else None)
    return data, systems
