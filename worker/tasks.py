"""Celery tasks of the `models` queue. Heavy imports (torch, pyrender) happen inside the tasks,
so a worker starts fast and the module stays importable anywhere."""
import time

from worker.celery_app import app


@app.task(name="worker.ping")
def ping() -> str:
    """Health check used by the backend's status page and the integration tests."""
    return "pong"


@app.task(name="worker.render_preview", bind=True)
def render_preview(self, joints_path: str, skeleton: str, out_prefix: str, formats=("mp4", "gif", "png"),
                   size: int = 480) -> list[str]:
    """Render a clip's previews. Paths are media-storage names (or absolute paths); the written files
    are returned in the same form as `out_prefix`. Reports PROGRESS {"done", "total"} while rendering."""
    from pathlib import Path

    import numpy as np

    from worker.render.preview import render_clip, resolve_media_path

    src = resolve_media_path(joints_path)
    prefix = resolve_media_path(out_prefix)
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
