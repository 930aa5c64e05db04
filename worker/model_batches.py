"""The bodies of the `worker.generate` / `worker.describe` tasks: JSON in, JSON out, no Celery here.

A batch is run in chunks (so progress moves and one bad input costs one chunk's re-run, not the batch);
inputs the model refuses become per-item errors, problems with the request itself (checkpoint, parameters)
raise and fail the task. docs/generation.md has the message contract.
"""
from __future__ import annotations

import os
import time
from collections.abc import Callable

from worker.motion.io import MotionFormatError, load_joints
from worker.motion.wire import WireError, decode_joints, encode_joints

CHUNK = int(os.environ.get("MOTIONEVAL_GENERATION_CHUNK", "32"))
MAX_BATCH = 1024
MAX_SAMPLES = 10  # samples per text or clip in one request (the visitor demo allows fewer: demo_tasks.MAX_SAMPLES)
_used: set[str] = set()  # checkpoints this process has loaded (they stay warm in tm2t.api's cache)

Progress = Callable[[int, int], None]


class RequestError(ValueError):
    """The request as a whole is wrong (parameters, sizes); the message says which field."""


def _int(name, value, lo, hi=None):
    if not isinstance(value, int) or isinstance(value, bool) or value < lo or (hi is not None and value > hi):
        raise RequestError(f"{name} must be an integer from {lo}{f' to {hi}' if hi else ''}; got {value!r}")
    return value


def _number(name, value, lo):
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > lo:
        raise RequestError(f"{name} must be a number above {lo}; got {value!r}")
    return float(value)


def _request_ids(request_ids, n: int) -> list[str]:
    if request_ids is None:
        return [str(i) for i in range(n)]
    if not isinstance(request_ids, list) or len(request_ids) != n:
        raise RequestError(f"request_ids must be a list of {n} strings (one per input)")
    return [str(r) for r in request_ids]


def _batched(n: int, run_chunk, run_one, progress: Progress | None) -> list:
    """Results for inputs 0..n-1: chunk by chunk; a chunk the model refuses is re-run item by item, so only
    the offending items carry an error. Exceptions other than input errors propagate (they fail the task)."""
    from worker.tm2t.api import GenerationError, InputError

    out: list = []
    for start in range(0, n, CHUNK):
        idx = list(range(start, min(n, start + CHUNK)))
        try:
            out += [(r, None) for r in run_chunk(idx, start)]
        except (InputError, GenerationError, MotionFormatError):
            for i in idx:
                try:
                    out.append((run_one(i, start), None))
                except (InputError, GenerationError, MotionFormatError) as exc:
                    out.append((None, _strip_index(str(exc))))
        if progress:
            progress(len(out), n)
    return out


def _strip_index(message: str) -> str:
    """The api names inputs by their index in the call ('text 0: …'); per item that index is noise."""
    head, sep, rest = message.partition(": ")
    return rest if sep and head.split(" ")[0] in ("text", "clip") and head.split(" ")[-1].isdigit() else message


def generate(*, checkpoint: str, texts, request_ids=None, n_samples: int = 1, top_k: int | None = 100,
             temperature: float = 1.0, seed: int | None = None, max_tokens: int | None = 49,
             progress: Progress | None = None, worker: str = "") -> dict:
    """Every family's text→motion (TM2T and T2M-GPT checkpoints alike; ``worker.tm2t.api.generate`` routes).
    ``top_k`` None draws from the whole distribution (T2M-GPT's release); ``max_tokens`` None is the
    family's own limit (TM2T 49, T2M-GPT 50)."""
    from worker.tm2t import api

    if not isinstance(texts, list) or len(texts) > MAX_BATCH:
        raise RequestError(f"texts must be a list of at most {MAX_BATCH} strings")
    ids = _request_ids(request_ids, len(texts))
    _int("n_samples", n_samples, 1, MAX_SAMPLES)
    if top_k is not None:
        _int("top_k", top_k, 1)
    temperature = _number("temperature", temperature, 0)
    if seed is not None:
        _int("seed", seed, 0)
    t0 = time.perf_counter()
    result = {"task": "worker.generate", "checkpoint": checkpoint, "items": [], "model_seconds": 0.0,
              "worker": worker}
    pipe = api.pipeline(checkpoint, "text2motion")  # fails the task, naming the checkpoint, when missing
    _used.add(checkpoint)
    result.update(skeleton=pipe.skeleton.name, fps=float(pipe.skeleton.fps))
    params = {"checkpoint": checkpoint, "top_k": top_k, "temperature": temperature, "max_tokens": max_tokens}

    def chunk_seed(start):
        return None if seed is None else seed + start // CHUNK

    def run_chunk(idx, start):
        return api.generate([texts[i] for i in idx], n_samples, seed=chunk_seed(start), **params)

    def run_one(i, start):
        return api.generate([texts[i]], n_samples, seed=chunk_seed(start), **params)[0]

    for rid, (motions, error) in zip(ids, _batched(len(texts), run_chunk, run_one, progress)):
        result["items"].append({"request_id": rid, "motions": [encode_joints(m) for m in motions or []],
                                "error": error})
    result["model_seconds"] = round(time.perf_counter() - t0, 4)
    return result


def _clip_array(clip, k: int):
    if not isinstance(clip, dict):
        raise RequestError(f"clips[{k}] must be an object with request_id and joints or path")
    if "joints" in clip:
        return decode_joints(clip["joints"], name=f"clips[{k}].joints")
    if "path" in clip:
        from worker.render.preview import resolve_media_path

        return load_joints(resolve_media_path(str(clip["path"])), name=str(clip["path"]))[0]
    raise RequestError(f"clips[{k}] has neither joints nor path")


def describe(*, checkpoint: str, clips, method: str = "beam", beam_size: int = 2, top_k: int = 3,
             temperature: float = 1.0, seed: int | None = None, max_len: int = 30, n_samples: int = 1,
             realise: bool = False, progress: Progress | None = None, worker: str = "") -> dict:
    """Captions of a batch of clips. Each item has the model's own words (``raw_caption``, ``raw_captions``) and
    ``caption`` / ``captions``: the same words, realised as inflected English (worker/tm2t/realise.py) when
    ``realise``, else the model's words."""
    from worker.tm2t import api

    if not isinstance(clips, list) or len(clips) > MAX_BATCH:
        raise RequestError(f"clips must be a list of at most {MAX_BATCH} objects")
    if method not in api.METHODS:  # the decoding methods are tm2t.api's
        raise RequestError(f"method must be one of {', '.join(api.METHODS)}; got {method!r}")
    _int("beam_size", beam_size, 1, 16)
    _int("top_k", top_k, 1)
    _int("max_len", max_len, 3, 200)
    _int("n_samples", n_samples, 1, MAX_SAMPLES)
    if n_samples > 1 and method != "sample":
        raise RequestError(f"n_samples > 1 needs method 'sample' ({method} gives the same caption every time)")
    temperature = _number("temperature", temperature, 0)
    if not isinstance(realise, bool):
        raise RequestError(f"realise must be true or false; got {realise!r}")
    ids = _request_ids([c.get("request_id") if isinstance(c, dict) else None for c in clips], len(clips))
    t0 = time.perf_counter()
    api.pipeline(checkpoint, "motion2text")
    _used.add(checkpoint)
    arrays: list = []
    for k, clip in enumerate(clips):  # unreadable clips are per-item errors too
        try:
            arrays.append(_clip_array(clip, k))
        except (WireError, MotionFormatError, OSError, ValueError) as exc:
            if isinstance(exc, RequestError):
                raise
            arrays.append(exc)
    params = {"checkpoint": checkpoint, "method": method, "beam_size": beam_size, "max_len": max_len, "top_k": top_k,
              "temperature": temperature}
    n = len(clips)
    captions: list[list[str]] = [[] for _ in clips]
    errors: list = [None] * n
    for k in range(n_samples):  # one batched pass per sample, each with its own seed
        pass_seed = None if seed is None else seed + k

        def run_chunk(idx, start, pass_seed=pass_seed):
            if any(isinstance(arrays[i], Exception) for i in idx):
                raise api.InputError("a clip in this chunk could not be read")
            return api.describe([arrays[i] for i in idx], seed=pass_seed, **params)

        def run_one(i, start, pass_seed=pass_seed):
            if isinstance(arrays[i], Exception):
                raise api.InputError(str(arrays[i]))
            return api.describe([arrays[i]], seed=pass_seed, **params)[0]

        def report(done, total, k=k):
            if progress:
                progress(k * n + done, n_samples * n)

        for i, (words, error) in enumerate(_batched(n, run_chunk, run_one, report)):
            if words:
                captions[i].append(" ".join(words))
            elif errors[i] is None:
                errors[i] = error or "the model ended the caption before its first word"
    result = {"task": "worker.describe", "checkpoint": checkpoint, "items": [], "model_seconds": 0.0,
              "worker": worker}
    if realise:
        from worker.tm2t.realise import realise as realise_caption
    for rid, caps, error in zip(ids, captions, errors):
        shown = [realise_caption(c) for c in caps] if realise else list(caps)
        result["items"].append({"request_id": rid, "caption": shown[0] if shown else None, "captions": shown,
                                "raw_caption": caps[0] if caps else None, "raw_captions": caps,
                                "realised": bool(realise), "error": None if caps else error})
    result["model_seconds"] = round(time.perf_counter() - t0, 4)
    return result


def inventory(worker: str = "") -> dict:
    """What this worker can run: the usable checkpoints under its root (tokenizers and evaluators left out;
    a retrieval baseline serves both directions)."""
    from worker.tm2t import registry

    defaults = {registry.default_name("motion2text"), registry.default_name("text2motion"),
                registry.default_name("text2motion", family="t2mgpt")}  # each family's default names its presets
    listed = []
    for e in registry.discover().values():
        if e.kind in registry.generator_kinds():  # every family's generators (TM2T, T2M-GPT)
            listed.append({"name": e.name, "kind": e.kind, "family": e.family, "dataset": e.dataset,
                           "official": e.official, "default": e.name in defaults, "loaded": e.name in _used})
    return {"worker": worker, "root": str(registry.checkpoints_root()), "checkpoints": listed}
