"""The media-aware submission rule: with `Study.require_full_playback`, every clip must have been played
through to its last frame at least once. The browser's ranking widget reports what was played in the
`events` field (docs/platform.md, "Playback events"); this is the one place the rule is checked, and the one
place that field is parsed (`clean_events`, once per submission, with one size limit)."""
import json

# The one limit on the posted record: longer text is not parsed (recorded as too large), and what is stored
# (backend/raters/submission.py) is within it too. The widget's record (a log capped at 500 entries) is a
# few KiB to some tens of KiB.
MAX_EVENTS_BYTES = 64 * 1024
MAX_EVENT_LOG = 500
KEPT = ("touched", "input", "played", "log", "log_dropped")
# "Played through" = reached the last frame while playing AND played over nearly every frame, so jumping
# to the end with the scrub bar does not count. The widget counts frames the clock passed, not frames
# drawn, so a slow display that skips frames still reaches 1.0.
MIN_PLAYED_FRACTION = 0.9


def _reject_constant(name):
    raise ValueError(f"{name} is not allowed")


def clean_events(raw) -> dict:
    """The posted `events` field parsed once: the widget's keys, the log capped, within MAX_EVENTS_BYTES; a
    record that cannot be used is described as such ({"invalid": why, "bytes": n}), never fatal. A dict is
    taken as already cleaned."""
    if isinstance(raw, dict):
        return raw
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", "replace")
    if not isinstance(raw, str) or not raw:
        return {"received": False}
    if len(raw) > MAX_EVENTS_BYTES:
        return {"invalid": "too large", "bytes": len(raw)}
    if "\\u0000" in raw or "\x00" in raw:  # PostgreSQL's jsonb cannot store NUL
        return {"invalid": "contains NUL", "bytes": len(raw)}
    try:
        data = json.loads(raw, parse_constant=_reject_constant)
    except (ValueError, RecursionError):
        return {"invalid": "not JSON", "bytes": len(raw)}
    if not isinstance(data, dict):
        return {"invalid": "not a JSON object", "bytes": len(raw)}
    out = {k: data[k] for k in KEPT if k in data}
    if isinstance(out.get("log"), list) and len(out["log"]) > MAX_EVENT_LOG:
        out["log"], out["log_truncated"] = out["log"][:MAX_EVENT_LOG], True
    if len(json.dumps(out)) > MAX_EVENTS_BYTES:  # escapes can make the stored text longer than the posted one
        out.pop("log", None)
        out["log_truncated"] = True
        if len(json.dumps(out)) > MAX_EVENTS_BYTES:
            return {"invalid": "too large", "bytes": len(raw)}
    return out


def parse_events(raw) -> dict | None:
    """The widget's record (JSON text or an already cleaned dict) -> dict, or None if unusable."""
    events = clean_events(raw)
    return None if "invalid" in events or events.get("received") is False else events


def _describe(key: str) -> str:
    return "the motion" if key == "main" else f"motion {key}"


def _played_through(record) -> bool:
    if not isinstance(record, dict) or record.get("completed") is not True:
        return False
    fraction = record.get("fraction")
    return isinstance(fraction, (int, float)) and not isinstance(fraction, bool) and MIN_PLAYED_FRACTION <= fraction <= 1.0


def check_full_playback(events, clip_keys: list[str]) -> list[str]:
    """Problems that stop a submission (empty when every clip in `clip_keys` was played through once).

    `events` is the widget's record (dict or JSON text); garbage, missing or oversized records count
    as "nothing was played"."""
    parsed = parse_events(events)
    played = parsed.get("played") if parsed else None
    if not isinstance(played, dict):
        played = {}
    missing = []
    for key in clip_keys:
        record = played.get(str(key))
        if not _played_through(record):
            missing.append(str(key))
    if not missing:
        return []
    if clip_keys == ["main"]:
        return ["Please watch the motion through to the end at least once before submitting."]
    names = ", ".join(_describe(k) for k in missing)
    return [f"Please play every motion through to the end at least once before submitting (not yet: {names})."]
