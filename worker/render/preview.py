"""Offscreen previews of a clip: MP4, GIF and a poster PNG, in the browser player's look
(worker/render/style.py, frontend/src/view.js): bones as cylinders capped by joint spheres in left/right/centre
colours, lit like the player (hemisphere + sun), an unlit ground with a grid that fades into the background,
a soft blob shadow under every joint and bone, and the same whole-motion camera framing.

Each frame is drawn once and goes to every format asked for: piped to ffmpeg for the MP4 as it is drawn,
halved for the GIF (at most 10 fps: every other frame of a 20 fps clip), the middle one kept for the poster.
The drawing is a few instanced OpenGL calls per frame on pyrender's EGL context (Mesa llvmpipe on the CPU): a
sphere and a cylinder mesh drawn once per joint / bone from per-instance endpoints, blob quads, a ground quad.
The floor's edges (grid lines, its border) are antialiased in its shader; the figure is drawn 4x multisampled
inside its own bounding box only, since llvmpipe's cost grows with every multisampled pixel (multisampling
the whole frame cost half again as much). pyrender's scene renderer, used before, took ~0.13 s a frame on
this box: about half in Python (uniforms, lights and state bound again for each of the 43 nodes, twice with
the shadow pass), most of the rest in its shadow map's 3x3 filtered lookups in every pixel. This takes ~6 ms
of CPU a frame.

Each thread that renders gets its own EGL context on first use and keeps it (EGL contexts cannot move between
threads; a new one costs ~0.15 s, mostly shader compilation), so a worker process pays that once.
Files are written under temporary names and renamed into place, the MP4 last, so a reader that sees the
MP4 sees every file of the render, each complete.
"""
import ctypes
import math
import os
import threading
from pathlib import Path

import numpy as np

from worker.motion.skeleton import get_skeleton
from worker.render.style import STYLE, bones, joint_side

FORMATS = ("mp4", "gif", "png")
GIF_MAX_FPS = 10.0
GIF_COLOURS = 128  # one palette for the whole GIF, taken from three of its frames (octree: median cut
# gave the soft shadow too few greys)
MSAA_SAMPLES = 4  # inside the figure's bounding box only (see the module doc)
GROUND_MARGIN = 0.5  # metres of background-coloured quad past the floor's edge, for its antialiasing
X264_PRESET = "veryfast"  # ~3x less CPU than x264's default for a file within 5 % of its size at CRF 15
# The player's lights (frontend/src/view.js): a hemisphere light (sky white, ground #8a8f99) and a sun.
HEMI_GROUND = "#8a8f99"
HEMI_INTENSITY = 1.6
SUN_INTENSITY = 1.8
SUN_OFFSET = (3.0, 8.0, 4.0)  # from the framed centre
METALNESS, ROUGHNESS = 0.05, 0.55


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


def _linear(rgb) -> np.ndarray:
    """sRGB -> linear (the player lights in linear space and writes sRGB, as three.js does)."""
    c = np.asarray(rgb, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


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


def perspective(fovy: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1 / math.tan(fovy / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1
    return m


def bone_pose(a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """Pose of a unit cylinder (along z, height 1, radius 1) spanning a -> b: what the bone vertex shader
    computes from the two endpoints (there along y)."""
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


def grid_cell(ground_half: float) -> float:
    """Grid spacing (m): 0.5 m cells, coarser on big grounds so far lines do not shimmer (as the player)."""
    return next((c for c in (0.5, 1, 2, 5, 10) if ground_half * 2 / c <= 48), 20)


# --- geometry ---------------------------------------------------------------------------------------
# The player's tessellation on software renderers (frontend/src/view.js): a joint is a few pixels across here.
SPHERE_SEGMENTS, SPHERE_RINGS, CYLINDER_SEGMENTS = 12, 8, 8


def _uv_sphere(segments: int = SPHERE_SEGMENTS, rings: int = SPHERE_RINGS):
    """Unit sphere: (positions = normals, triangle indices), counter-clockwise seen from outside."""
    theta, phi = np.meshgrid(np.linspace(0, np.pi, rings + 1), np.linspace(0, 2 * np.pi, segments + 1), indexing="ij")
    v = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a, b = (i * (segments + 1) + j).ravel(), ((i + 1) * (segments + 1) + j).ravel()
    return v, v, np.stack([a, b, a + 1, a + 1, b, b + 1], -1).astype(np.uint32).ravel()


def _cylinder(segments: int = CYLINDER_SEGMENTS):
    """Open unit cylinder along y (y in [-0.5, 0.5], radius 1): the joint spheres cap it."""
    ang = np.linspace(0, 2 * np.pi, segments + 1)[:-1]
    ring = np.stack([np.sin(ang), np.zeros(segments), np.cos(ang)], -1)
    pos = np.concatenate([ring + [0, -0.5, 0], ring + [0, 0.5, 0]])
    j = np.arange(segments)
    k = (j + 1) % segments
    return pos, np.concatenate([ring, ring]), np.stack([j, k, segments + j, segments + j, k, segments + k],
                                                         -1).astype(np.uint32).ravel()


# --- shaders ----------------------------------------------------------------------------------------
_MESH_VS = """#version 330 core
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 i_a;       // joint centre, or the bone's parent end
layout(location = 3) in vec3 i_b;       // the bone's child end (unused for joints)
layout(location = 4) in vec4 i_colour;  // linear rgb, radius
uniform mat4 u_view;
uniform mat4 u_proj;
uniform int u_bone;
out vec3 v_normal;
out vec3 v_world;
out vec3 v_colour;
out float v_depth;
void main() {
    float r = i_colour.w;
    vec3 p;
    vec3 n;
    if (u_bone == 1) {
        vec3 axis = i_b - i_a;
        float len = length(axis);
        vec3 y = len > 1e-9 ? axis / len : vec3(0.0, 1.0, 0.0);
        vec3 helper = abs(y.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
        vec3 x = normalize(cross(helper, y));
        vec3 z = cross(x, y);
        p = 0.5 * (i_a + i_b) + x * (a_pos.x * r) + y * (a_pos.y * max(len, 1e-6)) + z * (a_pos.z * r);
        n = x * a_normal.x + y * a_normal.y + z * a_normal.z;
    } else {
        p = i_a + a_pos * r;
        n = a_normal;
    }
    vec4 view = u_view * vec4(p, 1.0);
    gl_Position = u_proj * view;
    v_normal = n;
    v_world = p;
    v_colour = i_colour.rgb;
    v_depth = -view.z;
}
"""

# three.js's MeshStandardMaterial under a hemisphere light and a directional light, reduced to what the
# player uses: Lambert diffuse plus GGX specular from the sun, no tone mapping, sRGB out, then linear fog.
_MESH_FS = """#version 330 core
in vec3 v_normal;
in vec3 v_world;
in vec3 v_colour;
in float v_depth;
uniform vec3 u_eye;
uniform vec3 u_sun;
uniform vec3 u_sky;
uniform vec3 u_hemi_ground;
uniform vec3 u_light;    // hemisphere intensity, sun intensity, unused
uniform vec2 u_material; // metalness, roughness
uniform vec2 u_fog;      // near, far (view depth)
uniform vec3 u_fog_colour;
out vec4 colour;
const float PI = 3.14159265;
vec3 to_srgb(vec3 c) {
    return mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), c));
}
void main() {
    vec3 n = normalize(v_normal);
    vec3 v = normalize(u_eye - v_world);
    vec3 l = u_sun;
    float ndl = max(dot(n, l), 0.0);
    float ndv = abs(dot(n, v)) + 1e-5;
    vec3 h = normalize(l + v);
    float ndh = max(dot(n, h), 0.0);
    float vdh = max(dot(v, h), 0.0);
    float a2 = pow(u_material.y, 4.0);
    vec3 f0 = mix(vec3(0.04), v_colour, u_material.x);
    vec3 fresnel = f0 + (1.0 - f0) * pow(1.0 - vdh, 5.0);
    float d = a2 / (PI * pow(ndh * ndh * (a2 - 1.0) + 1.0, 2.0));
    float vis = 0.5 / (ndl * sqrt(a2 + (1.0 - a2) * ndv * ndv) + ndv * sqrt(a2 + (1.0 - a2) * ndl * ndl) + 1e-6);
    vec3 hemi = mix(u_hemi_ground, u_sky, 0.5 * n.y + 0.5) * u_light.x;
    vec3 c = v_colour * (1.0 - u_material.x) / PI * (hemi + u_light.y * ndl) + fresnel * (d * vis) * u_light.y * ndl;
    vec3 srgb = to_srgb(clamp(c, 0.0, 1.0));
    colour = vec4(mix(srgb, u_fog_colour, smoothstep(u_fog.x, u_fog.y, v_depth)), 1.0);
}
"""

_GROUND_VS = """#version 330 core
layout(location = 0) in vec2 a_xz;
uniform mat4 u_view;
uniform mat4 u_proj;
uniform float u_floor;
out vec2 v_xz;
out float v_depth;
void main() {
    vec4 view = u_view * vec4(a_xz.x, u_floor, a_xz.y, 1.0);
    gl_Position = u_proj * view;
    v_xz = a_xz;
    v_depth = -view.z;
}
"""

# Unlit, like the player's floor; grid lines one pixel wide (antialiased from the cell coordinates' screen
# derivatives), faded out where the cells get too small to draw. The quad reaches GROUND_MARGIN past the
# floor's edge, and the edge itself is antialiased the same way (no multisampling needed for it).
_GROUND_FS = """#version 330 core
in vec2 v_xz;
in float v_depth;
uniform vec2 u_grid_origin;
uniform float u_cell;
uniform vec2 u_ground_centre;
uniform float u_ground_half;
uniform vec3 u_ground;
uniform vec3 u_grid;
uniform vec2 u_fog;
uniform vec3 u_fog_colour;
out vec4 colour;
void main() {
    vec2 c = (v_xz - u_grid_origin) / u_cell;
    vec2 w = max(fwidth(c), vec2(1e-6));
    vec2 g = abs(fract(c + 0.5) - 0.5) / w;
    float line = (1.0 - min(min(g.x, g.y), 1.0)) * (1.0 - smoothstep(0.15, 0.5, max(w.x, w.y)));
    vec3 col = mix(u_ground, u_grid, line);
    vec2 inside = u_ground_half - abs(v_xz - u_ground_centre);  // metres to the floor's edge, < 0 beyond it
    float d = min(inside.x, inside.y);
    float cover = clamp(d / max(fwidth(d), 1e-6) + 0.5, 0.0, 1.0);
    col = mix(u_fog_colour, col, cover);
    colour = vec4(mix(col, u_fog_colour, smoothstep(u_fog.x, u_fog.y, v_depth)), 1.0);
}
"""

_BLOB_VS = """#version 330 core
layout(location = 0) in vec2 a_corner;
layout(location = 2) in vec3 i_blob;  // x, z, size
uniform mat4 u_view;
uniform mat4 u_proj;
uniform float u_floor;
out vec2 v_uv;
void main() {
    vec3 p = vec3(i_blob.x + a_corner.x * i_blob.z, u_floor, i_blob.y + a_corner.y * i_blob.z);
    gl_Position = u_proj * (u_view * vec4(p, 1.0));
    v_uv = a_corner;
}
"""

# The player's blob texture: a radial alpha falloff 1 -> 0.45 (half way) -> 0 (edge), black.
_BLOB_FS = """#version 330 core
in vec2 v_uv;
uniform float u_opacity;
out vec4 colour;
void main() {
    float r = 2.0 * length(v_uv);
    float a = r < 0.5 ? mix(1.0, 0.45, r / 0.5) : mix(0.45, 0.0, clamp((r - 0.5) / 0.5, 0.0, 1.0));
    colour = vec4(0.0, 0.0, 0.0, a * u_opacity);
}
"""


class _GLContext:
    """One EGL context per thread (pyrender's EGL platform), kept for the thread's life with what every clip
    shares: the three programs, the sphere, cylinder and quad meshes, the instance buffers, and a plain and a
    multisampled framebuffer per picture size. A new context costs ~0.15 s here (mostly llvmpipe compiling the
    shaders' machine code on the first draw), a sixth of a whole 96-frame preview: a worker pays it once."""

    def __init__(self):
        _import_pyrender()
        from OpenGL import GL as gl
        from pyrender.platforms import egl

        self.gl = gl
        self.platform = egl.EGLPlatform(1, 1, device=egl.get_device_by_index(int(os.environ.get("EGL_DEVICE_ID", "0"))))
        self.platform.init_context()
        self.platform.make_current()
        self.framebuffers: dict[int, tuple[int, int]] = {}
        self.mesh_prog = self._program(_MESH_VS, _MESH_FS)
        self.ground_prog = self._program(_GROUND_VS, _GROUND_FS)
        self.blob_prog = self._program(_BLOB_VS, _BLOB_FS)
        self.bone_loc = gl.glGetUniformLocation(self.mesh_prog, "u_bone")
        self.sphere = self._mesh(*_uv_sphere())
        self.bone = self._mesh(*_cylinder())
        self.ground_vao = gl.glGenVertexArrays(1)
        gl.glBindVertexArray(self.ground_vao)
        self.ground_buf = self._buffer(nbytes=4 * 8)
        self._attribute(0, 2, 8, 0)
        self.blob_vao = gl.glGenVertexArrays(1)
        gl.glBindVertexArray(self.blob_vao)
        self._buffer(np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]], np.float32))
        self._attribute(0, 2, 8, 0)
        self.blob_buf = self._buffer(nbytes=12)
        self._attribute(2, 3, 12, 0, divisor=1)
        gl.glFrontFace(gl.GL_CW)  # the projection is flipped vertically (rows top first), which mirrors winding
        gl.glBlendFunc(gl.GL_SRC_ALPHA, gl.GL_ONE_MINUS_SRC_ALPHA)
        gl.glPixelStorei(gl.GL_PACK_ALIGNMENT, 1)

    def _program(self, vs: str, fs: str) -> int:
        gl = self.gl
        prog = gl.glCreateProgram()
        shaders = []
        for src, kind in ((vs, gl.GL_VERTEX_SHADER), (fs, gl.GL_FRAGMENT_SHADER)):
            sh = gl.glCreateShader(kind)
            gl.glShaderSource(sh, src)
            gl.glCompileShader(sh)
            if not gl.glGetShaderiv(sh, gl.GL_COMPILE_STATUS):
                raise RuntimeError(f"preview shader does not compile: {gl.glGetShaderInfoLog(sh)!r}")
            gl.glAttachShader(prog, sh)
            shaders.append(sh)
        gl.glLinkProgram(prog)
        for sh in shaders:
            gl.glDeleteShader(sh)
        if not gl.glGetProgramiv(prog, gl.GL_LINK_STATUS):
            raise RuntimeError(f"preview shaders do not link: {gl.glGetProgramInfoLog(prog)!r}")
        return prog

    def _buffer(self, data: np.ndarray | None = None, nbytes: int = 0, target=None) -> int:
        gl = self.gl
        target = target or gl.GL_ARRAY_BUFFER
        buf = gl.glGenBuffers(1)
        gl.glBindBuffer(target, buf)
        if data is not None:
            data = np.ascontiguousarray(data)
            gl.glBufferData(target, data.nbytes, data, gl.GL_STATIC_DRAW)
        else:
            gl.glBufferData(target, nbytes, None, gl.GL_DYNAMIC_DRAW)
        return buf

    def _attribute(self, loc: int, size: int, stride: int, offset: int, divisor: int = 0):
        gl = self.gl
        gl.glVertexAttribPointer(loc, size, gl.GL_FLOAT, False, stride, ctypes.c_void_p(offset))
        gl.glEnableVertexAttribArray(loc)
        if divisor:
            gl.glVertexAttribDivisor(loc, divisor)

    def _mesh(self, positions, normals, indices):
        """An instanced mesh: (vao, index count, instance buffer of (a, b, colour + radius) per instance)."""
        gl = self.gl
        vao = gl.glGenVertexArrays(1)
        gl.glBindVertexArray(vao)
        self._buffer(np.hstack([positions, normals]).astype(np.float32))
        self._attribute(0, 3, 24, 0)
        self._attribute(1, 3, 24, 12)
        self._buffer(indices, target=gl.GL_ELEMENT_ARRAY_BUFFER)
        inst = self._buffer(nbytes=40)
        for loc, off, k in ((2, 0, 3), (3, 12, 3), (4, 24, 4)):
            self._attribute(loc, k, 40, off, divisor=1)
        return vao, len(indices), inst

    def framebuffer(self, size: int) -> tuple[int, int]:
        """(multisampled framebuffer to draw in, plain one to resolve into and read) for size x size."""
        if size not in self.framebuffers:
            gl = self.gl
            samples = min(MSAA_SAMPLES, int(gl.glGetIntegerv(gl.GL_MAX_SAMPLES)))
            pair = []
            for s in (samples, 0):
                fb = gl.glGenFramebuffers(1)
                gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, fb)
                attachments = [(gl.GL_COLOR_ATTACHMENT0, gl.GL_RGBA8)]
                if s:
                    attachments.append((gl.GL_DEPTH_ATTACHMENT, gl.GL_DEPTH_COMPONENT24))
                for attachment, fmt in attachments:
                    rb = gl.glGenRenderbuffers(1)
                    gl.glBindRenderbuffer(gl.GL_RENDERBUFFER, rb)
                    if s:
                        gl.glRenderbufferStorageMultisample(gl.GL_RENDERBUFFER, s, fmt, size, size)
                    else:
                        gl.glRenderbufferStorage(gl.GL_RENDERBUFFER, fmt, size, size)
                    gl.glFramebufferRenderbuffer(gl.GL_FRAMEBUFFER, attachment, gl.GL_RENDERBUFFER, rb)
                if gl.glCheckFramebufferStatus(gl.GL_FRAMEBUFFER) != gl.GL_FRAMEBUFFER_COMPLETE:
                    raise RuntimeError("the preview framebuffer is incomplete")
                pair.append(fb)
            self.framebuffers[size] = tuple(pair)
        return self.framebuffers[size]

    def uniforms(self, prog: int, **values):
        gl = self.gl
        gl.glUseProgram(prog)
        for name, raw in values.items():
            loc = gl.glGetUniformLocation(prog, name)
            if loc < 0:
                continue
            value = np.asarray(raw, dtype=np.float32)
            if value.shape == (4, 4):
                gl.glUniformMatrix4fv(loc, 1, True, value)
            elif value.ndim == 0:
                gl.glUniform1f(loc, float(value))
            else:
                {2: gl.glUniform2f, 3: gl.glUniform3f}[len(value)](loc, *map(float, value))

    def delete(self):
        """Destroy this context only: pyrender's `delete_context` also terminates the EGL display, which every
        context of the process shares."""
        from OpenGL import EGL

        dpy, context = self.platform._egl_display, self.platform._egl_context
        EGL.eglMakeCurrent(dpy, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
        EGL.eglDestroyContext(dpy, context)


_thread = threading.local()


def _context() -> _GLContext:
    ctx = getattr(_thread, "gl", None)
    if ctx is not None:
        try:
            ctx.platform.make_current()
            return ctx
        except Exception:  # noqa: BLE001 - e.g. a pyrender OffscreenRenderer in this process terminated the display
            _thread.gl = None
    ctx = _thread.gl = _GLContext()
    return ctx


def _drop_context():
    """Forget this thread's context after an error, so the next clip starts from a fresh one."""
    ctx = getattr(_thread, "gl", None)
    _thread.gl = None
    if ctx is not None:
        try:
            ctx.delete()
        except Exception:  # noqa: BLE001, S110 - a broken context: nothing more to release
            pass


class FrameRenderer:
    """Draws the frames of one clip at `size` x `size` on this thread's GL context: every frame's instance
    data, the camera and the ground are set up once; `render(f)` draws frame `f` and returns it as a new
    (size, size, 3) uint8 array, rows top first. Use it as a context manager (or call `close()`), in one thread."""

    def __init__(self, joints: np.ndarray, skeleton, size: int = 480):
        joints = np.asarray(joints, dtype=np.float64)
        self.size = size
        self.n_frames = len(joints)
        self._ctx = _context()
        try:
            self._setup(joints, skeleton)
        except BaseException:
            _drop_context()
            raise

    def _setup(self, joints: np.ndarray, skeleton):
        ctx, gl = self._ctx, self._ctx.gl
        self._ms_fb, self._fb = ctx.framebuffer(self.size)
        names = skeleton.joint_names if skeleton else [""] * joints.shape[1]
        bone_list = bones(skeleton) if skeleton else []
        colour = {s: _linear(_rgb(STYLE[s])) for s in ("left", "right", "centre")}
        lo, hi = joints.reshape(-1, 3).min(0), joints.reshape(-1, 3).max(0)
        floor = float(lo[1])

        # every frame's instance data, once: joints (a = b), bones (parent, child), shadow blobs (x, z, size)
        t, nj = joints.shape[:2]
        self._joint_inst = np.zeros((t, nj, 10), np.float32)
        self._joint_inst[:, :, 0:3] = self._joint_inst[:, :, 3:6] = joints
        self._joint_inst[:, :, 6:9] = [colour[joint_side(n)] for n in names]
        self._joint_inst[:, :, 9] = STYLE["joint_radius"]
        parent = np.array([a for a, _, _ in bone_list], int)
        child = np.array([b for _, b, _ in bone_list], int)
        self._bone_inst = np.zeros((t, len(bone_list), 10), np.float32)
        if bone_list:
            self._bone_inst[:, :, 0:3] = joints[:, parent]
            self._bone_inst[:, :, 3:6] = joints[:, child]
            self._bone_inst[:, :, 6:9] = [colour[side] for _, _, side in bone_list]
            self._bone_inst[:, :, 9] = STYLE["bone_radius"]
            casters = np.concatenate([joints, 0.5 * (joints[:, parent] + joints[:, child])], axis=1)
        else:
            casters = joints
        height = np.clip(casters[..., 1] - floor, 0, 1.8)  # higher parts cast wider, fainter blobs
        self._blob_inst = np.stack([casters[..., 0], casters[..., 2], 0.22 + 0.3 * height], -1).astype(np.float32)
        for buf, per_frame in ((ctx.sphere[2], self._joint_inst), (ctx.bone[2], self._bone_inst),
                               (ctx.blob_buf, self._blob_inst)):
            gl.glBindBuffer(gl.GL_ARRAY_BUFFER, buf)
            gl.glBufferData(gl.GL_ARRAY_BUFFER, max(1, per_frame[0].nbytes), None, gl.GL_DYNAMIC_DRAW)

        # the ground, as the player sizes it
        centre = (lo + hi) / 2
        radius = float(np.linalg.norm(frame_half(joints)))
        half = math.ceil(max(4.0, 2.4 * radius) / 0.5) * 0.5
        quad = np.ascontiguousarray((np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * (half + GROUND_MARGIN)
                                     + centre[[0, 2]]).astype(np.float32))
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, ctx.ground_buf)
        gl.glBufferSubData(gl.GL_ARRAY_BUFFER, 0, quad.nbytes, quad)

        # camera (flipped vertically, so glReadPixels returns rows top first) and lights
        pose = camera_pose(joints, 1.0)
        eye = pose[:3, 3]
        dist = float(np.linalg.norm(eye - centre))
        proj = np.diag([1.0, -1.0, 1.0, 1.0]) @ perspective(math.radians(STYLE["fov_deg"]), 1.0,
                                                            max(0.02, dist / 100), dist * 10 + 50)
        background = _rgb(STYLE["background"])
        common = {"u_view": np.linalg.inv(pose), "u_proj": proj, "u_floor": floor, "u_fog": (dist * 1.2, dist * 3.5),
                  "u_fog_colour": background}
        ctx.uniforms(ctx.mesh_prog, **common, u_eye=eye, u_sun=np.asarray(SUN_OFFSET) / np.linalg.norm(SUN_OFFSET),
                     u_sky=(1.0, 1.0, 1.0), u_hemi_ground=_linear(_rgb(HEMI_GROUND)),
                     u_light=(HEMI_INTENSITY, SUN_INTENSITY, 0.0), u_material=(METALNESS, ROUGHNESS))
        ctx.uniforms(ctx.ground_prog, **common, u_grid_origin=centre[[0, 2]] - half, u_cell=grid_cell(half),
                     u_ground_centre=centre[[0, 2]], u_ground_half=half, u_ground=_rgb(STYLE["ground"]),
                     u_grid=_rgb(STYLE["grid"]))
        self._boxes = self._figure_boxes(joints, proj @ common["u_view"])
        ctx.uniforms(ctx.blob_prog, **common, u_opacity=STYLE["shadow_opacity"] / 6)
        gl.glViewport(0, 0, self.size, self.size)
        gl.glClearColor(*background, 1.0)
        self._pixels = np.empty((self.size, self.size, 3), np.uint8)

    def _figure_boxes(self, joints: np.ndarray, view_proj: np.ndarray) -> np.ndarray:
        """(T, 4) int window rectangles x, y, width, height holding each frame's figure: the joints projected,
        padded by the joint radius at their depth and two pixels, clipped to the picture."""
        p = np.concatenate([joints, np.ones(joints.shape[:2] + (1,))], axis=-1) @ view_proj.T
        w = np.maximum(p[..., 3], 1e-6)
        x = (p[..., 0] / w + 1) / 2 * self.size
        y = (p[..., 1] / w + 1) / 2 * self.size
        focal = self.size / 2 / math.tan(math.radians(STYLE["fov_deg"]) / 2)
        pad = (STYLE["joint_radius"] * focal / w).max(axis=1) + 2
        lo = np.floor(np.stack([x.min(1), y.min(1)], -1) - pad[:, None])
        hi = np.ceil(np.stack([x.max(1), y.max(1)], -1) + pad[:, None])
        lo, hi = np.clip(lo, 0, self.size), np.clip(hi, 0, self.size)
        return np.concatenate([lo, hi - lo], axis=-1).astype(int)

    def render(self, f: int) -> np.ndarray:
        """Frame `f` of the clip as a new (size, size, 3) uint8 array."""
        try:
            return self._draw(f)
        except BaseException:
            _drop_context()
            raise

    def _floor(self):
        """The ground and the shadow: they lie under everything, so painted first and without depth."""
        ctx, gl = self._ctx, self._ctx.gl
        gl.glDisable(gl.GL_DEPTH_TEST)
        gl.glDisable(gl.GL_CULL_FACE)
        gl.glUseProgram(ctx.ground_prog)
        gl.glBindVertexArray(ctx.ground_vao)
        gl.glDrawArrays(gl.GL_TRIANGLE_FAN, 0, 4)
        gl.glEnable(gl.GL_BLEND)
        gl.glUseProgram(ctx.blob_prog)
        gl.glBindVertexArray(ctx.blob_vao)
        gl.glDrawArraysInstanced(gl.GL_TRIANGLE_FAN, 0, 4, self._blob_inst.shape[1])
        gl.glDisable(gl.GL_BLEND)

    def _draw(self, f: int) -> np.ndarray:
        """The floor in a plain framebuffer (its edges are antialiased in the shader); the figure, over the
        floor again, in the multisampled one with the scissor on its bounding box, resolved into the first."""
        ctx, gl = self._ctx, self._ctx.gl
        gl.glBindBuffer(gl.GL_ARRAY_BUFFER, ctx.blob_buf)
        gl.glBufferSubData(gl.GL_ARRAY_BUFFER, 0, self._blob_inst[f].nbytes, self._blob_inst[f])
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self._fb)
        gl.glClear(gl.GL_COLOR_BUFFER_BIT)
        self._floor()
        x, y, w, h = (int(v) for v in self._boxes[f])
        if w <= 0 or h <= 0:
            return self._read()
        gl.glBindFramebuffer(gl.GL_FRAMEBUFFER, self._ms_fb)
        gl.glEnable(gl.GL_SCISSOR_TEST)
        gl.glScissor(x, y, w, h)
        gl.glClear(gl.GL_COLOR_BUFFER_BIT | gl.GL_DEPTH_BUFFER_BIT)
        self._floor()
        gl.glEnable(gl.GL_DEPTH_TEST)
        gl.glEnable(gl.GL_CULL_FACE)
        gl.glUseProgram(ctx.mesh_prog)
        for bone, (vao, n_indices, inst), data in ((0, ctx.sphere, self._joint_inst[f]),
                                                   (1, ctx.bone, self._bone_inst[f])):
            if not len(data):
                continue
            gl.glBindBuffer(gl.GL_ARRAY_BUFFER, inst)
            gl.glBufferSubData(gl.GL_ARRAY_BUFFER, 0, data.nbytes, data)
            gl.glUniform1i(ctx.bone_loc, bone)
            gl.glBindVertexArray(vao)
            gl.glDrawElementsInstanced(gl.GL_TRIANGLES, n_indices, gl.GL_UNSIGNED_INT, None, len(data))
        # resolve the box's samples into the plain framebuffer and read the picture back
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self._ms_fb)
        gl.glBindFramebuffer(gl.GL_DRAW_FRAMEBUFFER, self._fb)
        gl.glBlitFramebuffer(x, y, x + w, y + h, x, y, x + w, y + h, gl.GL_COLOR_BUFFER_BIT, gl.GL_NEAREST)
        gl.glDisable(gl.GL_SCISSOR_TEST)
        return self._read()

    def _read(self) -> np.ndarray:
        gl = self._ctx.gl
        gl.glBindFramebuffer(gl.GL_READ_FRAMEBUFFER, self._fb)
        gl.glReadPixels(0, 0, self.size, self.size, gl.GL_RGB, gl.GL_UNSIGNED_BYTE, self._pixels)
        return self._pixels.copy()

    def close(self):
        """Nothing to free per clip: the thread's context and buffers serve the next clip."""
        self._joint_inst = self._bone_inst = self._blob_inst = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --- encoding ---------------------------------------------------------------------------------------
def _half(img: np.ndarray) -> np.ndarray:
    """Half-size GIF frames (2x2 box filter): a GIF of full-size frames is several times the MP4."""
    h, w = img.shape[0] // 2 * 2, img.shape[1] // 2 * 2
    a = img[:h, :w].reshape(h // 2, 2, w // 2, 2, 3)
    s = a[:, 0, :, 0].astype(np.uint16)
    s += a[:, 1, :, 0]
    s += a[:, 0, :, 1]
    s += a[:, 1, :, 1]
    s += 2
    s >>= 2
    return s.astype(np.uint8)


def _write_gif(path: str, frames: list, duration_ms: float):
    """One palette for every frame (from the first, middle and last), no dithering: the picture has few
    colours, and a shared palette keeps the frames from flickering and the file small."""
    from PIL import Image

    sample = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]], axis=0)
    palette = Image.fromarray(sample).quantize(GIF_COLOURS, method=Image.Quantize.FASTOCTREE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=round(duration_ms), loop=0)


class _Mp4:
    """Frames piped to ffmpeg (imageio-ffmpeg's bundled binary) as they are drawn: it encodes on the other
    core while the next frame renders."""

    def __init__(self, path: str, size: int, fps: float):
        import imageio_ffmpeg

        self.writer = imageio_ffmpeg.write_frames(
            path, (size, size), fps=fps, codec="libx264", quality=7, pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
            macro_block_size=16, ffmpeg_log_level="error",
            output_params=["-preset", X264_PRESET, "-movflags", "+faststart"])
        self.writer.send(None)

    def add(self, frame: np.ndarray):
        self.writer.send(frame)

    def close(self):
        self.writer.close()


def render_clip(joints, skeleton, out_prefix, *, formats=FORMATS, size: int = 480, progress=None,
                fps: float | None = None) -> list[str]:
    """Render (T, J, 3) joints (metres) to `out_prefix`.mp4/.gif/.png; returns the written paths.

    `skeleton` is a name ("humanml3d", "kit") or a Skeleton; `progress(done, total)` is called after
    each rendered frame. The poster PNG is the middle frame. Every frame is drawn once, only the frames the
    formats need (all for the MP4, every n-th for the GIF, the middle one for the poster)."""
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
    gif_step = max(1, math.ceil(fps / GIF_MAX_FPS))
    wanted = set()
    if "mp4" in formats:
        wanted.update(range(n))
    if "gif" in formats:
        wanted.update(range(0, n, gif_step))
    if "png" in formats:
        wanted.add(poster)
    todo = sorted(wanted)

    token = f"{os.getpid()}-{os.urandom(4).hex()}"
    final = {ext: f"{out_prefix}.{ext}" for ext in FORMATS if ext in formats}
    temp = {ext: f"{out_prefix}.{token}.part.{ext}" for ext in final}
    gif_frames, poster_frame, mp4 = [], None, None
    try:
        with FrameRenderer(joints, sk, size) as renderer:
            if "mp4" in final:
                mp4 = _Mp4(temp["mp4"], size, fps)
            for i, f in enumerate(todo):
                frame = renderer.render(f)
                if mp4 is not None:
                    mp4.add(frame)
                if "gif" in final and f % gif_step == 0:
                    gif_frames.append(_half(frame))
                if f == poster:
                    poster_frame = frame
                if progress:
                    progress(i + 1, len(todo))
        if mp4 is not None:
            mp4.close()
            mp4 = None
        if "png" in final:
            from PIL import Image

            Image.fromarray(poster_frame).save(temp["png"], format="PNG")
        if "gif" in final:
            _write_gif(temp["gif"], gif_frames, 1000 * gif_step / fps)
        for ext in ("png", "gif", "mp4"):  # the MP4 last: its presence means the preview is complete
            if ext in final:
                os.replace(temp[ext], final[ext])
    finally:
        if mp4 is not None:
            try:
                mp4.close()
            except Exception:  # noqa: BLE001, S110 - already failing; the temporary file goes below
                pass
        for path in temp.values():
            Path(path).unlink(missing_ok=True)
    return [final[ext] for ext in FORMATS if ext in final]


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
