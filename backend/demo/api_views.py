"""The demo's JSON API: generate, describe, follow a request, worker health. Every refusal is JSON
``{"error": ...}`` with a status that says why (400 bad input, 413 too big, 429 too often, 503 workers).
Nothing here waits on a worker: a submit answers at once (202, or 200 from the cache) and the page polls."""
import hashlib
import json

from django.conf import settings
from django.db.models import Q
from django.http import JsonResponse
from django.shortcuts import get_object_or_404, redirect, render
from django.views.decorators.http import require_GET, require_POST

from backend import broker
from backend.broker import QueueUnavailable
from backend.demo import fairuse, jobs
from backend.demo.clips import npy_bytes, store_clip
from backend.demo.fairuse import Refused
from backend.demo.models import DemoRequest, Upload
from backend.demo.present import request_json
from backend.demo.uploads import UploadError, motion_from_upload
from backend.studies.models import MotionClip

MAX_SAMPLES = 3  # worker/demo_tasks.py's cap, which the backend may not import (tests/unit/test_shared_limits.py)
MAX_TEXTS = 5  # prompt variants: a prompt and up to four edits


def _payload(request) -> dict:
    if request.content_type == "application/json":
        try:
            data = json.loads(request.body or b"{}")
        except ValueError:
            raise Refused("The request body is not valid JSON.", status=400) from None
        if not isinstance(data, dict):
            raise Refused("The request body must be a JSON object.", status=400)
        return data
    data = {k: request.POST.get(k) for k in request.POST}
    if "texts" in request.POST:
        data["texts"] = request.POST.getlist("texts")
    return data


def _number(data, name, kind, default, lo, hi):
    raw = data.get(name)
    if raw in (None, ""):
        return default
    try:
        value = kind(raw)
    except (TypeError, ValueError):
        raise Refused(f"{name} must be a number from {lo} to {hi}; got {str(raw)[:40]!r}.", status=400) from None
    if not lo <= value <= hi:  # (NaN fails this too)
        raise Refused(f"{name} must be from {lo} to {hi}; got {value}.", status=400)
    return value


def checkpoint_choices(kind: str) -> list[str]:
    """Checkpoints an interactive worker holds for ``kind`` (text2motion / motion2text; the worker inventory),
    the configured default first; only the default when no worker runs."""
    default = settings.DEMO_T2M_CHECKPOINT if kind == "text2motion" else settings.DEMO_M2T_CHECKPOINT
    try:
        inv = broker.inventory()
    except Exception:  # noqa: BLE001 - no broker: offer the default only
        inv = {}
    kinds = ("text2motion", "text2motion_transformer", "t2mgpt") if kind == "text2motion" else ("motion2text",)
    names = sorted({c["name"] for e in inv.values() if broker.INTERACTIVE in e.get("queues", ())
                    for c in e.get("checkpoints") or [] if c.get("kind") in kinds})
    return [default] + [n for n in names if n != default]


def _checkpoint(data, kind: str) -> str:
    default = settings.DEMO_T2M_CHECKPOINT if kind == "text2motion" else settings.DEMO_M2T_CHECKPOINT
    name = data.get("checkpoint") or default
    if name != default and name not in checkpoint_choices(kind):
        raise Refused(f"There is no {kind} checkpoint called {str(name)[:80]!r}.", status=400)
    return name


def _answer(req, progress=None, *, status=200, notices=None):
    body = request_json(req, progress)
    if notices is not None:
        body["notices"] = list(notices) + [n for n in body["notices"] if n not in req.notices]
    return JsonResponse(body, status=status)


def wants_page(request) -> bool:
    """A plain form post from a browser without JavaScript: answer with pages, not JSON."""
    return request.content_type != "application/json" and "application/json" not in request.headers.get("Accept", "")


def for_browser(request, resp):
    """Without JavaScript, a submitted form goes to the result's permanent page (it shows the progress)."""
    if wants_page(request) and resp.status_code in (200, 202):
        return redirect(json.loads(resp.content)["url"], permanent=False)
    return resp


def _refusal(exc: Refused, request=None):
    if request is not None and wants_page(request):
        resp = render(request, "demo/refused.html", {"message": str(exc)}, status=exc.status)
    else:
        resp = JsonResponse({"error": str(exc)}, status=exc.status)
    if exc.retry_after:
        resp["Retry-After"] = str(exc.retry_after)
    return resp


def _run(kind, params, visitor, notices, task_kwargs, source=None):
    """Answer from the cache, or check fair use and queue it (the page polls for the answer)."""
    hit = jobs.cached(kind, params)
    if hit is not None:
        progress = jobs.refresh(hit) if hit.pending else None
        resp = _answer(hit, progress, notices=notices)
        resp["X-Demo-Cache"] = "hit"
        return resp
    fairuse.check_allowed(visitor)
    if not jobs.workers_up():
        raise Refused(jobs.REFUSED_DOWN, status=503, retry_after=30)
    try:
        req = jobs.submit(kind, params, visitor, notices=notices, source=source, task_kwargs=task_kwargs)
    except QueueUnavailable as exc:
        raise Refused("The demo cannot take requests right now: its task queue is down. Please try again "
                      f"later. ({exc})", status=503, retry_after=60) from None
    resp = _answer(req, {}, status=200 if not req.pending else 202)
    resp["X-Demo-Cache"] = "miss"
    return resp


@require_POST
def generate(request):
    try:
        data = _payload(request)
        raw = data.get("texts") if data.get("texts") not in (None, "", []) else [data.get("text", "")]
        if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_TEXTS:
            raise Refused(f"Send one prompt (text) or a list of 1 to {MAX_TEXTS} (texts).", status=400)
        prompts = [fairuse.clean_prompt(t) for t in raw]
        notices = [n for p in prompts for n in p.notices]
        params = {"texts": [p.text for p in prompts],
                  "samples": _number(data, "samples", int, 1, 1, MAX_SAMPLES),
                  "top_k": _number(data, "top_k", int, 100, 1, 1024),
                  "temperature": _number(data, "temperature", float, 1.0, 0.05, 5.0),
                  "seed": _number(data, "seed", int, 0, 0, 2 ** 31 - 1),
                  "checkpoint": _checkpoint(data, "text2motion")}
        task_kwargs = {"texts": params["texts"], "n_samples": params["samples"], "top_k": params["top_k"],
                       "temperature": params["temperature"], "seed": params["seed"],
                       "checkpoint": params["checkpoint"]}
        return for_browser(request, _run(DemoRequest.Kind.GENERATE, params, fairuse.visitor_id(request), notices,
                                         task_kwargs))
    except Refused as exc:
        return _refusal(exc, request)


def _describable(uid) -> MotionClip:
    """Only the demo's own clips (generated, gallery, uploaded) can be described through it."""
    try:
        return MotionClip.objects.filter(Q(demo_motion__isnull=False) | Q(demo_gallery__isnull=False)
                                         | Q(demo_upload__isnull=False)).get(uid=uid)
    except (MotionClip.DoesNotExist, ValueError, TypeError):
        raise Refused(f"There is no demo motion {str(uid)[:60]!r}.", status=404) from None


@require_POST
def describe(request):
    try:
        data = _payload(request)
        visitor = fairuse.visitor_id(request)
        params = {"checkpoint": _checkpoint(data, "motion2text"), "seed": _number(data, "seed", int, 0, 0, 2 ** 31 - 1),
                  "samples": 3}
        upload = request.FILES.get("file")
        if upload is not None:
            try:
                joints = motion_from_upload(upload, settings.DEMO_MAX_UPLOAD_BYTES)
            except UploadError as exc:
                raise Refused(f"This file cannot be described: {exc}.", status=400) from None
            params["motion_sha256"] = hashlib.sha256(npy_bytes(joints)).hexdigest()
            if jobs.cached(DemoRequest.Kind.DESCRIBE, params) is None:
                fairuse.check_allowed(visitor)  # before storing anything
                clip = store_clip(joints, source=f"demo upload {upload.name[:100]}")
                Upload.objects.create(clip=clip, filename=upload.name[:200], visitor=visitor)
            else:
                clip = None
        elif data.get("clip"):
            clip = _describable(data["clip"])
            params["motion_sha256"] = clip.sha256
        else:
            raise Refused("Choose a motion to describe: a clip id (clip) or an uploaded .npy or .bvh file (file).",
                          status=400)
        hit = jobs.cached(DemoRequest.Kind.DESCRIBE, params)
        if clip is None and hit is not None:
            clip = hit.source
        kwargs = {"joints_path": clip.joints.name if clip else "", "checkpoint": params["checkpoint"],
                  "n_samples": params["samples"], "seed": params["seed"]}
        return for_browser(request, _run(DemoRequest.Kind.DESCRIBE, params, visitor, [], kwargs, source=clip))
    except Refused as exc:
        return _refusal(exc, request)


@require_GET
def result(request, uid):
    """The request's state now (the page polls this; it never waits)."""
    req = get_object_or_404(DemoRequest, uid=uid)
    progress = jobs.refresh(req) if req.pending else None
    return _answer(req, progress)


@require_GET
def health(request):
    up = jobs.workers_up()
    body = {"workers_up": up, "message": "" if up else jobs.WORKERS_DOWN}
    if up:
        body["checkpoints"] = {"text2motion": checkpoint_choices("text2motion"),
                               "motion2text": checkpoint_choices("motion2text")}
    return JsonResponse(body)

