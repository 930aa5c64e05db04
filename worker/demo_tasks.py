"""Celery tasks behind the visitor demo (queue ``models``; JSON in, compact JSON out).

The model work is the generation service's (``worker.model_batches``, as ``worker.generate`` and
``worker.describe`` run it); these tasks add what a visitor needs and a study does not: the words the model
read or did not know, a crop notice, a token gallery. The visitor path is one round trip: the backend sends ``demo.generate`` / ``demo.describe`` by name, a warm
worker (models already loaded, see ``worker.tm2t.api.pipeline``) answers, and the backend stores the
joints and serves them as ``.mclip``. Contract (every result may also carry ``"error"`` for one text):

``demo.generate(texts, n_samples, checkpoint, top_k, temperature, seed)`` →
  ``{"checkpoint", "texts": [{"text", "words": [...], "unknown": [...], "dropped": int, "error": str,
  "motions": [{"joints": <wire array, int16 mm>, "fps", "skeleton", "n_frames"}]}]}``
``demo.describe(joints_path, checkpoint, n_samples, seed, top_k, temperature)`` →
  ``{"checkpoint", "beam": str, "samples": [str], "raw_beam": str, "raw_samples": [str], "cropped_to": int | None}``
  (``beam`` / ``samples`` realised as inflected English, worker/tm2t/realise.py; ``raw_*`` the model's own words)
``demo.token_gallery(checkpoint, corpus_clips, corpus_seed)`` →
  ``{"n_codes", "unit", "fps", "segments": <wire array (n_codes·unit, J, 3)>, "usage": [int], "corpus_clips"}``
Which checkpoints a worker has comes from the service's ``worker.checkpoints``.
"""
from __future__ import annotations

import numpy as np

from worker.celery_app import app

# The visitor demo's cap on motions per prompt, below the service's own (model_batches.MAX_SAMPLES, 10): the demo
# is for one visitor at a time. backend/demo/api_views.py refuses more before sending; it may not import this
# module, so tests/unit/test_shared_limits.py keeps the two equal.
MAX_SAMPLES = 3


def word_report(text: str, vectorizer) -> dict:
    """Which words of ``text`` the model reads (the official rule keeps the first MAX_TEXT_LEN tokens), which
    of them it does not know (they become 'unk'), and how many were dropped by truncation."""
    from worker.motion.dataset import MAX_TEXT_LEN
    from worker.motion.text import tokenize_batch
    from worker.tm2t.api import MAX_WORDS

    words = text.split()
    tokens = tokenize_batch([" ".join(words[:MAX_WORDS])], lowercase=True)[0]
    used = [t.rsplit("/", 1)[0] for t in tokens[:MAX_TEXT_LEN]]
    unknown = [] if vectorizer is None else list(dict.fromkeys(w for w in used if w not in vectorizer))  # CLIP reads any word
    dropped = max(0, len(tokens) - MAX_TEXT_LEN) + max(0, len(words) - MAX_WORDS)
    return {"text": text, "words": used, "unknown": unknown, "dropped": dropped, "error": "", "motions": []}


def _progress(task, done: int, total: int, stage: str):
    if task.request.id:  # called directly in tests: no task state to update
        task.update_state(state="PROGRESS", meta={"done": done, "total": total, "stage": stage})


@app.task(name="demo.generate", bind=True)
def generate(self, texts: list[str], n_samples: int = 1, checkpoint: str = "demo/t2m", top_k: int = 100,
             temperature: float = 1.0, seed: int = 0) -> dict:
    """The service's batched text → motion (worker.model_batches.generate), plus what the visitor should know
    about their words: which ones the model read, did not know, or dropped."""
    from worker import model_batches
    from worker.tm2t import api

    if not isinstance(n_samples, int) or not 1 <= n_samples <= MAX_SAMPLES:
        raise ValueError(f"n_samples must be 1 to {MAX_SAMPLES}; got {n_samples!r}")
    _progress(self, 0, 3, "loading the model")
    pipe = api.pipeline(checkpoint, "text2motion")
    reports = [word_report(t, pipe.vectorizer) for t in texts]
    for r in reports:
        if not r["words"]:
            r["error"] = "the prompt has no words (only numbers or punctuation?)"
        elif len(r["unknown"]) == len(r["words"]):
            r["error"] = "the model knows none of these words: " + ", ".join(r["unknown"])
    good = [r for r in reports if not r["error"]]
    _progress(self, 1, 3, "sampling motion tokens")
    out = model_batches.generate(checkpoint=checkpoint, texts=[r["text"] for r in good], n_samples=n_samples,
                                 top_k=top_k, temperature=temperature, seed=seed)
    _progress(self, 2, 3, "decoding the motion")
    for r, item in zip(good, out["items"]):
        if item["error"]:
            r["error"] = item["error"]
        r["motions"] = [{"joints": m, "fps": out["fps"], "skeleton": out["skeleton"], "n_frames": m["shape"][0]}
                        for m in item["motions"]]
    return {"checkpoint": checkpoint, "texts": reports}


@app.task(name="demo.describe", bind=True)
def describe(self, joints_path: str, checkpoint: str = "demo/m2t", n_samples: int = 3, seed: int = 0,
             top_k: int = 3, temperature: float = 1.0) -> dict:
    """The service's batched motion → text (beam search, then ``n_samples`` sampled captions) for one clip,
    cropped first to what the model reads (with the crop reported)."""
    from worker import model_batches
    from worker.motion.wire import encode_joints
    from worker.render.preview import resolve_media_path
    from worker.tm2t import api

    joints = np.load(resolve_media_path(joints_path), allow_pickle=False)
    _progress(self, 0, 2, "loading the model")
    pipe = api.pipeline(checkpoint, "motion2text")
    unit = pipe.tokenizer.model.cfg.unit_length
    most = unit * (pipe.model.model.cfg.n_src_position - 2) + 1  # frames of joints the model can read
    cropped = None
    if len(joints) > most:
        joints, cropped = joints[:most], most
    clips = [{"request_id": "0", "joints": encode_joints(joints)}]
    _progress(self, 1, 2, "beam search")
    beam = model_batches.describe(checkpoint=checkpoint, clips=clips, method="beam", realise=True)["items"][0]
    if beam["error"]:
        raise ValueError(beam["error"])
    samples = model_batches.describe(checkpoint=checkpoint, clips=clips, method="sample", n_samples=n_samples,
                                     top_k=top_k, temperature=temperature, seed=seed, realise=True)["items"][0]
    return {"checkpoint": checkpoint, "beam": beam["caption"], "samples": samples["captions"],
            "raw_beam": beam["raw_caption"], "raw_samples": samples["raw_captions"], "cropped_to": cropped}


@app.task(name="demo.token_gallery", bind=True)
def token_gallery(self, checkpoint: str = "demo/t2m", corpus_clips: int = 200, corpus_seed: int = 0) -> dict:
    """Every codebook entry decoded alone into its segment, and how often the tokenizer picks it on the first
    ``corpus_clips`` clips of MotionEval-Synth (the corpus the demo models are trained on)."""
    from worker.motion.features import features_to_joints, joints_to_features
    from worker.motion.synth.clip import make_clip
    from worker.motion.synth.corpus import clip_seed
    from worker.motion.wire import encode_joints
    from worker.tm2t import api, decoding

    pipe = api.pipeline(checkpoint, "text2motion")
    vq, tok = pipe.tokenizer.model, pipe.tokenizer
    n_codes = vq.cfg.n_codes
    feats = decoding.tokens_to_features(vq, [[c] for c in range(n_codes)], tok.mean, tok.std)
    segments = np.stack([features_to_joints(f, pipe.skeleton) for f in feats])
    usage = np.zeros(n_codes, np.int64)
    step = max(1, corpus_clips // 20)
    for start in range(0, corpus_clips, step):
        _progress(self, start, corpus_clips, "tokenising the corpus")
        clips = [make_clip(clip_seed(corpus_seed, i)).joints for i in range(start, min(corpus_clips, start + step))]
        features = [joints_to_features(j, pipe.skeleton) for j in clips]
        for ids in decoding.features_to_tokens(vq, features, tok.mean, tok.std):
            usage += np.bincount(np.asarray(ids, np.int64), minlength=n_codes)[:n_codes]
    return {"checkpoint": checkpoint, "n_codes": n_codes, "unit": vq.cfg.unit_length, "fps": pipe.skeleton.fps,
            "skeleton": pipe.skeleton.name, "segments": encode_joints(segments.reshape(-1, *segments.shape[2:])), "usage": usage.tolist(),
            "corpus_clips": corpus_clips}
