"""The demo's pages: the landing page, /demo/, permanent result links, downloads, the token gallery and
prompt variants. Pages are rendered from the same JSON the API returns (frontend/src/demo.js)."""
from pathlib import Path

import numpy as np
from django.conf import settings
from django.core.files.storage import default_storage
from django.db.models import Q
from django.http import FileResponse, Http404, HttpResponse, JsonResponse
from django.shortcuts import get_object_or_404, render
from django.urls import reverse
from django.views.decorators.http import require_GET, require_POST

from backend.broker import QueueUnavailable
from backend.demo import jobs, tokens
from backend.demo.fairuse import visitor_id
from backend.demo.gallery import gallery
from backend.demo.models import DemoRequest
from backend.demo.present import clip_json, request_json
from backend.studies import previews
from backend.studies.clip_views import IMMUTABLE
from backend.studies.models import MotionClip
from worker.motion import clip_format
from worker.motion.bvh import joints_to_bvh
from worker.motion.features import joints_to_features

EXAMPLES = ["a person walks forward", "a person jumps forward twice then waves", "a man turns around and walks back",
            "a person raises both hands", "someone kicks with the right leg", "a person squats down slowly"]
VARIANTS = ["a person raises the left hand", "a person raises the right hand", "a person raises both hands"]
DOCS = Path(settings.ROOT) / "docs"


def landing(request):
    clips = gallery()
    example = clips[0] if clips else None
    return render(request, "demo/landing.html", {
        "example": clip_json(example.clip) if example else None, "example_captions": example.captions if example else []})


def demo_page(request):
    return render(request, "demo/demo.html", {
        "examples": EXAMPLES, "gallery": [{"uid": str(g.clip.uid), "name": g.name, "caption": g.captions[0],
                                           "duration_s": round(g.clip.duration_s, 1)} for g in gallery()],
        "limits": {"max_chars": settings.DEMO_MAX_PROMPT_CHARS, "max_upload": settings.DEMO_MAX_UPLOAD_BYTES}})


def result_page(request, uid):
    req = get_object_or_404(DemoRequest, uid=uid)
    return render(request, "demo/result.html", {"req": req, "data": request_json(req, jobs.refresh(req))})


def variants_page(request):
    return render(request, "demo/variants.html", {"variants": VARIANTS})


# --- downloads --------------------------------------------------------------------------------------------

def _demo_clip(uid) -> MotionClip:
    return get_object_or_404(MotionClip.objects.filter(
        Q(demo_motion__isnull=False) | Q(demo_gallery__isnull=False) | Q(demo_upload__isnull=False)), uid=uid)


def _joints(clip) -> np.ndarray:
    with clip.joints.open("rb") as f:
        return np.load(f, allow_pickle=False)


def _attachment(resp, clip, suffix):
    resp["Content-Disposition"] = f'attachment; filename="motioneval-{str(clip.uid)[:8]}.{suffix}"'
    resp["Cache-Control"] = IMMUTABLE
    return resp


@require_GET
def download(request, uid, fmt):
    clip = _demo_clip(uid)
    if fmt == "joints.npy":
        return _attachment(HttpResponse(clip.joints.open("rb").read(), content_type="application/octet-stream"),
                           clip, "joints.npy")
    if fmt == "features.npy":
        from backend.demo.clips import npy_bytes
        features = joints_to_features(_joints(clip), clip.skeleton)
        return _attachment(HttpResponse(npy_bytes(features), content_type="application/octet-stream"),
                           clip, "features.npy")
    if fmt == "bvh":
        text = joints_to_bvh(_joints(clip), clip.skeleton, clip.fps)
        return _attachment(HttpResponse(text, content_type="text/plain; charset=utf-8"), clip, "bvh")
    if fmt in ("mp4", "gif"):
        name = previews.preview_name(clip, fmt)
        if not default_storage.exists(name):
            return JsonResponse({"error": f"The {fmt.upper()} has not been rendered yet; ask for it with POST "
                                          f"{reverse('demo:render', args=[clip.uid])}."}, status=404)
        resp = FileResponse(default_storage.open(name, "rb"), content_type="video/mp4" if fmt == "mp4" else "image/gif")
        resp = _attachment(resp, clip, fmt)
        resp["Cache-Control"] = "public, max-age=3600"
        return resp
    raise Http404(f"unknown download format {fmt!r}")


@require_POST
def render_preview(request, uid):
    """Queue the pyrender MP4, GIF and poster of a demo clip, once per clip (a render takes a while on a CPU)."""
    clip = _demo_clip(uid)
    previews.queue_preview(clip)
    status = previews.preview_status(clip)
    body = {**status, "status_url": reverse("clips:preview", args=[clip.uid])}
    if status["preview"] == "failed":
        return JsonResponse({**body, "error": status["error"] or "The video could not be rendered."}, status=503)
    return JsonResponse(body, status=200 if status["preview"] == "ready" else 202)


# --- token gallery ----------------------------------------------------------------------------------------

def _gallery_request(request) -> DemoRequest:
    params = {"checkpoint": settings.DEMO_T2M_CHECKPOINT, "corpus_clips": 300}
    req = jobs.cached(DemoRequest.Kind.TOKENS, params)
    if req is None:
        try:
            req = jobs.submit(DemoRequest.Kind.TOKENS, params, visitor_id(request))
        except QueueUnavailable:
            return None
    jobs.refresh(req)
    return req


def tokens_page(request):
    req = _gallery_request(request)
    ctx = {"req": req, "data": request_json(req, jobs.refresh(req)) if req else None}
    if req and req.status == DemoRequest.Status.DONE:
        ranked = tokens.ranked(req.result["usage"])
        try:
            page = max(1, int(request.GET.get("page", 1)))
        except ValueError:
            page = 1
        n_pages = max(1, -(-len(ranked) // tokens.PAGE))
        page = min(page, n_pages)
        shown = ranked[(page - 1) * tokens.PAGE: page * tokens.PAGE]
        for t in shown:
            t["clip_url"] = reverse("demo:token-clip", args=[req.uid, t["code"]])
        ctx.update(tokens=shown, page=page, n_pages=n_pages, svg=tokens.usage_svg(req.result["usage"]),
                   unused=sum(1 for t in ranked if not t["count"]), total=len(ranked), result=req.result)
    return render(request, "demo/tokens.html", ctx)


@require_GET
def token_clip(request, uid, code):
    req = get_object_or_404(DemoRequest, uid=uid, kind=DemoRequest.Kind.TOKENS, status=DemoRequest.Status.DONE)
    try:
        data = tokens.segment_mclip(req, int(code))
    except IndexError as exc:
        raise Http404(str(exc)) from None
    resp = HttpResponse(data, content_type=clip_format.MEDIA_TYPE)
    resp["Cache-Control"] = IMMUTABLE
    return resp


# --- documentation ----------------------------------------------------------------------------------------

def docs(request, name=None):
    """The repository's Markdown documentation, served as text (README and docs/*.md)."""
    files = {"README": DOCS.parent / "README.md", **{p.stem: p for p in sorted(DOCS.glob("*.md"))}}
    if name is None:
        return render(request, "demo/docs.html", {"files": [n for n, p in files.items() if p.is_file()]})
    path = files.get(name)
    if path is None or not path.is_file():
        raise Http404(f"no document called {name!r}")
    return HttpResponse(path.read_text(encoding="utf-8"), content_type="text/markdown; charset=utf-8")
