"""Offscreen pyrender previews of a clip: MP4, GIF and a poster PNG, in the browser player's look
(worker/render/style.py): capsule bones and sphere joints in left/right/centre colours, a grid on the
ground with a soft shadow, and the same whole-motion camera framing.

Runs on the CPU through EGL (Mesa llvmpipe). The renderer is created, used and deleted in the calling
thread: EGL contexts cannot move between threads.
"""
import math
import os
from pathlib import Path

import numpy as np

from worker.motion.skeleton import get_skeleton
from worker.render.style import STYLE, bones, joint_side

FORMATS = ("mp4", "gif", "png")
GIF_MAX_FPS = 10.0


def _import_pyrender():
    # EGL must be chosen before PyOpenGL loads; pyrender 0.1.45 still uses np.infty (gone in NumPy 2).
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if not hasattr(np, "infty"):
        np.infty = np.inf
    import pyrender

    return pyrender


def _rgb(hex_colour: str) -> np.ndarray:
    h = hex_colour.lstrip("#")
    return np.array([int(h[i:i + 2], 16) / 255 for i in (0, 2, 4)])


# --- camera framing: the same rules as frontend/src/view.js ---------------------------------------
def frame_half(joints: np.ndarray) -> np.ndarray:
    lo, hi = joints.reshape(-1, 3).min(0), joints.reshape(-1, 3).max(0)
    return np.maximum(0.45, (hi - lo) / 2 + 0.15)


def default_azimuth(joints: np.ndarray) -> float:
    d = joints[-1, 0] - joints[0, 0]
    if math.hypot(d[0], d[2]) < 0.75:
        return math.radians(STYLE["azimuth_deg"])
    return math.atan2(d[0], d[2]) + math.radians(65)


def fit_distance(half, direction, v_half: float, aspect: float) -> float:
    """Distance along `direction` (target -> camera) at which a box of half extents `half` fits."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    world_up = np.array([0, 0, 1.0]) if abs(d[1]) > 0.999 else np.array([0, 1.0, 0])
    right = np.cross(world_up, d)
    right /= np.linalg.norm(right)
    up = np.cross(d, right)
    tv = math.tan(v_half)
    th = tv * aspect
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    z = corners @ d
    return float(np.max(np.maximum(z + np.abs(corners @ right) / th, z + np.abs(corners @ up) / tv)))


def camera_pose(joints: np.ndarray, aspect: float = 1.0) -> np.ndarray:
    lo, hi = joints.reshape(-1, 3).min(0), joints.reshape(-1, 3).max(0)
    target = (lo + hi) / 2
    az, el = default_azimuth(joints), math.radians(STYLE["elevation_deg"])
    direction = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
    dist = fit_distance(frame_half(joints), direction, math.radians(STYLE["fov_deg"]) / 2, aspect) * 1.04
    return look_at(target + dist * direction, target)


def look_at(eye, target) -> np.ndarray:
    """4x4 camera-to-world pose (OpenGL convention: the camera looks down its -z)."""
    forward = np.asarray(target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0, 1.0, 0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = right, up, -forward, eye
    return pose


def bone_pose(a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Pose of a unit cylinder (along z, height 1, radius 1) spanning a -> b."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-9 else np.array([0, 0, 1.0])
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x * radius, y * radius, z * max(length, 1e-6)
    pose[:3, 3] = (a + b) / 2
    return pose


def _grid_texture(size_m: float, cell_m: float = 0.5, px_per_cell: int = 32) -> np.ndarray:
    cells = max(1, round(size_m / cell_m))
    n = cells * px_per_cell
    img = np.empty((n, n, 3), np.uint8)
    img[:] = (_rgb(STYLE["ground"]) * 255).astype(np.uint8)
    line = (_rgb(STYLE["grid"]) * 255).astype(np.uint8)
    idx = np.arange(n) % px_per_cell == 0
    img[idx, :] = line
    img[:, idx] = line
    return img


class _Scene:
    def __init__(self, pyrender, joints: np.ndarray, skeleton, size: int):
        import trimesh

        self.pr = pyrender
        self.scene = pyrender.Scene(bg_color=np.append(_rgb(STYLE["background"]), 1.0), ambient_light=[0.35] * 3)
        lo, hi = joints.reshape(-1, 3).min(0), joints.reshape(-1, 3).max(0)
        centre = (lo + hi) / 2
        half = frame_half(joints)
        # ground: one textured quad with a 0.5 m grid
        extent = math.ceil(max(4.0, 2.4 * float(np.linalg.norm(half))) / 0.5) * 0.5 * 2
        tex = pyrender.Texture(source=_grid_texture(extent), source_channels="RGB")
        ground_mat = pyrender.MetallicRoughnessMaterial(baseColorTexture=tex, metallicFactor=0.0, roughnessFactor=1.0)
        e = extent / 2
        quad = np.array([[-e, 0, -e], [e, 0, -e], [e, 0, e], [-e, 0, e]]) + [centre[0], lo[1], centre[2]]
        prim = pyrender.Primitive(positions=quad, normals=np.tile([0, 1.0, 0], (4, 1)),
                                  texcoord_0=np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]),
                                  indices=np.array([[0, 2, 1], [0, 3, 2]]), material=ground_mat)
        self.scene.add(pyrender.Mesh([prim]))
        # skeleton: one sphere and one cylinder mesh per side, many nodes each
        mats = {side: pyrender.MetallicRoughnessMaterial(baseColorFactor=np.append(_rgb(STYLE[side]), 1.0),
                                                         metallicFactor=0.05, roughnessFactor=0.55)
                for side in ("left", "right", "centre")}
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=STYLE["joint_radius"])
        cylinder = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=12)
        spheres = {s: pyrender.Mesh.from_trimesh(sphere, material=m) for s, m in mats.items()}
        cylinders = {s: pyrender.Mesh.from_trimesh(cylinder, material=m) for s, m in mats.items()}
        names = skeleton.joint_names if skeleton else [""] * joints.shape[1]
        self.joint_nodes = [self.scene.add(spheres[joint_side(n)]) for n in names]
        self.bones = bones(skeleton) if skeleton else []
        self.bone_nodes = [self.scene.add(cylinders[side]) for _, _, side in self.bones]
        # light from above and behind the camera's shoulder, like the player's sun
        sun = pyrender.DirectionalLight(color=np.ones(3), intensity=3.0)
        self.scene.add(sun, pose=look_at(centre + np.array([3.0, 8.0, 4.0]), centre))
        cam = pyrender.PerspectiveCamera(yfov=math.radians(STYLE["fov_deg"]), aspectRatio=1.0)
        self.scene.add(cam, pose=camera_pose(joints, 1.0))
        self.renderer = pyrender.OffscreenRenderer(size, size)
        self.flags = pyrender.RenderFlags.SHADOWS_DIRECTIONAL

    def render(self, frame: np.ndarray) -> np.ndarray:
        for node, p in zip(self.joint_nodes, frame):
            pose = np.eye(4)
            pose[:3, 3] = p
            self.scene.set_pose(node, pose)
        for node, (a, b, _side) in zip(self.bone_nodes, self.bones):
            self.scene.set_pose(node, bone_pose(frame[a], frame[b], STYLE["bone_radius"]))
        color, _depth = self.renderer.render(self.scene, flags=self.flags)
        return color

    def close(self):
        self.renderer.delete()


def render_clip(joints, skeleton, out_prefix, *, formats=FORMATS, size: int = 480, progress=None,
                fps: float | None = None) -> list[str]:
    """Render (T, J, 3) joints (metres) to `out_prefix`.mp4/.gif/.png; returns the written paths.

    `skeleton` is a name ("humanml3d", "kit") or a Skeleton; `progress(done, total)` is called after
    each rendered frame. The poster PNG is the middle frame."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[2] != 3 or len(joints) == 0:
        raise ValueError(f"joints must have shape (frames, joints, 3) with at least one frame, got {joints.shape}")
    if not np.isfinite(joints).all():
        raise ValueError("joints contain NaN or infinite values")
    unknown = set(formats) - set(FORMATS)
    if unknown or not formats:
        raise ValueError(f"formats must be a non-empty subset of {FORMATS}, got {list(formats)}")
    sk = get_skeleton(skeleton)
    if sk.n_joints != joints.shape[1]:
        raise ValueError(f"{sk.name} has {sk.n_joints} joints but the clip has {joints.shape[1]}")
    fps = float(fps or sk.fps)
    size = max(16, round(size / 16) * 16)  # H.264 wants multiples of 16
    out_prefix = Path(out_prefix)
    out_prefix.parent.mkdir(parents=True, exist_ok=True)

    n = len(joints)
    poster = n // 2
    needs_all = "mp4" in formats or "gif" in formats
    todo = range(n) if needs_all else [poster]
    pyrender = _import_pyrender()
    scene = _Scene(pyrender, joints, sk, size)
    frames = {}
    try:
        for i, f in enumerate(todo):
            frames[f] = scene.render(joints[f])
            if progress:
                progress(i + 1, len(todo))
    finally:
        scene.close()

    import imageio.v2 as imageio

    written = []
    if "mp4" in formats:
        path = f"{out_prefix}.mp4"
        imageio.mimwrite(path, [frames[f] for f in range(n)], fps=fps, codec="libx264", quality=7,
                         macro_block_size=16, pixelformat="yuv420p", output_params=["-movflags", "+faststart"])
        written.append(path)
    if "gif" in formats:
        path = f"{out_prefix}.gif"
        step = max(1, math.ceil(fps / GIF_MAX_FPS))
        small = [_half(frames[f]) for f in range(0, n, step)]
        imageio.mimwrite(path, small, format="GIF", duration=1000 * step / fps, loop=0)
        written.append(path)
    if "png" in formats:
        path = f"{out_prefix}.png"
        imageio.imwrite(path, frames[poster])
        written.append(path)
    return written


def _half(img: np.ndarray) -> np.ndarray:
    """Half-size GIF frames: a GIF of full-size frames is several times the MP4."""
    h, w = img.shape[0] // 2 * 2, img.shape[1] // 2 * 2
    return img[:h, :w].reshape(h // 2, 2, w // 2, 2, 3).mean(axis=(1, 3)).astype(np.uint8)


def media_root() -> Path:
    """The shared media folder, found the way backend/settings.py finds it (the worker has no Django)."""
    if os.environ.get("MEDIA_ROOT"):
        return Path(os.environ["MEDIA_ROOT"])
    var = os.environ.get("MOTIONEVAL_VAR") or Path(__file__).resolve().parents[2] / "var"
    return Path(var) / "media"


def resolve_media_path(name: str) -> Path:
    """A media-storage name (relative) or an absolute path -> a path on this machine."""
    p = Path(name)
    if p.is_absolute():
        return p
    root = media_root().resolve()
    full = (root / p).resolve()
    if root not in full.parents:
        raise ValueError(f"{name!r} points outside the media folder")
    return full
