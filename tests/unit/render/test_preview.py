import math
from pathlib import Path

import numpy as np
import pytest

from worker.render import preview
from worker.render.style import STYLE
from worker.render.synthetic import walking_figure


def test_bone_pose_maps_the_unit_cylinder_onto_the_bone():
    a, b = np.array([0.1, 1.0, 0.2]), np.array([0.4, 0.6, 0.2])
    pose = preview.bone_pose(a, b, 0.02)
    ends = pose @ np.array([[0, 0, -0.5, 1], [0, 0, 0.5, 1]]).T
    assert np.allclose(ends[:3].T, [a, b])
    assert np.isclose(np.linalg.norm(pose[:3, 0]), 0.02) and np.isclose(np.linalg.norm(pose[:3, 1]), 0.02)


def test_fit_distance_fits_every_corner_in_the_frustum():
    half = np.array([2.0, 0.9, 0.5])
    direction = np.array([0.3, 0.4, 0.8])
    d = preview.fit_distance(half, direction, math.radians(20), 4 / 3)
    eye = d * direction / np.linalg.norm(direction)
    pose = preview.look_at(eye, np.zeros(3))
    view = np.linalg.inv(pose)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    cam = (view @ np.c_[corners, np.ones(8)].T).T
    x, y = cam[:, 0] / -cam[:, 2], cam[:, 1] / -cam[:, 2]
    tv = math.tan(math.radians(20))
    assert np.all(np.abs(y) <= tv + 1e-9) and np.all(np.abs(x) <= tv * 4 / 3 + 1e-9)
    assert np.isclose(max(np.abs(y).max() / tv, np.abs(x).max() / (tv * 4 / 3)), 1.0)  # tight


def test_default_view_looks_across_a_walk():
    walk = walking_figure("humanml3d", 60)  # walks along +z
    assert math.isclose(preview.default_azimuth(walk), math.radians(65))
    still = walking_figure("humanml3d", 60, speed=0.0)
    assert math.isclose(preview.default_azimuth(still), math.radians(STYLE["azimuth_deg"]))


def test_media_paths_stay_inside_the_media_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("MEDIA_ROOT", str(tmp_path))
    assert preview.resolve_media_path("clips/a.npy") == tmp_path.resolve() / "clips" / "a.npy"
    assert preview.resolve_media_path("/abs/x.npy").as_posix() == "/abs/x.npy"
    with pytest.raises(ValueError, match="outside the media folder"):
        preview.resolve_media_path("../../etc/passwd")


@pytest.mark.parametrize("joints, message", [
    (np.zeros((0, 22, 3)), "at least one frame"),
    (np.full((2, 22, 3), np.nan), "NaN"),
    (np.zeros((2, 21, 3)), "humanml3d has 22 joints"),
])
def test_render_refuses_bad_input(tmp_path, joints, message):
    with pytest.raises(ValueError, match=message):
        preview.render_clip(joints, "humanml3d", tmp_path / "x")


def test_render_refuses_unknown_formats(tmp_path):
    with pytest.raises(ValueError, match="formats"):
        preview.render_clip(walking_figure("kit", 2), "kit", tmp_path / "x", formats=("webm",))


@pytest.mark.slow
def test_render_writes_all_formats_in_the_players_colours(tmp_path):
    import imageio.v2 as imageio

    calls = []
    paths = preview.render_clip(walking_figure("humanml3d", 8, speed=0.5), "humanml3d", tmp_path / "clip",
                                size=160, progress=lambda d, n: calls.append((d, n)))
    assert paths == [str(tmp_path / f"clip.{e}") for e in ("mp4", "gif", "png")]
    assert calls[-1] == (8, 8) and len(calls) == 8
    poster = imageio.imread(paths[2])
    assert poster.shape == (160, 160, 3)
    px = poster.reshape(-1, 3).astype(int)
    r, g, b = px.T
    assert ((b > r + 60) & (b > g + 20)).sum() > 20, "no blue (left side) pixels"
    assert ((r > b + 60) & (r > g + 20)).sum() > 20, "no red-orange (right side) pixels"
    video = imageio.mimread(paths[0], memtest=False)
    assert len(video) == 8 and video[0].shape == (160, 160, 3)
    assert not np.array_equal(video[0], video[4])  # the figure moves


def _counting_renders(monkeypatch):
    """Count FrameRenderer.render calls (each draws one frame) and the FrameRenderers made."""
    counts = {"frames": [], "renderers": 0}
    real_init, real_render = preview.FrameRenderer.__init__, preview.FrameRenderer.render

    def init(self, *a, **k):
        counts["renderers"] += 1
        real_init(self, *a, **k)

    def render(self, f):
        counts["frames"].append(f)
        return real_render(self, f)

    monkeypatch.setattr(preview.FrameRenderer, "__init__", init)
    monkeypatch.setattr(preview.FrameRenderer, "render", render)
    return counts


@pytest.mark.slow
def test_every_frame_is_drawn_once_for_all_three_formats(tmp_path, monkeypatch):
    import imageio.v2 as imageio
    from PIL import Image

    counts = _counting_renders(monkeypatch)
    n = 30
    paths = preview.render_clip(walking_figure("humanml3d", n, speed=0.5), "humanml3d", tmp_path / "clip", size=128)
    assert counts["renderers"] == 1 and sorted(counts["frames"]) == list(range(n))  # T draws, not 3T
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.gif", "clip.mp4", "clip.png"]  # no temporary files
    video = imageio.mimread(paths[0], memtest=False)
    assert len(video) == n and video[0].shape == (128, 128, 3)
    gif = Image.open(paths[1])
    assert gif.size == (64, 64) and gif.n_frames == n // 2 and gif.info["duration"] == 100 and gif.info["loop"] == 0
    poster = imageio.imread(paths[2])
    assert poster.shape == (128, 128, 3)
    # the player's look: its background and floor colours, and a blob shadow darker than the floor
    px = poster.reshape(-1, 3).astype(int)
    for colour in (STYLE["background"], STYLE["ground"]):
        rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
        assert (np.abs(px - rgb).sum(1) <= 3).sum() > 500, colour
    ground = np.array([int(STYLE["ground"][i:i + 2], 16) for i in (1, 3, 5)], float)
    k = px @ ground / (ground @ ground)  # pixels that are the floor colour darkened by k (the shadow's black)
    floor_tinted = np.abs(px - k[:, None] * ground).max(1) < 4
    assert (floor_tinted & (k < 0.5)).sum() > 10, "no shadow under the figure"  # without it: none below 0.6
    # the poster is the middle frame of the video (up to H.264's loss)
    assert np.abs(poster.astype(int) - video[n // 2].astype(int)).mean() < 3


@pytest.mark.slow
def test_each_format_draws_only_the_frames_it_needs(tmp_path, monkeypatch):
    counts = _counting_renders(monkeypatch)
    joints = walking_figure("kit", 25, speed=0.5)  # 12.5 fps: the GIF takes every 2nd frame
    preview.render_clip(joints, "kit", tmp_path / "poster", formats=("png",), size=64)
    assert counts["frames"] == [12]
    counts["frames"].clear()
    preview.render_clip(joints, "kit", tmp_path / "anim", formats=("gif",), size=64)
    assert counts["frames"] == list(range(0, 25, 2))


def test_files_appear_under_their_names_only_when_complete_the_mp4_last(tmp_path, monkeypatch):
    class FakeRenderer:
        def __init__(self, joints, skeleton, size):
            self.size = size

        def render(self, f):
            return np.full((self.size, self.size, 3), 10 * f % 256, np.uint8)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            pass

    monkeypatch.setattr(preview, "FrameRenderer", FakeRenderer)
    moves = []
    real_replace = preview.os.replace

    def replace(src, dst):
        assert Path(src).stat().st_size > 0
        moves.append(Path(dst).name)
        real_replace(src, dst)

    monkeypatch.setattr(preview.os, "replace", replace)
    preview.render_clip(walking_figure("humanml3d", 6), "humanml3d", tmp_path / "c", size=32)
    assert moves == ["c.png", "c.gif", "c.mp4"]


def test_a_failed_render_leaves_no_files(tmp_path, monkeypatch):
    class Boom(RuntimeError):
        pass

    def progress(done, total):
        if done == 3:
            raise Boom

    class FakeRenderer:
        def __init__(self, *a):
            pass

        def render(self, f):
            return np.zeros((32, 32, 3), np.uint8)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            pass

    monkeypatch.setattr(preview, "FrameRenderer", FakeRenderer)
    with pytest.raises(Boom):
        preview.render_clip(walking_figure("humanml3d", 8), "humanml3d", tmp_path / "c", size=32, progress=progress)
    assert list(tmp_path.iterdir()) == []


def test_half_size_frames_are_a_2x2_box_filter():
    img = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    expected = img.reshape(2, 2, 3, 2, 3).astype(float).mean(axis=(1, 3))
    assert np.abs(preview._half(img).astype(float) - expected).max() <= 0.5


@pytest.mark.slow
def test_the_kept_context_survives_another_renderer_ending_the_egl_display(tmp_path):
    """A worker keeps one GL context per thread; pyrender's own OffscreenRenderer.delete() terminates the EGL
    display all contexts share, after which the next clip gets a fresh context instead of failing."""
    joints = walking_figure("humanml3d", 4)
    preview.render_clip(joints, "humanml3d", tmp_path / "a", size=32)
    kept = preview._thread.gl
    pyrender = preview._import_pyrender()
    pyrender.OffscreenRenderer(16, 16).delete()
    assert len(preview.render_clip(joints, "humanml3d", tmp_path / "b", size=32)) == 3
    assert preview._thread.gl is not kept
    assert len(preview.render_clip(joints, "humanml3d", tmp_path / "c", size=32)) == 3  # and it is kept again


@pytest.mark.slow
@pytest.mark.parametrize("skeleton, turn", [("humanml3d", 0.0), ("kit", 1.5)])
def test_the_multisampled_box_never_cuts_the_figure(skeleton, turn):
    """Only the figure's bounding box is drawn multisampled: the same frames with the box as big as the picture
    differ at most along the floor's far edge (antialiased in the shader instead), by a few levels."""
    joints = walking_figure(skeleton, 40, speed=0.8, turn=turn)
    with preview.FrameRenderer(joints, preview.get_skeleton(skeleton), 160) as r:
        boxed = [r.render(f) for f in range(0, 40, 3)]
        r._boxes[:] = (0, 0, 160, 160)
        whole = [r.render(f) for f in range(0, 40, 3)]
    for a, b in zip(boxed, whole):
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 16
