"""Celery tasks of the model queues (interactive, batch, render: worker/celery_config.py). Heavy imports (torch, pyrender) happen inside the tasks,
so a worker starts fast and the module stays importable anywhere."""
import time

from celery import signals

from worker.celery_app import app


@app.task(name="worker.ping")
def ping() -> str:
    """Health check used by the backend's status page and the integration tests."""
    return "pong"


class MissingClip(FileNotFoundError):
    """The clip a render message names is not in this worker's media storage: the clip was deleted since, or the
    message came from another installation on the same Redis (give each its own MOTIONEVAL_INSTALLATION)."""


# throws: an expected failure, logged in one line without a traceback; the backend records its message.
@app.task(name="worker.render_preview", bind=True, throws=(MissingClip,))
def render_preview(self, joints_path: str, skeleton: str, out_prefix: str, formats=("mp4", "gif", "png"),
                   size: int = 480) -> list[str]:
    """Render a clip's previews. Paths are media-storage names (or absolute paths); the written files
    are returned in the same form as `out_prefix`. Reports PROGRESS {"done", "total"} while rendering."""
    from pathlib import Path

    import numpy as np

    from worker.render.preview import render_clip, resolve_media_path

    src = resolve_media_path(joints_path)
    prefix = resolve_media_path(out_prefix)
    if not Path(src).is_file():
        raise MissingClip(f"The clip file {joints_path} is not in this worker's media storage ({src}); it was "
                          "deleted, or the request came from another installation sharing this Redis.")
    joints = np.load(src, allow_pickle=False)
    last = [0.0]

    def progress(done: int, total: int):
        now = time.monotonic()
        if done == total or now - last[0] >= 0.25:  # a Redis write per frame would be wasteful
            last[0] = now
            self.update_state(state="PROGRESS", meta={"done": done, "total": total})

    written = render_clip(joints, skeleton, prefix, formats=tuple(formats), size=size, progress=progress)
    if Path(out_prefix).is_absolute():
        return written
    return [f"{out_prefix}{Path(p).suffix}" for p in written]


# --- generation (docs/generation.md has the JSON contract) ------------------------------------------------

TRANSIENT = ("OperationalError", "ConnectionError", "TimeoutError", "OutOfMemoryError")  # by name: no torch import
MAX_RETRIES = 3


def _run(task, body, **kwargs) -> dict:
    """Run a batch body, reporting PROGRESS; transient errors (the broker or a shared file briefly away, the GPU
    briefly full) are retried with exponential back-off, at most MAX_RETRIES times, anything else fails."""
    def report(done: int, total: int):
        task.update_state(state="PROGRESS", meta={"done": done, "total": total})

    try:
        return body(progress=report, worker=task.request.hostname or "", **kwargs)
    except Exception as exc:
        if type(exc).__name__ in TRANSIENT and task.request.retries < MAX_RETRIES:
            raise task.retry(exc=exc, countdown=2 ** (task.request.retries + 1), max_retries=MAX_RETRIES)
        raise


_heartbeat: list = []


@signals.worker_ready.connect
def _start_heartbeat(sender=None, **_):
    """Keep this worker's inventory entry fresh in Redis (worker/inventory.py): its queues and checkpoints."""
    from worker.inventory import Heartbeat

    queues = [q.name for q in sender.task_consumer.queues]
    _heartbeat.append(Heartbeat(app.conf.broker_url, sender.hostname, queues).start())



@signals.worker_process_init.connect
def _warm_models(**_):
    """Each pool process loads what its first task needs in the background as it starts: the default checkpoints
    (and spaCy) for model work, pyrender for previews; the first visitor or study batch would otherwise pay for it
    (several seconds on a small box)."""
    import sys
    import threading

    argv = sys.argv  # a forked pool process: its worker's command line names the queues (-Q a,b)
    queues = {q for i, a in enumerate(argv[:-1]) if a in ("-Q", "--queues") for q in argv[i + 1].split(",")}
    if "render" in queues:  # pyrender's import (~2 s) is paid now, not by the first preview
        threading.Thread(target=lambda: __import__("worker.render.preview"), daemon=True).start()
    if queues and not {"interactive", "batch"} & queues:
        return  # a render-only worker holds no model

    def warm():
        from worker import model_batches
        from worker.tm2t import registry

        try:
            model_batches.generate(checkpoint=registry.default_name("text2motion"), texts=["a person walks"], seed=0)
            from worker.motion.wire import encode_joints
            from worker.render.synthetic import walking_figure

            clips = [{"request_id": "0", "joints": encode_joints(walking_figure(n_frames=40))}]
            model_batches.describe(checkpoint=registry.default_name("motion2text"), clips=clips)
        except Exception as exc:  # noqa: BLE001 - no default checkpoint here: the first task says why
            import logging

            logging.getLogger(__name__).info("no warm-up: %s", exc)

    threading.Thread(target=warm, name="motioneval-warm", daemon=True).start()


@signals.worker_shutdown.connect
def _stop_heartbeat(**_):
    for beat in _heartbeat:
        beat.stop()


@app.task(name="worker.generate", bind=True)
def generate(self, checkpoint: str, texts: list, request_ids: list | None = None, n_samples: int = 1,
             top_k: int = 100, temperature: float = 1.0, seed: int | None = None, max_tokens: int = 49) -> dict:
    """Text → motion for a batch of texts; motions as int16-millimetre arrays (worker/motion/wire.py)."""
    from worker import model_batches

    return _run(self, model_batches.generate, checkpoint=checkpoint, texts=texts, request_ids=request_ids,
                n_samples=n_samples, top_k=top_k, temperature=temperature, seed=seed, max_tokens=max_tokens)


@app.task(name="worker.describe", bind=True)
def describe(self, checkpoint: str, clips: list, method: str = "beam", beam_size: int = 2, top_k: int = 3,
             temperature: float = 1.0, seed: int | None = None, max_len: int = 30, n_samples: int = 1,
             realise: bool = False) -> dict:
    """Motion → text for a batch of clips (inline arrays or media paths); one caption per clip, with the model's
    own words as raw_caption (caption is their realised form when `realise`)."""
    from worker import model_batches

    return _run(self, model_batches.describe, checkpoint=checkpoint, clips=clips, method=method,
                beam_size=beam_size, top_k=top_k, temperature=temperature, seed=seed, max_len=max_len,
                n_samples=n_samples, realise=realise)
