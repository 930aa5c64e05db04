"""Clip URLs: the `.mclip` bytes the player downloads, the pre-rendered video and poster, a player page, and
preview progress. URLs carry only the clip's public uid, never the system or the file name. Who may fetch a
clip is decided by `access.clip_view` (docs/security.md, "Clips"): public answers are cached by anyone, the
answers for a clip only unpublished studies show say `Cache-Control: private`."""
import hashlib

import numpy as np
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage
from django.http import FileResponse, Http404, HttpResponse, HttpResponseNotModified, JsonResponse
from django.template import engines
from django.urls import reverse
from django.views.decorators.http import require_http_methods, require_POST

from backend.broker import QueueUnavailable
from backend.studies import access, player_markup, previews
from backend.studies.access import clip_view, researcher_required
from backend.studies.models import MotionClip
from worker.motion import clip_format

IMMUTABLE = "public, max-age=31536000, immutable"
# A clip only unpublished studies show: the browser may keep it but asks again (a 304 after the access check),
# so a removed share or a finished task stops it; shared caches never store it.
PRIVATE = "private, no-cache"


def _cache(request, response, public: str):
    response["Cache-Control"] = public if request.clip_audience == access.PUBLIC else PRIVATE
    return response


def mclip_name(clip) -> str:
    return f"mclip/v{clip_format.VERSION}/{clip.uid}.mclip"


def clip_bytes(clip) -> bytes:
    """The clip's `.mclip` bytes, encoded once from its joints and then kept in media storage.

    Raises ClipFormatError (with a readable message) when the stored joints cannot be played."""
    name = mclip_name(clip)
    if default_storage.exists(name):
        with default_storage.open(name, "rb") as f:
            return f.read()
    with clip.joints.open("rb") as f:
        try:
            joints = np.load(f, allow_pickle=False)
        except ValueError as exc:
            raise clip_format.ClipFormatError(f"the stored joints are not a readable .npy array ({exc})") from exc
    data = clip_format.encode(joints, clip.skeleton, clip.fps)
    if not default_storage.exists(name):  # two requests may race here; both wrote the same bytes
        default_storage.save(name, ContentFile(data))
    return data


def _etag(data: bytes) -> str:
    return '"' + hashlib.sha256(data).hexdigest()[:32] + '"'


@require_http_methods(["GET", "HEAD"])
@clip_view
def clip_data(request, clip):
    try:
        data = clip_bytes(clip)
    except clip_format.ClipFormatError as exc:
        return HttpResponse(f"This clip cannot be played: {exc}.", status=422, content_type="text/plain; charset=utf-8")
    etag = _etag(data)
    if etag in [t.strip() for t in request.headers.get("If-None-Match", "").split(",")]:
        response = HttpResponseNotModified()
    else:
        response = HttpResponse(data, content_type=clip_format.MEDIA_TYPE)
    response["ETag"] = etag
    return _cache(request, response, IMMUTABLE)


def _byte_range(header: str, size: int):
    """(start, end) inclusive for a single "bytes=a-b" / "bytes=a-" / "bytes=-n" range, else None."""
    if not header.startswith("bytes=") or "," in header:
        return None
    first, _, last = header[6:].strip().partition("-")
    try:
        if first:
            start, end = int(first), int(last) if last else size - 1
        else:
            start, end = max(0, size - int(last)), size - 1
    except ValueError:
        return None
    if start > end or start >= size:
        return None
    return start, min(end, size - 1)


@require_http_methods(["GET", "HEAD"])
@clip_view
def clip_poster(request, clip):
    """The preview's poster image (the middle frame)."""
    name = previews.preview_name(clip, "png")
    if not default_storage.exists(name):
        raise Http404("No poster image has been rendered for this clip.")
    response = FileResponse(default_storage.open(name, "rb"), content_type="image/png")
    return _cache(request, response, "public, max-age=3600")  # a re-render may replace it


@require_http_methods(["GET", "HEAD"])
@clip_view
def clip_video(request, clip):
    """The pre-rendered MP4, with byte ranges so browsers can seek and loop it."""
    name = previews.preview_name(clip, "mp4")
    if not default_storage.exists(name):
        raise Http404("No preview video has been rendered for this clip.")
    size = default_storage.size(name)
    wanted = request.headers.get("Range", "")
    span = _byte_range(wanted, size) if wanted else None
    if wanted and span is None:
        response = HttpResponse(status=416)
        response["Content-Range"] = f"bytes */{size}"
        return response
    if span is None:
        response = FileResponse(default_storage.open(name, "rb"), content_type="video/mp4")
    else:
        start, end = span
        with default_storage.open(name, "rb") as f:
            f.seek(start)
            response = HttpResponse(f.read(end - start + 1), status=206, content_type="video/mp4")
        response["Content-Range"] = f"bytes {start}-{end}/{size}"
    response["Accept-Ranges"] = "bytes"
    return _cache(request, response, "public, max-age=3600")  # a re-render may replace it


_PAGE = engines["django"].from_string("""{% extends "base.html" %}{% load static %}
{% block title %}Clip {{ clip.uid }} · MotionEval{% endblock %}
{% block head %}<link rel="stylesheet" href="{% static 'raters/rater.css' %}">{% endblock %}
{% block content %}
<h1>Clip preview</h1>
<p>{{ clip.n_frames }} frames at {{ clip.fps|floatformat:"-1" }} fps ({{ clip.get_skeleton_display }}).
Pre-rendered video: {{ clip.get_preview_state_display|lower }}{% if clip.preview_error %} ({{ clip.preview_error }}){% endif %}.</p>
{{ player }}
{% endblock %}
{% block scripts %}<script type="module" src="{% static 'frontend/rater.js' %}"></script>{% endblock %}
""")


@require_http_methods(["GET", "HEAD"])
@clip_view
def clip_page(request, clip):
    """A page with one player, for researchers checking a clip and for the browser tests."""
    player = player_markup.motion_player(clip)  # refreshes the preview state first
    response = HttpResponse(_PAGE.render({"clip": clip, "player": player}, request))
    if request.clip_audience != access.PUBLIC:
        response["Cache-Control"] = PRIVATE
    return response


@clip_view
def preview_status(request, clip):
    response = JsonResponse(previews.preview_status(clip))
    if request.clip_audience != access.PUBLIC:
        response["Cache-Control"] = PRIVATE
    return response


@require_POST
@researcher_required(json=True)
def preview_request(request, uid):
    """Rendering needs edit rights on a study that shows the clip: 404 for those who may not view one, 403 for
    viewers."""
    clip = MotionClip.objects.filter(uid=uid).first()
    if clip is None or not access.clip_allowed(request.user, clip, access.VIEW):
        return JsonResponse({"error": "No such clip."}, status=404)
    if not access.clip_allowed(request.user, clip, access.EDIT):
        return JsonResponse({"error": "You can see this clip's study but not change it: rendering a preview needs "
                                      "edit rights."}, status=403)
    try:
        result = previews.request_preview(clip)
    except QueueUnavailable as exc:
        return JsonResponse({"error": f"The preview was not queued: {exc}."}, status=503)
    return JsonResponse({"task_id": result.id, "status_url": reverse("clips:preview", args=[clip.uid])}, status=202)
