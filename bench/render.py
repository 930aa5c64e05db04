"""Preview rendering benchmark (EGL on Mesa llvmpipe, CPU only): today's path against the path it replaced.

    .venv/bin/python bench/render.py [--frames 96] [--size 480] [--repeat 3]

Renders one walking clip to MP4 + GIF + PNG with `worker.render.preview.render_clip` and with the previous
implementation (kept below as `before_render_clip`: pyrender's scene renderer, one node per joint and bone, a
directional shadow map, then imageio encoding of the collected frames; run in a child process, warm),
interleaved `--repeat` times, and prints the median wall time and CPU time (threads and ffmpeg included) of
each, the ratios, and what the new path spends drawing (ms per frame, from a bare `FrameRenderer` loop)
against encoding, and the one-off cost of a process's first render. Each line carries the 1-minute load
average taken before it: this 2-core box is shared, and software rendering competes for both cores.
"""
import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from worker.motion.skeleton import get_skeleton
from worker.render import preview
from worker.render.style import STYLE, bones, joint_side
from worker.render.synthetic import walking_figure


# --- the path before (worker/render/preview.py at c8b238b..fbf2c10), kept to measure against --------------
def _grid_texture(size_m: float, cell_m: float = 0.5, px_per_cell: int = 32) -> np.ndarray:
    cells = max(1, round(size_m / cell_m))
    n = cells * px_per_cell
    img = np.empty((n, n, 3), np.uint8)
    img[:] = (preview._rgb(STYLE["ground"]) * 255).astype(np.uint8)
    line = (preview._rgb(STYLE["grid"]) * 255).astype(np.uint8)
    idx = np.arange(n) % px_per_cell == 0
    img[idx, :] = line
    img[:, idx] = line
    return img


class _BeforeScene:
    def __init__(self, pyrender, joints: np.ndarray, skeleton, size: int):
        import trimesh

        rgb = preview._rgb
        self.scene = pyrender.Scene(bg_color=np.append(rgb(STYLE["background"]), 1.0), ambient_light=[0.35] * 3)
        lo, hi = joints.reshape(-1, 3).min(0), joints.reshape(-1, 3).max(0)
        centre = (lo + hi) / 2
        half = preview.frame_half(joints)
        extent = math.ceil(max(4.0, 2.4 * float(np.linalg.norm(half))) / 0.5) * 0.5 * 2
        tex = pyrender.Texture(source=_grid_texture(extent), source_channels="RGB")
        ground_mat = pyrender.MetallicRoughnessMaterial(baseColorTexture=tex, metallicFactor=0.0, roughnessFactor=1.0)
        e = extent / 2
        quad = np.array([[-e, 0, -e], [e, 0, -e], [e, 0, e], [-e, 0, e]]) + [centre[0], lo[1], centre[2]]
        prim = pyrender.Primitive(positions=quad, normals=np.tile([0, 1.0, 0], (4, 1)),
                                  texcoord_0=np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]),
                                  indices=np.array([[0, 2, 1], [0, 3, 2]]), material=ground_mat)
        self.scene.add(pyrender.Mesh([prim]))
        mats = {side: pyrender.MetallicRoughnessMaterial(baseColorFactor=np.append(rgb(STYLE[side]), 1.0),
                                                         metallicFactor=0.05, roughnessFactor=0.55)
                for side in ("left", "right", "centre")}
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=STYLE["joint_radius"])
        cylinder = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=12)
        spheres = {s: pyrender.Mesh.from_trimesh(sphere, material=m) for s, m in mats.items()}
        cylinders = {s: pyrender.Mesh.from_trimesh(cylinder, material=m) for s, m in mats.items()}
        self.joint_nodes = [self.scene.add(spheres[joint_side(n)]) for n in skeleton.joint_names]
        self.bones = bones(skeleton)
        self.bone_nodes = [self.scene.add(cylinders[side]) for _, _, side in self.bones]
        sun = pyrender.DirectionalLight(color=np.ones(3), intensity=3.0)
        self.scene.add(sun, pose=preview.look_at(centre + np.array([3.0, 8.0, 4.0]), centre))
        cam = pyrender.PerspectiveCamera(yfov=math.radians(STYLE["fov_deg"]), aspectRatio=1.0)
        self.scene.add(cam, pose=preview.camera_pose(joints, 1.0))
        self.renderer = pyrender.OffscreenRenderer(size, size)
        self.flags = pyrender.RenderFlags.SHADOWS_DIRECTIONAL

    def render(self, frame: np.ndarray) -> np.ndarray:
        for node, p in zip(self.joint_nodes, frame):
            pose = np.eye(4)
            pose[:3, 3] = p
            self.scene.set_pose(node, pose)
        for node, (a, b, _side) in zip(self.bone_nodes, self.bones):
            self.scene.set_pose(node, preview.bone_pose(frame[a], frame[b], STYLE["bone_radius"]))
        color, _depth = self.renderer.render(self.scene, flags=self.flags)
        return color

    def close(self):
        self.renderer.delete()


def _before_half(img: np.ndarray) -> np.ndarray:
    h, w = img.shape[0] // 2 * 2, img.shape[1] // 2 * 2
    return img[:h, :w].reshape(h // 2, 2, w // 2, 2, 3).mean(axis=(1, 3)).astype(np.uint8)


def before_render_clip(joints, skeleton, out_prefix, *, size: int = 480) -> list[str]:
    """MP4 + GIF + PNG the way the previous preview.render_clip made them."""
    import imageio.v2 as imageio

    joints = np.asarray(joints, dtype=np.float64)
    sk = get_skeleton(skeleton)
    fps = float(sk.fps)
    n = len(joints)
    scene = _BeforeScene(preview._import_pyrender(), joints, sk, size)
    try:
        frames = [scene.render(joints[f]) for f in range(n)]
    finally:
        scene.close()
    paths = [f"{out_prefix}.mp4", f"{out_prefix}.gif", f"{out_prefix}.png"]
    imageio.mimwrite(paths[0], frames, fps=fps, codec="libx264", quality=7, macro_block_size=16,
                     pixelformat="yuv420p", output_params=["-movflags", "+faststart"])
    step = max(1, math.ceil(fps / preview.GIF_MAX_FPS))
    imageio.mimwrite(paths[1], [_before_half(frames[f]) for f in range(0, n, step)], format="GIF",
                     duration=1000 * step / fps, loop=0)
    imageio.imwrite(paths[2], frames[n // 2])
    return paths


# --- the benchmark ------------------------------------------------------------------------------------------
def load() -> str:
    return f"load {os.getloadavg()[0]:.1f}"


def cpu_seconds() -> float:
    """CPU time of this process (all its threads: llvmpipe rasterises on its own) and of its waited-for children
    (ffmpeg): less at the mercy of the other jobs on the box than the wall time."""
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def timed(fn) -> tuple[float, float, dict]:
    t, c = time.perf_counter(), cpu_seconds()
    paths = fn()
    return (time.perf_counter() - t, cpu_seconds() - c,
            {Path(p).suffix[1:]: Path(p).stat().st_size for p in paths})


def _before_in_child(frames: int, size: int, out: str) -> tuple[float, float, dict]:
    """One render the old way, in a process of its own: pyrender's OffscreenRenderer.delete() terminates the EGL
    display every context of its process shares, which would cost the new path its kept context."""
    joints = walking_figure("humanml3d", frames, speed=0.6)
    return timed(lambda: before_render_clip(joints, "humanml3d", out, size=size))


def main() -> None:
    import multiprocessing

    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--size", type=int, default=480)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    joints = walking_figure("humanml3d", args.frames, speed=0.6)
    runs = {"before": [], "now": []}
    cpu = {"before": [], "now": []}
    sizes = {}
    with TemporaryDirectory() as tmp, multiprocessing.get_context("spawn").Pool(1) as old_way:
        old_way.apply(_before_in_child, (4, args.size, f"{tmp}/warm-before"))  # its imports, ffmpeg's first start
        # the first render of a process pays for importing pyrender (trimesh, scipy) and for the EGL context
        # and its shaders; a render worker pays it once
        t = time.perf_counter()
        preview.render_clip(joints[:4], "humanml3d", Path(tmp) / "warm", size=args.size)
        first = time.perf_counter() - t
        for r in range(args.repeat):
            for name in ("before", "now"):
                before_load = load()
                if name == "before":
                    seconds, cpu_s, sizes[name] = old_way.apply(_before_in_child,
                                                                (args.frames, args.size, f"{tmp}/before"))
                else:
                    seconds, cpu_s, sizes[name] = timed(lambda: preview.render_clip(
                        joints, "humanml3d", Path(tmp) / "now", size=args.size))
                runs[name].append(seconds)
                cpu[name].append(cpu_s)
                print(f"  run {r + 1} {name:6s} {seconds:6.2f} s wall, {cpu_s:6.2f} CPU-s  ({before_load})", flush=True)
        t = time.perf_counter()
        with preview.FrameRenderer(joints, get_skeleton("humanml3d"), args.size) as renderer:
            setup = time.perf_counter() - t
            gl = renderer._ctx.gl
            gl_renderer = gl.glGetString(gl.GL_RENDERER).decode()
            t = time.perf_counter()
            for f in range(len(joints)):
                renderer.render(f)
            draw = (time.perf_counter() - t) / len(joints)
    before, now = statistics.median(runs["before"]), statistics.median(runs["now"])
    cpu_before, cpu_now = statistics.median(cpu["before"]), statistics.median(cpu["now"])
    kib = {k: ", ".join(f"{e} {v / 1024:.0f} KiB" for e, v in s.items()) for k, s in sizes.items()}
    print(f"{args.frames}-frame HumanML3D clip, {args.size}x{args.size}, MP4 + GIF + PNG, median of {args.repeat} "
          f"({load()} at the end; {gl_renderer})")
    print(f"  before (pyrender scene, shadow map)  {before:6.2f} s = {before / args.frames * 1000:4.0f} ms/frame, "
          f"{cpu_before:6.2f} CPU-s  ({kib['before']})")
    print(f"  now (instanced GL, one draw/frame)   {now:6.2f} s = {now / args.frames * 1000:4.0f} ms/frame, "
          f"{cpu_now:6.2f} CPU-s  ({kib['now']})")
    print(f"  ratio before / now                   {before / now:6.1f}x wall, {cpu_before / cpu_now:.1f}x CPU")
    print(f"  now: set-up {setup * 1000:.0f} ms, drawing {draw * 1000:.1f} ms/frame ({draw * args.frames:.2f} s), "
          f"the rest (encoding, files) {max(0.0, now - setup - draw * args.frames):.2f} s; the process's first "
          f"render (4 frames) {first:.2f} s: imports, EGL context, shader compilation")


if __name__ == "__main__":
    main()
