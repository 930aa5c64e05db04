"""Exports: raw rankings (CSV/JSON), per-system summary (CSV/JSON), paper tables in both styles
(CSV/LaTeX) and the frozen, hashed study snapshot (JSON)."""
from __future__ import annotations

import csv
import hashlib
import io
import json

from django.utils import timezone

from backend.raters.models import Assignment, Task
from backend.studies.models import Candidate, Item

from .aggregation.summary import VERSION
from .figures import ordinal
from .loading import system_order

SNAPSHOT_FORMAT = "motioneval-study-snapshot"


def _iso(dt):
    return dt.isoformat() if dt else None


def _cell(v):
    """A record's value as a CSV cell: lists joined by "|", booleans as 1/0."""
    if isinstance(v, list):
        return "|".join("" if x is None else str(x) for x in v)
    if isinstance(v, bool):
        return "1" if v else "0"
    return v


def _csv(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else v for v in r])
    return buf.getvalue()


def _fmt(v, digits=3):
    return None if v is None else round(float(v), digits)


# ------------------------------------------------------------------ raw rankings (one row per task)
RANKING_FIELDS = ["task_id", "assignment_id", "rater", "rater_provider", "rater_external_id", "item", "item_check_kind",
                  "purpose", "position", "shift", "shown_candidates", "shown_systems", "ranking_display_indices",
                  "ranked_candidates", "ranked_systems", "merged", "first_served_at", "submitted_at", "seconds",
                  "status", "status_reason", "assignment_review", "in_results"]
# "merged": the shown candidates that stand for several systems (identical candidates merged, shown once), as
# "<candidate id>:<its system>=<system>=…"; its place in the ranking is shared by those systems (a tie), and
# ranked_systems names them the same way ("A|B=C|D").


def merged_systems(cands) -> dict[int, list[str]]:
    """{shown candidate id: [its system, then the systems of the candidates merged into it]} for the
    candidates that stand for more than one system."""
    out: dict[int, list[str]] = {}
    for c in cands.values():
        if c.merged_into_id is not None and c.merged_into_id in cands:
            out.setdefault(c.merged_into_id, [cands[c.merged_into_id].system.name]).append(c.system.name)
    return {k: v[:1] + sorted(v[1:]) for k, v in out.items()}


def ranking_records(study) -> list[dict]:
    cand = {c.id: c for c in Candidate.objects.filter(item__study=study).select_related("system")}
    merged = merged_systems(cand)
    tasks = (Task.objects.filter(assignment__study=study).select_related("assignment__rater", "item")
             .order_by("assignment_id", "position", "id"))
    out = []
    for t in tasks:
        a = t.assignment
        ranked = t.ranked_candidates
        if ranked is None and t.ranking is not None and t.shown_order:
            ranked = [t.shown_order[i] for i in t.ranking if 0 <= i < len(t.shown_order)]
        in_results = t.status == Task.Status.ACCEPTED and t.purpose == Task.Purpose.RATING and not t.item.check_kind
        out.append({
            "task_id": t.id, "assignment_id": a.id, "rater": f"{a.rater.provider}:{a.rater.external_id}",
            "rater_provider": a.rater.provider, "rater_external_id": a.rater.external_id,
            "item": t.item.external_id, "item_check_kind": t.item.check_kind, "purpose": t.purpose,
            "position": t.position, "shift": t.shift, "shown_candidates": list(t.shown_order or []),
            "shown_systems": [cand[c].system.name if c in cand else None for c in (t.shown_order or [])],
            "ranking_display_indices": t.ranking, "ranked_candidates": ranked,
            "ranked_systems": None if ranked is None else ["=".join(merged[c]) if c in merged else
                                                           cand[c].system.name if c in cand else None for c in ranked],
            "merged": [f"{c}:{'='.join(merged[c])}" for c in (t.shown_order or []) if c in merged],
            "first_served_at": _iso(t.first_served_at), "submitted_at": _iso(t.submitted_at),
            "seconds": t.seconds_taken, "status": t.status, "status_reason": t.status_reason,
            "assignment_review": a.review, "in_results": in_results,
        })
    return out


def rankings_csv(study) -> str:
    recs = ranking_records(study)
    return _csv(RANKING_FIELDS, ([_cell(r[f]) for f in RANKING_FIELDS] for r in recs))


def rankings_json(study) -> str:
    return json.dumps({"study": study.slug, "fields": RANKING_FIELDS,
                       "notes": "ranking_display_indices are 0-based positions in shown_candidates, best first; "
                                "merged lists the shown candidates that stand for several systems "
                                "(<candidate id>:<system>=<system>…), whose place those systems share",
                       "tasks": ranking_records(study)}, indent=1)


# ------------------------------------------------------------------ per-system summary
SUMMARY_FIELDS = ["system", "kind", "n_rankings", "first_share", "mean_rank", "mean_rank_lo", "mean_rank_hi",
                  "borda", "borda_lo", "borda_hi", "borda_mean", "borda_mean_lo", "borda_mean_hi",
                  "pl_log_worth", "pl_log_worth_lo", "pl_log_worth_hi", "p_first", "p_first_lo", "p_first_hi"]


def summary_records(payload) -> list[dict]:
    meta = payload.get("systems_meta") or [{"name": n, "kind": ""} for n in payload["labels"]]
    out = []
    for row in payload.get("summary") or []:
        j = row["system"]

        def ci(k, row=row):
            v = row.get(k + "_ci") or [None, None]
            return _fmt(v[0], 4), _fmt(v[1], 4)

        rec = {"system": meta[j]["name"], "kind": meta[j].get("kind", ""), "n_rankings": row["n_rankings"],
               "first_share": _fmt(row.get("first_share"), 4), "mean_rank": _fmt(row.get("mean_rank"), 4)}
        rec["mean_rank_lo"], rec["mean_rank_hi"] = ci("mean_rank")
        rec["borda"] = _fmt(row.get("borda"), 2)
        rec["borda_lo"], rec["borda_hi"] = ci("borda")
        rec["borda_mean"] = _fmt(row.get("borda_mean"), 4)
        rec["borda_mean_lo"], rec["borda_mean_hi"] = ci("borda_mean")
        rec["pl_log_worth"] = _fmt(row.get("theta"), 4)
        rec["pl_log_worth_lo"], rec["pl_log_worth_hi"] = ci("theta")
        rec["p_first"] = _fmt(row.get("p_first"), 4)
        rec["p_first_lo"], rec["p_first_hi"] = ci("p_first")
        out.append(rec)
    return out


def summary_csv(payload) -> str:
    return _csv(SUMMARY_FIELDS, ([r[f] for f in SUMMARY_FIELDS] for r in summary_records(payload)))


def summary_json(payload) -> str:
    b = payload.get("bootstrap") or {}
    return json.dumps({
        "n_rankings": payload["n_rankings"], "bootstrap": b,
        "notes": {"mean_rank": "1 = best; position within the list for partial lists; the mid-rank for systems tied "
                               "by a merged candidate",
                  "borda": "sum over rankings of the number of listed systems ranked below (1/2 per tied system)",
                  "first_share": "share of rankings placing the system first; tied systems share the tie's best "
                                 "place",
                  "pl_log_worth": "centred Plackett-Luce log-worth (sum 0 over fitted systems)",
                  "p_first": "softmax of the log-worths = P(ranked first) under the PL model",
                  "ci": f"{round(b.get('level', 0.95) * 100)}% cluster bootstrap ({b.get('scheme')}, {b.get('n_boot')} resamples)"},
        "systems": summary_records(payload), "friedman": payload.get("friedman"), "wilcoxon": payload.get("wilcoxon"),
        "kendall_w": {k: v for k, v in (payload.get("kendall_w") or {}).items() if k not in ("per_item", "raters_per_item")},
        "pl": payload.get("pl"), "messages": payload.get("messages"),
    }, indent=1)


# ------------------------------------------------------------------ paper tables
def tex_escape(s: str) -> str:
    rep = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
           "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}
    return "".join(rep.get(c, c) for c in str(s))


def _order(payload):
    ranked = payload.get("ranked_systems") or []
    mr = {r["system"]: r.get("mean_rank") for r in payload.get("summary") or []}
    return sorted(ranked, key=lambda j: (mr.get(j) if mr.get(j) is not None else 1e9, j))


def _pct(v, d=1):
    return "" if v is None else f"{100 * v:.{d}f}"


def paper_histogram(payload) -> tuple[list[str], list[list]]:
    """T2M/TM2T style: share (%) of rankings placing each system at each rank, plus mean rank [CI]."""
    k = len(payload.get("ranked_systems") or [])
    header = ["system"] + [ordinal(i + 1) for i in range(k)] + ["mean_rank", "mean_rank_lo", "mean_rank_hi", "n_rankings"]
    rows = []
    rowmap = {r["system"]: r for r in payload.get("summary") or []}
    for j in _order(payload):
        share = payload["histogram"]["share"][j]
        r = rowmap[j]
        lo, hi = r.get("mean_rank_ci") or [None, None]
        rows.append([payload["labels"][j]] + [_pct(share[i]) for i in range(k)] +
                    [_fmt(r.get("mean_rank"), 2), _fmt(lo, 2), _fmt(hi, 2), r["n_rankings"]])
    return header, rows


def paper_pairwise(payload) -> tuple[list[str], list[list]]:
    """MDM style: % of rankings preferring the row system over the column system, with CIs."""
    order = _order(payload)
    names = [payload["labels"][j] for j in order]
    header = ["system"] + [f"vs {n}" for n in names] + [f"vs {n} CI" for n in names]
    win = payload.get("win") or {}
    rows = []
    for a in order:
        cells, cis = [], []
        for b in order:
            if a == b:
                cells.append("")
                cis.append("")
                continue
            cells.append(_pct(win["rate"][a][b]))
            lo, hi = win["ci_lo"][a][b], win["ci_hi"][a][b]
            cis.append("" if lo is None or hi is None else f"{_pct(lo)}-{_pct(hi)}")
        rows.append([payload["labels"][a]] + cells + cis)
    return header, rows


def paper_csv(payload, style: str) -> str:
    header, rows = (paper_histogram if style == "histogram" else paper_pairwise)(payload)
    return _csv(header, rows)


def _w_note(payload):
    kw = payload.get("kendall_w") or {}
    w = kw.get("overall")
    return f"Kendall's W = {w:.2f} over {kw.get('n_rankings')} complete rankings" if w is not None else "Kendall's W not defined"


def paper_latex(payload, style: str) -> str:
    b = payload.get("bootstrap") or {}
    level = round(b.get("level", 0.95) * 100)
    order = _order(payload)
    lines = []
    if style == "histogram":
        k = len(payload.get("ranked_systems") or [])
        rowmap = {r["system"]: r for r in payload.get("summary") or []}
        lines.append(f"% Rank histogram: share (%) of {payload['n_rankings']} accepted rankings placing each system at each rank;")
        lines.append(f"% mean rank (1 = best) with {level}% cluster-bootstrap CI over raters and items ({b.get('n_boot')} resamples); {_w_note(payload)}.")
        lines.append("% Needs \\usepackage{booktabs}.")
        lines.append("\\begin{tabular}{l" + "r" * k + "l}")
        lines.append("\\toprule")
        lines.append("System & " + " & ".join(ordinal(i + 1) for i in range(k)) + " & Mean rank \\\\")
        lines.append("\\midrule")
        for j in order:
            share = payload["histogram"]["share"][j]
            r = rowmap[j]
            lo, hi = r.get("mean_rank_ci") or [None, None]
            mr = "--" if r.get("mean_rank") is None else f"{r['mean_rank']:.2f}"
            if lo is not None and hi is not None:
                mr += f"\\,{{\\scriptsize[{lo:.2f}, {hi:.2f}]}}"
            lines.append(tex_escape(payload["labels"][j]) + " & " + " & ".join(_pct(share[i]) or "--" for i in range(k)) + f" & {mr} \\\\")
    else:
        win = payload.get("win") or {}
        names = [tex_escape(payload["labels"][j]) for j in order]
        lines.append(f"% Pairwise preference: % of the {payload['n_rankings']} accepted rankings that rank the row system above the")
        lines.append(f"% column system, with {level}% cluster-bootstrap CI over raters and items ({b.get('n_boot')} resamples); {_w_note(payload)}.")
        lines.append("% Needs \\usepackage{booktabs}.")
        lines.append("\\begin{tabular}{l" + "c" * len(order) + "}")
        lines.append("\\toprule")
        lines.append("Preferred over $\\rightarrow$ & " + " & ".join(names) + " \\\\")
        lines.append("\\midrule")
        for a, name in zip(order, names):
            cells = []
            for b_ in order:
                if a == b_:
                    cells.append("--")
                    continue
                v = win["rate"][a][b_]
                lo, hi = win["ci_lo"][a][b_], win["ci_hi"][a][b_]
                c = "n/a" if v is None else _pct(v)
                if v is not None and lo is not None and hi is not None:
                    c += f"\\,{{\\scriptsize[{_pct(lo, 0)}, {_pct(hi, 0)}]}}"
                cells.append(c)
            lines.append(name + " & " + " & ".join(cells) + " \\\\")
    lines.append("\\bottomrule")
    lines.append("\\end{tabular}")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ frozen snapshot
def canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode("utf-8")


def content_hash(content) -> str:
    return hashlib.sha256(canonical(content)).hexdigest()


STUDY_FIELDS = ["slug", "title", "kind", "status", "instructions", "consent_text", "candidates_per_item",
                "ratings_per_item", "items_per_assignment", "min_seconds", "require_full_playback",
                "assignment_timeout_minutes", "requires_qualification", "quiz_size", "quiz_pass_fraction",
                "qualify_min_approval_rate", "qualify_min_approved_tasks", "attention_check_rate", "max_failed_checks",
                "provider", "seed", "realise_model_captions", "protocol", "shown_per_task", "criteria"]


def _clip(c):
    if c is None:
        return None
    return {"uid": str(c.uid), "sha256": c.sha256, "n_frames": c.n_frames, "n_joints": c.n_joints, "fps": c.fps,
            "skeleton": c.skeleton, "source": c.source}


def snapshot(study, params: dict | None = None) -> dict:
    """Everything needed to re-run the analysis, with raters pseudonymised (r0001, ...). `sha256` is the
    SHA-256 of `content` serialised as canonical JSON (sorted keys, no spaces, UTF-8)."""
    items = list(Item.objects.filter(study=study).select_related("motion", "check_source").order_by("id"))
    cands = list(Candidate.objects.filter(item__study=study).select_related("system", "motion", "item").order_by("id"))
    systems = system_order({c.system for c in cands})
    assignments = list(Assignment.objects.filter(study=study).select_related("rater").order_by("id"))
    pseudo = {a.id: f"r{k + 1:04d}" for k, a in enumerate(assignments)}
    tasks = Task.objects.filter(assignment__study=study).select_related("item").order_by("assignment_id", "position", "id")
    content = {
        "study": {**{f: getattr(study, f) for f in STUDY_FIELDS},
                  "created_at": _iso(study.created_at), "published_at": _iso(study.published_at),
                  "closed_at": _iso(study.closed_at),
                  "compare_with": study.compare_with.slug if study.compare_with_id else None},
        "systems": [{"id": s.id, "name": s.name, "kind": s.kind, "generator": s.generator, "checkpoint": s.checkpoint,
                     "decoding": s.decoding, "description": s.description} for s in systems],
        "items": [{"id": it.id, "external_id": it.external_id, "text": it.text, "is_gold": it.is_gold,
                   "check_kind": it.check_kind, "check_source": it.check_source.external_id if it.check_source else None,
                   "motion": _clip(it.motion)} for it in items],
        "candidates": [{"id": c.id, "item": c.item.external_id, "system": c.system.name, "text": c.text,
                        "raw_text": c.raw_text, "motion": _clip(c.motion), "merged_into": c.merged_into_id}
                       for c in cands],
        "assignments": [{"rater": pseudo[a.id], "provider": a.rater.provider, "status": a.status, "review": a.review}
                        for a in assignments],
        "tasks": [{"id": t.id, "rater": pseudo[t.assignment_id], "item": t.item.external_id, "purpose": t.purpose,
                   "position": t.position, "shift": t.shift, "shown_order": t.shown_order, "ranking": t.ranking,
                   "ranked_candidates": t.ranked_candidates, "answer": t.answer, "status": t.status,
                   "seconds": t.seconds_taken}
                  for t in tasks],
        "analysis": {"aggregation_version": VERSION, "params": params or {}},
    }
    return {"format": SNAPSHOT_FORMAT, "format_version": 1, "exported_at": _iso(timezone.now()),
            "hash_of": "sha256 of `content` as canonical JSON (sorted keys, separators ',' ':', UTF-8)",
            "sha256": content_hash(content), "content": content}


def candidates_csv(study) -> str:
    """Every candidate: what raters saw (text) and, for a model caption realised at generation
    (study.realise_model_captions), the model's own words (raw_text; blank when the text is the model's own)."""
    cands = Candidate.objects.filter(item__study=study).select_related("system", "item", "motion").order_by("id")
    return _csv(["candidate", "item", "system", "text", "raw_text", "motion_sha256", "merged_into"],
                ([c.id, c.item.external_id, c.system.name, c.text, c.raw_text, c.motion.sha256 if c.motion else "",
                  c.merged_into_id or ""] for c in cands))


def snapshot_json(study, params=None) -> str:
    return json.dumps(snapshot(study, params), indent=1, ensure_ascii=False)


# ------------------------------------------------------------------ each protocol's answers, and preference pairs
ANSWER_FIELDS = ["task_id", "rater", "item", "protocol", "criterion", "shown_candidates", "shown_systems", "verdict",
                 "pick", "picked_systems", "ranking_display_indices", "ranked_systems", "status", "in_results"]


def _in_results(t) -> bool:
    return t.status == Task.Status.ACCEPTED and t.purpose == Task.Purpose.RATING and not t.item.check_kind


def _system_names(cand, merged, c) -> str | None:
    """A shown candidate's system, or all of them joined by "=" when it stands for several (merged)."""
    if c in merged:
        return "=".join(merged[c])
    return cand[c].system.name if c in cand else None


def answer_records(study) -> list[dict]:
    """One row per task and criterion, for every protocol: what was shown and what was answered."""
    from backend.raters import answers

    cand = {c.id: c for c in Candidate.objects.filter(item__study=study).select_related("system")}
    merged = merged_systems(cand)
    keys = [c.key for c in answers.criteria(study)]
    tasks = (Task.objects.filter(assignment__study=study, purpose=Task.Purpose.RATING)
             .select_related("assignment__rater", "item").order_by("assignment_id", "position", "id"))
    out = []
    for t in tasks:
        shown = list(t.shown_order or [])
        for key in keys:
            a = answers.answer_for(t, key)
            rec = {"task_id": t.id, "rater": f"{t.assignment.rater.provider}:{t.assignment.rater.external_id}",
                   "item": t.item.external_id, "protocol": study.protocol, "criterion": key,
                   "shown_candidates": shown, "shown_systems": [_system_names(cand, merged, c) for c in shown],
                   "verdict": None, "pick": None, "picked_systems": None, "ranking_display_indices": None,
                   "ranked_systems": None, "status": t.status, "in_results": _in_results(t)}
            if isinstance(a, list):
                rec["ranking_display_indices"] = a
                rec["ranked_systems"] = [_system_names(cand, merged, shown[k]) for k in a if 0 <= k < len(shown)]
            elif isinstance(a, dict):
                rec["verdict"], rec["pick"] = a.get("verdict"), a.get("pick")
                if isinstance(rec["pick"], int) and 0 <= rec["pick"] < len(shown):
                    rec["picked_systems"] = _system_names(cand, merged, shown[rec["pick"]])
            out.append(rec)
    return out


def answers_csv(study) -> str:
    return _csv(ANSWER_FIELDS, ([_cell(r[f]) for f in ANSWER_FIELDS] for r in answer_records(study)))


def answers_json(study) -> str:
    return json.dumps({"study": study.slug, "protocol": study.protocol, "fields": ANSWER_FIELDS,
                       "notes": "one row per task and criterion; a ranking lists display indices (0-based positions in "
                                "shown_candidates) best first; a choice answer is a verdict (pick, same = about the "
                                "same, all_good, all_bad = all bad / both bad) with the picked display index",
                       "answers": answer_records(study)}, indent=1)


def rater_pseudonym(study, rater_id) -> str:
    """A rater's id in the preference export: SHA-256 of the study's secret and the rater id, 16 hex digits.
    The secret is derived from the server's SECRET_KEY and the study, so one rater reads the same within a
    study and differently across studies, and nobody without the key can link the two."""
    from django.conf import settings

    secret = hashlib.sha256(f"motioneval-preferences:{settings.SECRET_KEY}:{study.pk}:{study.slug}".encode()).hexdigest()
    return hashlib.sha256(f"{secret}:{rater_id}".encode()).hexdigest()[:16]


def _clip_ref(clip) -> str | None:
    from django.urls import reverse

    return None if clip is None else reverse("clips:clip", kwargs={"uid": clip.uid})


def preference_records(study) -> list[dict]:
    """The (prompt or motion, chosen, rejected) pairs of every answer in the results (aggregation/preferences.py
    says which pairs each protocol implies). A caption study gives the motion (its clip URL) and caption texts;
    a motion study gives the description as the prompt and the motions' clip URLs."""
    from backend.raters import answers

    from .aggregation.preferences import distinct_outputs, implied_pairs

    cand = {c.id: c for c in Candidate.objects.filter(item__study=study).select_related("system", "motion")}
    merged = merged_systems(cand)
    root = {cid: (c.merged_into_id if c.merged_into_id in cand else cid) for cid, c in cand.items()}
    captions = study.kind == study.Kind.CAPTION_RANKING
    keys = [c.key for c in answers.criteria(study)]
    tasks = (Task.objects.filter(assignment__study=study, purpose=Task.Purpose.RATING, status=Task.Status.ACCEPTED,
                                 item__check_kind="").select_related("item__motion", "assignment")
             .order_by("assignment_id", "position", "id"))

    def content(c):
        return cand[c].text if captions else _clip_ref(cand[c].motion)

    out = []
    for t in tasks:
        shown = [c for c in (t.shown_order or []) if c in cand]
        if len(shown) != len(t.shown_order or []):
            continue
        context = {"motion": _clip_ref(t.item.motion)} if captions else {"prompt": t.item.text}
        rater = rater_pseudonym(study, t.assignment.rater_id)
        for key in keys:
            a = answers.answer_for(t, key)
            if a is None:
                continue
            for chosen, rejected, label in distinct_outputs(implied_pairs(study.protocol, shown, a), root):
                out.append({"study": study.slug, "item": t.item.external_id, **context,
                            "chosen": content(chosen), "rejected": content(rejected),
                            "chosen_system": _system_names(cand, merged, chosen),
                            "rejected_system": _system_names(cand, merged, rejected),
                            "label": label, "derivation": study.protocol, "criterion": key, "rater": rater,
                            "task": t.id})
    return out


def preferences_jsonl(study) -> str:
    return "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in preference_records(study))


def protocol_summary_json(payload) -> str:
    """Each protocol's statistics (worths with intervals, shares, criteria and mixed-design agreement)."""
    return json.dumps(payload.get("protocol_results") or {}, indent=1, ensure_ascii=False)
