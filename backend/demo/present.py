"""The JSON a demo page renders (the same for the live page and the permanent result link)."""
from django.urls import reverse

from backend.demo import jobs
from backend.demo.models import DemoRequest
from backend.studies import previews
from backend.studies.player_markup import player_attrs


def clip_json(clip, text: str = "") -> dict:
    return {
        "uid": str(clip.uid), "text": text, "n_frames": clip.n_frames, "fps": clip.fps,
        "duration_s": round(clip.duration_s, 2), "skeleton": clip.skeleton, "player": player_attrs(clip),
        "downloads": {
            "npy": reverse("demo:download", args=[clip.uid, "joints.npy"]),
            "features": reverse("demo:download", args=[clip.uid, "features.npy"]),
            "bvh": reverse("demo:download", args=[clip.uid, "bvh"]),
            "mp4": reverse("demo:download", args=[clip.uid, "mp4"]),
            "gif": reverse("demo:download", args=[clip.uid, "gif"]),
        },
        "previews": {"status": reverse("clips:preview", args=[clip.uid]),
                     "render": reverse("demo:render", args=[clip.uid]),
                     "mp4": previews.has_preview(clip, "mp4"), "gif": previews.has_preview(clip, "gif")},
        "describe": reverse("demo:api-describe"),
    }


def request_json(req: DemoRequest, progress: dict | None = None) -> dict:
    progress = progress or {}
    out = {
        "uid": str(req.uid), "kind": req.kind, "status": req.status, "params": req.params,
        "notices": list(req.notices), "error": req.error,
        "url": reverse("demo:result", args=[req.uid]), "poll": reverse("demo:api-result", args=[req.uid]),
        "queue_position": jobs.queue_position(req) if req.pending else 0,
        "progress": progress, "waiting_message": jobs.stalled_message(req, progress) if req.pending else "",
    }
    if req.kind == DemoRequest.Kind.GENERATE and req.status == DemoRequest.Status.DONE:
        texts = [dict(t, motions=[]) for t in req.result.get("texts", [])]
        for m in req.motions.select_related("clip"):
            texts[m.text_index]["motions"].append(clip_json(m.clip, m.text))
        for t in texts:
            if t.get("unknown") and not t.get("error"):
                out["notices"].append("The model does not know these words and read them as 'unknown': "
                                      + ", ".join(t["unknown"]) + f" (in “{t['text'][:80]}”).")
            if t.get("dropped"):
                out["notices"].append(f"The model reads the first {len(t['words'])} words of a prompt; "
                                      f"{t['dropped']} more were left out (it used: {' '.join(t['words'])}).")
        out["texts"] = texts
    if req.kind == DemoRequest.Kind.DESCRIBE:
        out["source"] = clip_json(req.source) if req.source else None
        if req.status == DemoRequest.Status.DONE:
            beam, samples = req.result.get("beam", ""), req.result.get("samples", [])
            # the realised captions, and the model's own words (a result stored before realisation has only those)
            out["captions"] = {"beam": beam, "samples": samples, "raw_beam": req.result.get("raw_beam", beam),
                               "raw_samples": req.result.get("raw_samples", samples)}
            if req.result.get("cropped_to"):
                out["notices"].append(f"The motion is longer than the model reads; only its first "
                                      f"{req.result['cropped_to']} frames were described.")
    return out
