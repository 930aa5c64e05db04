import math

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
