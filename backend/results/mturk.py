"""Reading legacy Amazon Mechanical Turk batch-result CSVs (MTurk closed on 30 September 2026).

Expected columns (names are MTurk's: `Input.*` were the HIT's variables, `Answer.*` the form fields):

required
  HITId, AssignmentId, WorkerId       MTurk identifiers (kept in the imported records)
  AssignmentStatus                    Submitted | Approved | Rejected  (Rejected work is imported as
                                      "rejected by researcher": excluded from results, counted)
  Input.item_id                       the item's external id in the study (created if missing)
  Input.system_1 … Input.system_N     the system whose candidate was shown at display position k (N >= 2)
  Answer.ranking                      the rater's list of display positions, most to least preferred
                                      ("3,1,2,6,5,4"; commas, semicolons or spaces, as the rater widget
                                      accepts); a shorter list is a partial ranking. Positions are 1-based or
                                      0-based (the paper's own example "2,1,3,4,5,0"): the base is detected
                                      per file (a 0 anywhere: 0-based; position N anywhere: 1-based; a file
                                      with both is refused) unless `positions=0|1` says it; never mixed
    or Answer.rank_1 … Answer.rank_N  the rank (1 = best) the rater gave the candidate at position k
optional
  WorkTimeInSeconds                   time on the assignment (time per task in the results; the study's
                                      min_seconds rule applies to it, see backend/results/importing.py)
  AssignmentDurationInSeconds         the HIT's time limit: a longer WorkTimeInSeconds is refused
  AcceptTime, SubmitTime              MTurk timestamps ("Tue Mar 08 02:11:36 PST 2022") or ISO 8601
  Input.text                          the item's description or caption (for new items)
  Input.candidate_1 … Input.candidate_N  the candidate text shown at position k (for new candidates)
  RequesterFeedback                   kept as the status reason of rejected work
  every other non-empty column        (HITTypeId, Title, ApprovalTime, RejectionTime, Answer.comments,
                                      Input.video_url, …) is kept with the task (events.mturk.columns) and
                                      listed in the import summary, so nothing is dropped without notice

Column names for the item and the ranking can be changed (see the management command's options).
Errors are reported per row ("row 7 (AssignmentId 3XYZ…): Answer.ranking '1,1,2' lists 1 twice").
"""
from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta, timezone

from backend.raters.ranking import tokens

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
    time_limit: float | None = None  # AssignmentDurationInSeconds
    columns: dict = field(default_factory=dict)  # the other non-empty columns, kept with the task


@dataclass
class ParseResult:
    rows: list = field(default_factory=list)
    errors: list = field(default_factory=list)        # "row N (...): message"
    file_errors: list = field(default_factory=list)   # problems with the file as a whole
    n_partial: int = 0
    positions: int | None = None  # 0 or 1: the base of Answer.ranking's position numbers
    positions_reason: str = ""    # why (given, or detected from which row)
    kept_columns: list = field(default_factory=list)  # columns kept with each task (not interpreted)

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


# Columns this reader interprets; every other non-empty column is kept with the task as it was.
_USED = {"HITId", "AssignmentId", "WorkerId", "AssignmentStatus", "WorkTimeInSeconds", "AcceptTime", "SubmitTime",
         "Input.text", "RequesterFeedback", "AssignmentDurationInSeconds"}


def _position_lists(records, ranking_column, n_of):
    """(line, numbers, n shown) for every row whose ranking is a list of whole numbers."""
    out = []
    for line, rec in records:
        parts = tokens(rec.get(ranking_column, ""))
        if parts and all(p.isascii() and p.isdigit() for p in parts):
            out.append((line, [int(p) for p in parts], n_of(rec)))
    return out


def detect_positions(lists) -> tuple[int | None, str]:
    """The base (0 or 1) of a file's position numbers and why; raises ValueError for a mixed or unclear file.
    A 0 can only be 0-based and position N (of N shown) only 1-based; a file never mixes the two."""
    zero = next(((line, n) for line, nums, n in lists if 0 in nums), None)
    top = next(((line, n) for line, nums, n in lists if n in nums), None)
    if zero and top:
        raise ValueError(f"Answer.ranking mixes 0-based positions (row {zero[0]} uses 0) and 1-based ones (row "
                         f"{top[0]} uses {top[1]} of {top[1]} candidates); say which with --positions 0 or 1")
    if zero:
        return 0, f"0-based: row {zero[0]} uses position 0"
    if top:
        return 1, f"1-based: row {top[0]} uses position {top[1]}, the last of {top[1]}"
    if lists:
        raise ValueError("cannot tell whether Answer.ranking positions are 0- or 1-based (no row uses 0 or the last "
                         "position); say which with --positions 0 or 1")
    return None, ""


def parse_batch(text: str | bytes, item_column: str = "Input.item_id", ranking_column: str = "Answer.ranking",
                system_prefix: str = "Input.system_", positions: int | None = None) -> ParseResult:
    """Read a batch file. `positions` (0 or 1) fixes the base of Answer.ranking; None detects it per file."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            return ParseResult(file_errors=[(f"the file is not UTF-8 text (byte {exc.start} cannot be read): "
                                            "save it as “CSV UTF-8” and try again")])
    elif text.startswith("\ufeff"):
        text = text[1:]
    try:
        return _parse_rows(text, item_column, ranking_column, system_prefix, positions)
    except csv.Error as exc:  # e.g. a bare carriage return inside a field
        return ParseResult(file_errors=[(f"the file is not readable as CSV ({exc}); export it again from the "
                                        "requester site or save it as “CSV UTF-8”")])


@dataclass
class _Layout:
    """Which columns of a file mean what, and the base of its position numbers."""
    item_column: str
    ranking_column: str
    system_prefix: str
    sys_cols: list
    rank_cols: list
    cand_cols: list
    used: set
    positions: int | None = None
    positions_reason: str = ""

    def shown(self, rec) -> list:
        """The systems shown in this HIT: trailing empty system columns mean fewer candidates."""
        systems = [rec.get(c, "") for c in self.sys_cols]
        while systems and not systems[-1]:
            systems.pop()
        return systems


def _parse_rows(text: str, item_column: str, ranking_column: str, system_prefix: str,
                positions: int | None) -> ParseResult:
    res = ParseResult()
    reader = csv.DictReader(io.StringIO(text, newline=""))
    layout = _layout(reader.fieldnames or [], item_column, ranking_column, system_prefix, res)
    if layout is None:
        return res
    records = [(line, {k: (v or "").strip() for k, v in rec.items() if k is not None})
               for line, rec in enumerate(reader, start=1)]
    if not _settle_positions(layout, records, positions, res):
        return res
    kept = set()
    seen_assign: dict = {}
    seen_pair: dict = {}
    for line, rec in records:
        aid = rec.get("AssignmentId", "")
        where = f"row {line}" + (f" (AssignmentId {aid})" if aid else "")
        row, problems = _read_row(line, rec, layout)
        key = (rec.get("WorkerId"), rec.get(item_column))
        problems += _repeat_problems(aid, key, seen_assign, seen_pair)
        if problems:
            res.errors.append(f"{where}: " + "; ".join(problems))
            continue
        seen_assign[aid] = line
        seen_pair[key] = line
        if len(row.ranking) < len(row.systems):
            res.n_partial += 1
        kept.update(row.columns)
        res.rows.append(row)
    res.kept_columns = [c for c in reader.fieldnames if c in kept]
    if not res.rows and not res.errors:
        res.file_errors.append("the file has a header but no rows")
    return res


def _layout(header, item_column, ranking_column, system_prefix, res) -> _Layout | None:
    """The file's column layout, or None with the reasons in ``res.file_errors``."""
    if not header:
        res.file_errors.append("the file is empty or has no header row")
        return None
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
        return None
    cand_cols = [f"Input.candidate_{k}" for k in range(1, len(sys_cols) + 1)]
    used = _USED | {item_column, ranking_column, *sys_cols, *rank_cols, *cand_cols}
    return _Layout(item_column, ranking_column, system_prefix, sys_cols, rank_cols, cand_cols, used)


def _settle_positions(layout: _Layout, records, positions: int | None, res: ParseResult) -> bool:
    """Fix the base of the position numbers (given, or detected from the rows); False when it cannot be told."""
    if positions is None:
        lists = _position_lists(records, layout.ranking_column, lambda rec: len(layout.shown(rec)))
        try:
            positions, res.positions_reason = detect_positions(lists)
        except ValueError as exc:
            res.file_errors.append(str(exc))
            return False
    elif positions not in (0, 1):
        raise ValueError("positions must be 0 or 1")
    else:
        res.positions_reason = f"{positions}-based, as given"
    res.positions = layout.positions = positions
    layout.positions_reason = res.positions_reason
    return True


def _read_row(line: int, rec: dict, layout: _Layout) -> tuple[BatchRow | None, list]:
    """One data row as a BatchRow, or None and every problem found in it (repeats are checked by the caller)."""
    problems = [f"{col} is empty" for col in ("HITId", "AssignmentId", "WorkerId", layout.item_column) if not rec.get(col)]
    mstatus = rec.get("AssignmentStatus", "")
    if mstatus.lower() not in STATUS_MAP:
        problems.append(f"AssignmentStatus {mstatus!r} is not one of Submitted, Approved, Rejected")
    systems = layout.shown(rec)
    problems += _system_problems(systems, layout.system_prefix)
    ranking = _ranking(rec, len(systems), layout, problems)
    if ranking and len(ranking) < 2:
        problems.append("the ranking lists fewer than two candidates")
    work, limit, times = _timing(rec, problems)
    if problems:
        return None, problems
    n = len(systems)
    return BatchRow(
        line=line, hit_id=rec["HITId"], assignment_id=rec["AssignmentId"], worker_id=rec["WorkerId"],
        status=STATUS_MAP[mstatus.lower()], mturk_status=mstatus, item_id=rec[layout.item_column], systems=systems,
        candidates=[rec.get(c, "") for c in layout.cand_cols[:n]], ranking=ranking, work_seconds=work,
        accept_time=times["AcceptTime"], submit_time=times["SubmitTime"], item_text=rec.get("Input.text", ""),
        feedback=rec.get("RequesterFeedback", ""), time_limit=limit,
        columns={k: v for k, v in rec.items() if k not in layout.used and v}), []


def _system_problems(systems: list, system_prefix: str) -> list:
    problems = []
    if any(not s for s in systems):
        problems.append(f"{system_prefix}{systems.index('') + 1} is empty")
    elif len(set(systems)) != len(systems):
        dup = next(s for s in systems if systems.count(s) > 1)
        problems.append(f"system {dup!r} is shown twice")
    if len(systems) < 2:
        problems.append("fewer than two candidates shown")
    return problems


def _ranking(rec: dict, n: int, layout: _Layout, problems: list) -> list:
    """0-based display positions, best first, from the ranking column or else the Answer.rank_k columns."""
    column = layout.ranking_column
    raw = rec.get(column, "") if column in rec else ""
    if raw:
        return _ranking_from_list(raw, n, layout, problems)
    if layout.rank_cols:
        return _ranking_from_ranks([rec.get(c, "") for c in layout.rank_cols[:n]], n, problems)
    problems.append(f"{column} is empty")
    return []


def _ranking_from_list(raw: str, n: int, layout: _Layout, problems: list) -> list:
    column, positions = layout.ranking_column, layout.positions
    parts = tokens(raw)
    bad = [p for p in parts if not (p.isascii() and p.isdigit())]
    if bad:
        problems.append(f"{column} {raw!r}: {bad[0]!r} is not a position number")
        return []
    nums = [int(p) for p in parts]
    dup = sorted({x for x in nums if nums.count(x) > 1})
    low, high = positions, n - 1 + positions
    out = [x for x in nums if not low <= x <= high]
    if dup:
        problems.append(f"{column} {raw!r} lists {', '.join(map(str, dup))} twice")
    elif out:
        problems.append(f"{column} {raw!r} refers to position {out[0]}, but positions run "
                        f"{low}–{high} for the {n} candidates shown ({layout.positions_reason})")
    else:
        return [x - positions for x in nums]
    return []


def _ranking_from_ranks(vals: list, n: int, problems: list) -> list:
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
            return [k for k, _ in sorted(given, key=lambda kv: int(kv[1]))]
    return []


def _timing(rec: dict, problems: list) -> tuple[float | None, float | None, dict]:
    """(WorkTimeInSeconds, AssignmentDurationInSeconds, {AcceptTime, SubmitTime}), checked against each other."""
    work = _seconds(rec, "WorkTimeInSeconds", problems)
    limit = _seconds(rec, "AssignmentDurationInSeconds", problems)
    if work is not None and limit is not None and work > limit:
        problems.append(f"WorkTimeInSeconds {work:g} is longer than the HIT's time limit "
                        f"(AssignmentDurationInSeconds {limit:g})")
    times = {}
    for col in ("AcceptTime", "SubmitTime"):
        try:
            times[col] = parse_time(rec.get(col, ""))
        except ValueError:
            problems.append(f"{col} {rec.get(col)!r} is not a time MTurk writes (e.g. 'Tue Mar 08 02:11:36 PST 2022')")
            times[col] = None
    if times["AcceptTime"] and times["SubmitTime"]:
        span = (times["SubmitTime"] - times["AcceptTime"]).total_seconds()
        if span < 0:
            problems.append("SubmitTime is before AcceptTime")
        elif work is not None and work > span + 1:
            problems.append(f"WorkTimeInSeconds {work:g} is longer than SubmitTime − AcceptTime ({span:g} s)")
    return work, limit, times


def _repeat_problems(aid: str, key: tuple, seen_assign: dict, seen_pair: dict) -> list:
    """An assignment, or a worker's ranking of an item, that an earlier accepted row already holds."""
    problems = []
    if aid and aid in seen_assign:
        problems.append(f"AssignmentId appears again (first in row {seen_assign[aid]})")
    if all(key) and key in seen_pair:
        problems.append(f"worker {key[0]} already ranked item {key[1]!r} in row {seen_pair[key]}")
    return problems


def _seconds(rec, col, problems) -> float | None:
    if not rec.get(col):
        return None
    try:
        value = float(rec[col].replace(",", ""))
        if value < 0 or not math.isfinite(value):
            raise ValueError
    except ValueError:
        problems.append(f"{col} {rec[col]!r} is not a number of seconds")
        return None
    return value
