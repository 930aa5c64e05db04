"""CSV upload of automatic metric scores: columns item, system, metric, value[, higher_is_better].
An empty item means a system-level score (e.g. FID)."""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

from django.db import transaction

from backend.studies.models import Candidate, Item

from .models import MetricScore

ALIASES = {"item": ("item", "item_id", "external_id"), "system": ("system", "system_name"),
           "metric": ("metric", "metric_name"), "value": ("value", "score"),
           "higher_is_better": ("higher_is_better", "higher_better", "direction")}
LOWER_IS_BETTER = {"fid", "mm-dist", "mm_dist", "mmdist", "mpjpe", "ter", "wer", "perplexity", "ppl", "diversity_gap"}
TRUE = {"1", "true", "yes", "y", "higher", "up", "↑"}
FALSE = {"0", "false", "no", "n", "lower", "down", "↓"}


@dataclass
class UploadResult:
    stored: int = 0
    metrics: list = field(default_factory=list)
    errors: list = field(default_factory=list)


def _column(header, key):
    low = {h.strip().lower(): h for h in header if h}
    for alias in ALIASES[key]:
        if alias in low:
            return low[alias]
    return None


def parse_and_store(study, raw: bytes, direction: str = "auto") -> UploadResult:
    """direction: "auto" (lower is better for FID, MM-Dist, … unless the file says otherwise), "higher", "lower".
    All or nothing: any row error stores nothing."""
    res = UploadResult()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        res.errors.append("the file is not UTF-8 text")
        return res
    reader = csv.DictReader(io.StringIO(text))
    header = reader.fieldnames or []
    cols = {k: _column(header, k) for k in ALIASES}
    missing = [k for k in ("item", "system", "metric", "value") if cols[k] is None]
    if missing:
        res.errors.append(f"missing column(s): {', '.join(missing)} (expected item, system, metric, value"
                          "[, higher_is_better]; leave item empty for a system-level score)")
        return res
    items = {it.external_id: it for it in Item.objects.filter(study=study).regular()}
    systems = {c.system.name: c.system for c in Candidate.objects.filter(item__study=study).select_related("system")}
    seen = {}
    rows = []
    for line, rec in enumerate(reader, start=2):
        rec = {k: (v or "").strip() for k, v in rec.items() if k is not None}
        problems = []
        item_id = rec.get(cols["item"], "")
        item = None
        if item_id:
            item = items.get(item_id)
            if item is None:
                problems.append(f"unknown item {item_id!r}")
        sname = rec.get(cols["system"], "")
        system = systems.get(sname)
        if system is None:
            problems.append(f"system {sname!r} has no candidates in this study" if sname else "system is empty")
        metric = rec.get(cols["metric"], "")
        if not metric:
            problems.append("metric is empty")
        elif len(metric) > 100:
            problems.append("metric name longer than 100 characters")
        raw_v = rec.get(cols["value"], "")
        try:
            value = float(raw_v)
            if not math.isfinite(value):
                raise ValueError
        except ValueError:
            problems.append(f"value {raw_v!r} is not a finite number")
            value = None
        hib = None
        if cols["higher_is_better"] and rec.get(cols["higher_is_better"]):
            flag = rec[cols["higher_is_better"]].lower()
            if flag in TRUE:
                hib = True
            elif flag in FALSE:
                hib = False
            else:
                problems.append(f"higher_is_better {rec[cols['higher_is_better']]!r} is not true/false")
        if hib is None:
            hib = {"higher": True, "lower": False}.get(direction, metric.lower() not in LOWER_IS_BETTER)
        key = (item_id, sname, metric)
        if key in seen and not problems:
            problems.append(f"same item, system and metric as row {seen[key]}")
        if problems:
            res.errors.append(f"row {line}: " + "; ".join(problems))
            continue
        seen[key] = line
        rows.append((item, system, metric, value, hib))
    if not rows and not res.errors:
        res.errors.append("the file has no rows")
    if res.errors:
        return res
    with transaction.atomic():
        for item, system, metric, value, hib in rows:
            MetricScore.objects.update_or_create(study=study, item=item, system=system, metric=metric,
                                                 defaults={"value": value, "higher_is_better": hib})
        # One direction per metric: the last one given wins for all of its rows.
        for metric in {r[2] for r in rows}:
            hib = [r[4] for r in rows if r[2] == metric][-1]
            MetricScore.objects.filter(study=study, metric=metric).update(higher_is_better=hib)
    res.stored = len(rows)
    res.metrics = sorted({r[2] for r in rows})
    return res
