"""pyrender preview benchmark (EGL on Mesa llvmpipe, CPU only).

    .venv/bin/python bench/render.py [--frames 60] [--size 480]

Prints seconds per frame of the preview renderer with its directional shadow, against a baseline of
the same scene rendered without shadows in the same run, and the time to encode MP4, GIF and PNG.
"""
import argparse
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from worker.motion.skeleton import get_skeleton
from worker.render import preview
from worker.render.synthetic import walking_figure


def seconds_per_frame(scene, joints, flags) -> float:
    scene.flags = flags
    scene.render(joints[0])  # shader compile
    t = time.perf_counter()
    for frame in joints:
        scene.render(frame)
    return (time.perf_counter() - t) / len(joints)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", type=int, default=480)
    args = ap.parse_args()
    joints = walking_figure("humanml3d", args.frames, speed=0.6)
    pyrender = preview._import_pyrender()
    scene = preview._Scene(pyrender, joints.astype(float), get_skeleton("humanml3d"), args.size)
    try:
        import OpenGL.GL as gl

        renderer_name = gl.glGetString(gl.GL_RENDERER).decode()
        base = seconds_per_frame(scene, joints, pyrender.RenderFlags.NONE)
        shadows = seconds_per_frame(scene, joints, pyrender.RenderFlags.SHADOWS_DIRECTIONAL)
    finally:
        scene.close()
    with TemporaryDirectory() as tmp:
        t = time.perf_counter()
        paths = preview.render_clip(joints, "humanml3d", Path(tmp) / "clip", size=args.size)
        total = time.perf_counter() - t
        sizes = {Path(p).suffix[1:]: Path(p).stat().st_size for p in paths}
    print(f"pyrender {args.size}x{args.size}, {args.frames} frames, renderer: {renderer_name}")
    print(f"  baseline, no shadows        {base:.3f} s/frame")
    print(f"  preview, directional shadow {shadows:.3f} s/frame ({shadows / base:.2f}x baseline)")
    print(f"  render_clip end to end      {total:.2f} s for {args.frames} frames = {total / args.frames:.3f} s/frame "
          f"with encoding ({', '.join(f'{k} {v / 1024:.0f} KiB' for k, v in sizes.items())})")


if __name__ == "__main__":
    main()
