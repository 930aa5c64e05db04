"""Reading legacy Amazon Mechanical Turk batch-result CSVs (MTurk closed on 30 September 2026).

Expected columns (names are MTurk's: `Input.*` were the HIT's variables, `Answer.*` the form fields):

required
  HITId, AssignmentId, WorkerId       MTurk identifiers (kept in the imported records)
  AssignmentStatus                    Submitted | Approved | Rejected  (Rejected work is imported as
                                      "rejected by researcher": excluded from results, counted)
  Input.item_id                       the item's external id in the study (created if missing)
  Input.system_1 … Input.system_N     the system whose candidate was shown at display position k (N >= 2)
  Answer.ranking                      the rater's comma list of display positions, most to least preferred,
                                      1-based ("3,1,2,6,5,4"); a shorter list is a partial ranking
    or Answer.rank_1 … Answer.rank_N  the rank (1 = best) the rater gave the candidate at position k
optional
  WorkTimeInSeconds                   time on the assignment (time per task in the results)
  AcceptTime, SubmitTime              MTurk timestamps ("Tue Mar 08 02:11:36 PST 2022") or ISO 8601
  Input.text                          the item's description or caption (for new items)
  Input.candidate_1 … Input.candidate_N  the candidate text shown at position k (for new candidates)
  RequesterFeedback                   kept as the status reason of rejected work

Column names for the item and the ranking can be changed (see the management command's options).
Errors are reported per row ("row 7 (AssignmentId 3XYZ…): Answer.ranking '1,1,2' lists 1 twice").
"""
from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta, timezone

STATUS_MAP = {"approved": "accepted", "submitted": "accepted", "rejected": "rejected_by_researcher"}
TZ = {"UTC": 0, "GMT": 0, "PST": -8, "PDT": -7, "MST": -7, "MDT": -6, "CST": -6, "CDT": -5, "EST": -5, "EDT": -4}


@dataclass
class BatchRow:
    line: int                 # 1-based data row number (header = row 0)
    hit_id: str
    assignment_id: str
    worker_id: str
    status: str               # our Task status
    mturk_status: str
    item_id: str
    systems: list             # system name at display position k
    candidates: list          # candidate text at display position k ("" when not given)
    ranking: list             # 0-based display positions, best first (may be partial)
    work_seconds: float | None = None
    accept_time: datetime | None = None
    submit_time: datetime | None = None
    item_text: str = ""
    feedback: str = ""


@dataclass
class ParseResult:
    rows: list = field(default_factory=list)
    errors: list = field(default_factory=list)        # "row N (...): message"
    file_errors: list = field(default_factory=list)   # problems with the file as a whole
    n_partial: int = 0

    @property
    def ok(self) -> bool:
        return not self.errors and not self.file_errors


def parse_time(value: str) -> datetime | None:
    """MTurk's 'Tue Mar 08 02:11:36 PST 2022' or ISO 8601; None for empty. Raises ValueError otherwise."""
    value = (value or "").strip()
    if not value:
        return None
    m = re.fullmatch(r"\w{3} (\w{3}) +(\d{1,2}) (\d{2}):(\d{2}):(\d{2}) (\w+) (\d{4})", value)
    if m:
        mon, day, hh, mm, ss, tz, year = m.groups()
        if tz not in TZ:
            raise ValueError(f"unknown time zone {tz!r}")
        naive = datetime.strptime(f"{mon} {day} {year} {hh}:{mm}:{ss}", "%b %d %Y %H:%M:%S")
        return naive.replace(tzinfo=timezone(timedelta(hours=TZ[tz])))
    dt = datetime.fromisoformat(value)
    return dt if dt.tzinfo else dt.replace(tzinfo=UTC)


def _numbered(header, prefix):
    """Columns prefix1..prefixN (contiguous from 1) -> list of names, plus any gap/extra problems."""
    nums = sorted(int(h[len(prefix):]) for h in header if h.startswith(prefix) and h[len(prefix):].isdigit())
    if not nums:
        return [], None
    if nums != list(range(1, len(nums) + 1)):
        return [], f"{prefix}N columns must run 1..N without gaps (found {', '.join(map(str, nums))})"
    return [f"{prefix}{k}" for k in nums], None


def parse_batch(text: str | bytes, item_column: str = "Input.item_id", ranking_column: str = "Answer.ranking",
                system_prefix: str = "Input.system_") -> ParseResult:
    if isinstance(text, bytes):
        text = text.decode("utf-8-sig")
    elif text.startswith("\ufeff"):
        text = text[1:]
    res = ParseResult()
    reader = csv.DictReader(io.StringIO(text))
    header = reader.fieldnames or []
    if not header:
        res.file_errors.append("the file is empty or has no header row")
        return res
    missing = [c for c in ("HITId", "AssignmentId", "WorkerId", "AssignmentStatus", item_column) if c not in header]
    sys_cols, err = _numbered(header, system_prefix)
    if err:
        res.file_errors.append(err)
    elif len(sys_cols) < 2:
        missing.append(f"{system_prefix}1 … {system_prefix}N (N >= 2)")
    rank_cols, err2 = _numbered(header, "Answer.rank_")
    if err2:
        res.file_errors.append(err2)
    if ranking_column not in header and not rank_cols:
        missing.append(f"{ranking_column} (or Answer.rank_1 … Answer.rank_N)")
    if missing:
        res.file_errors.append("missing columns: " + "; ".join(missing))
    if res.file_errors:
        return res
    cand_cols = [f"Input.candidate_{k}" for k in range(1, len(sys_cols) + 1)]
    seen_assign: dict = {}
    seen_pair: dict = {}
    for line, rec in enumerate(reader, start=1):
        rec = {k: (v or "").strip() for k, v in rec.items() if k is not None}
        aid = rec.get("AssignmentId", "")
        where = f"row {line}" + (f" (AssignmentId {aid})" if aid else "")
        problems = []
        for col in ("HITId", "AssignmentId", "WorkerId", item_column):
            if not rec.get(col):
                problems.append(f"{col} is empty")
        mstatus = rec.get("AssignmentStatus", "")
        if mstatus.lower() not in STATUS_MAP:
            problems.append(f"AssignmentStatus {mstatus!r} is not one of Submitted, Approved, Rejected")
        systems = [rec.get(c, "") for c in sys_cols]
        # Trailing empty system columns: fewer candidates shown in this HIT.
        while systems and not systems[-1]:
            systems.pop()
        n = len(systems)
        if any(not s for s in systems):
            problems.append(f"{system_prefix}{systems.index('') + 1} is empty")
        elif len(set(systems)) != n:
            dup = next(s for s in systems if systems.count(s) > 1)
            problems.append(f"system {dup!r} is shown twice")
        if n < 2:
            problems.append("fewer than two candidates shown")
        ranking = []
        raw = rec.get(ranking_column, "") if ranking_column in rec else ""
        if raw:
            parts = [p for p in re.split(r"[,;\s]+", raw) if p]
            bad = [p for p in parts if not p.isdigit()]
            if bad:
                problems.append(f"{ranking_column} {raw!r}: {bad[0]!r} is not a position number")
            else:
                nums = [int(p) for p in parts]
                dup = sorted({x for x in nums if nums.count(x) > 1})
                out = [x for x in nums if not 1 <= x <= n]
                if dup:
                    problems.append(f"{ranking_column} {raw!r} lists {', '.join(map(str, dup))} twice")
                elif out:
                    problems.append(f"{ranking_column} {raw!r} refers to position {out[0]} but only {n} candidates were shown")
                else:
                    ranking = [x - 1 for x in nums]
        elif rank_cols:
            vals = [rec.get(c, "") for c in rank_cols[:n]]
            given = [(k, v) for k, v in enumerate(vals) if v]
            if not given:
                problems.append("no answer: Answer.rank_1 … are all empty")
            elif any(not v.isdigit() for _, v in given):
                problems.append(f"Answer.rank_k values must be whole numbers (got {', '.join(v for _, v in given)})")
            else:
                ranks = [int(v) for _, v in given]
                if len(set(ranks)) != len(ranks):
                    problems.append(f"Answer.rank_k gives rank {next(r for r in ranks if ranks.count(r) > 1)} twice")
                elif min(ranks) < 1 or max(ranks) > n:
                    problems.append(f"Answer.rank_k values must be between 1 and {n}")
                else:
                    ranking = [k for k, _ in sorted(given, key=lambda kv: int(kv[1]))]
        else:
            problems.append(f"{ranking_column} is empty")
        if ranking and len(ranking) < 2:
            problems.append("the ranking lists fewer than two candidates")
        work = None
        if rec.get("WorkTimeInSeconds"):
            try:
                work = float(rec["WorkTimeInSeconds"])
                if work < 0:
                    raise ValueError
            except ValueError:
                problems.append(f"WorkTimeInSeconds {rec['WorkTimeInSeconds']!r} is not a number of seconds")
        times = {}
        for col in ("AcceptTime", "SubmitTime"):
            try:
                times[col] = parse_time(rec.get(col, ""))
            except ValueError:
                problems.append(f"{col} {rec.get(col)!r} is not a time MTurk writes (e.g. 'Tue Mar 08 02:11:36 PST 2022')")
                times[col] = None
        if aid and aid in seen_assign:
            problems.append(f"AssignmentId appears again (first in row {seen_assign[aid]})")
        key = (rec.get("WorkerId"), rec.get(item_column))
        if all(key) and key in seen_pair:
            problems.append(f"worker {key[0]} already ranked item {key[1]!r} in row {seen_pair[key]}")
        if problems:
            res.errors.append(f"{where}: " + "; ".join(problems))
            continue
        seen_assign[aid] = line
        seen_pair[key] = line
        if len(ranking) < n:
            res.n_partial += 1
        res.rows.append(BatchRow(
            line=line, hit_id=rec["HITId"], assignment_id=aid, worker_id=rec["WorkerId"],
            status=STATUS_MAP[mstatus.lower()], mturk_status=mstatus, item_id=rec[item_column], systems=systems,
            candidates=[rec.get(c, "") for c in cand_cols[:n]], ranking=ranking, work_seconds=work,
            accept_time=times["AcceptTime"], submit_time=times["SubmitTime"], item_text=rec.get("Input.text", ""),
            feedback=rec.get("RequesterFeedback", "")))
    if not res.rows and not res.errors:
        res.file_errors.append("the file has a header but no rows")
    return res
