"""The media-aware submission rule: with `Study.require_full_playback`, every clip must have been played
through to its last frame at least once. The browser's ranking widget reports what was played in the
`events` field (docs/platform.md, "Playback events"); this is the one place the rule is checked."""
import json

MAX_EVENTS_BYTES = 256 * 1024
# "Played through" = reached the last frame while playing AND played over nearly every frame, so jumping
# to the end with the scrub bar does not count. The widget counts frames the clock passed, not frames
# drawn, so a slow display that skips frames still reaches 1.0.
MIN_PLAYED_FRACTION = 0.9


def parse_events(raw) -> dict | None:
    """The posted `events` field (JSON text or an already parsed dict) -> dict, or None if unusable."""
    if isinstance(raw, dict):
        return raw
    if not isinstance(raw, (str, bytes)) or not raw or len(raw) > MAX_EVENTS_BYTES:
        return None
    try:
        value = json.loads(raw)
    except (ValueError, RecursionError):
        return None
    return value if isinstance(value, dict) else None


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
