"""The one place that writes a `.motion-player` element (the markup contract frontend/rater.js mounts on).

`<div class="motion-player" data-clip-url data-skeleton data-fps data-preview [data-fallback-video
[data-poster]] [data-label]>`: `data-preview` is the clip's preview state (ready, queued, failed, none); the
video and poster URLs are present only when the pre-rendered MP4 (and PNG) exist, so the no-WebGL path never
points at a missing file. Inside, a `<noscript>` shows the poster and the video (or says honestly that the
preview is still being made) to browsers without JavaScript. Nothing rendered names the clip's source.
"""
from django.urls import reverse
from django.utils.html import format_html, format_html_join

from backend.studies import previews
from backend.studies.models import MotionClip

NOTES = {
    MotionClip.Preview.QUEUED: "A video of this motion is being made; reload the page in a minute to see it.",
    MotionClip.Preview.FAILED: "No video of this motion could be made; the motion needs JavaScript to play.",
    MotionClip.Preview.NONE: "No video of this motion has been made yet; the motion needs JavaScript to play.",
}


def player_attrs(clip, label=None) -> dict:
    """The data attributes of a `.motion-player` element for `clip`."""
    state = previews.refresh(clip)
    attrs = {
        "data-clip-url": reverse("clips:clip", args=[clip.uid]),
        "data-skeleton": clip.skeleton,
        "data-fps": f"{clip.fps:g}",
        "data-preview": state,
    }
    if state == MotionClip.Preview.READY:
        attrs["data-fallback-video"] = reverse("clips:video", args=[clip.uid])
        if previews.has_preview(clip, "png"):
            attrs["data-poster"] = reverse("clips:poster", args=[clip.uid])
    if label is not None:
        attrs["data-label"] = str(label)
    return attrs


def _static_preview(attrs: dict, label) -> str:
    name = f"Motion {label}" if label is not None else "The motion"
    if "data-fallback-video" in attrs:
        poster = format_html(' poster="{}"', attrs["data-poster"]) if "data-poster" in attrs else ""
        return format_html(
            '<video class="mp-video" src="{}"{} controls muted loop playsinline preload="none" '
            'aria-label="{} (pre-rendered video)"></video>',
            attrs["data-fallback-video"], poster, name)
    return format_html('<p class="mp-note">{}</p>', NOTES[attrs["data-preview"]])


def motion_player(clip, label=None) -> str:
    if clip is None:
        return format_html('<div class="placeholder">No motion for this candidate.</div>')
    attrs = player_attrs(clip, label)
    return format_html('<div class="motion-player"{}><noscript>{}</noscript></div>',
                       format_html_join("", ' {}="{}"', attrs.items()), _static_preview(attrs, label))
