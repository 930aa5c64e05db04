"""Template helpers of the rater pages.

{% motion_player clip %} / {% motion_player clip label %} render the playback colleague's markup contract
(<div class="motion-player" data-clip-url=… data-skeleton=… data-fps=… data-fallback-video=…>), which
frontend/rater.js mounts the three.js player on. While the clip URLs (backend/studies/clip_urls.py) do
not resolve yet, a clearly-labelled placeholder with the clip's metadata stands in. Nothing rendered
names the clip's source or system.
"""
from django import template
from django.urls import NoReverseMatch, reverse
from django.utils.html import format_html

register = template.Library()


def _url(name: str, clip) -> str | None:
    try:
        return reverse(name, args=[clip.uid])
    except NoReverseMatch:
        return None


@register.simple_tag
def motion_player(clip, label=None):
    if clip is None:
        return format_html('<div class="placeholder">No motion for this candidate.</div>')
    label_attr = format_html(' data-label="{}"', label) if label is not None else ""
    clip_url = _url("clips:clip", clip)
    if clip_url is None:
        return format_html(
            '<div class="placeholder motion-placeholder"{} role="img" aria-label="Motion placeholder">'
            "<strong>Motion player placeholder</strong> (the 3-D player is not installed yet)<br>"
            "{} frames at {} fps ({} s), skeleton {}, {} joints</div>",
            label_attr, clip.n_frames, f"{clip.fps:g}", f"{clip.duration_s:.1f}", clip.skeleton, clip.n_joints,
        )
    video = _url("clips:video", clip)
    video_attr = format_html(' data-fallback-video="{}"', video) if video else ""
    return format_html(
        '<div class="motion-player" data-clip-url="{}" data-skeleton="{}" data-fps="{}"{}{}></div>',
        clip_url, clip.skeleton, f"{clip.fps:g}", video_attr, label_attr,
    )
