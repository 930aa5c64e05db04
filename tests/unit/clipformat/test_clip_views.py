import io
import uuid

import numpy as np
import pytest
from django.core.files.base import ContentFile
from django.urls import reverse

from backend.studies import clip_views, player_markup
from backend.studies.models import MotionClip
from tests.fixtures import accounts
from worker.motion import clip_format
from worker.render.synthetic import walking_figure

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


@pytest.fixture(autouse=True)
def media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path
    return tmp_path


def make_clip(joints, skeleton="humanml3d", fps=20.0):
    buf = io.BytesIO()
    np.save(buf, joints)
    clip = MotionClip(skeleton=skeleton, fps=fps, n_frames=len(joints), n_joints=joints.shape[1], sha256="x" * 64,
                      source="systemA/secret_name.npy")
    clip.joints.save("secret_name.npy", ContentFile(buf.getvalue()), save=False)
    clip.save()
    return clip


def test_clip_bytes_are_served_immutable_with_an_etag(client):
    joints = walking_figure("humanml3d", 30)
    clip = make_clip(joints)
    url = reverse("clips:clip", args=[clip.uid])
    assert url == f"/clips/{clip.uid}.mclip"
    r = client.get(url)
    assert r.status_code == 200
    assert r["Content-Type"] == clip_format.MEDIA_TYPE
    assert r["Cache-Control"] == "public, max-age=31536000, immutable"
    decoded = clip_format.decode(r.content)
    assert np.allclose(decoded["joints"], joints, atol=6e-4)
    again = client.get(url, HTTP_IF_NONE_MATCH=r["ETag"])
    assert again.status_code == 304 and again["ETag"] == r["ETag"]


def test_encoded_once_then_read_from_media_storage(client, media):
    clip = make_clip(walking_figure("kit", 12), skeleton="kit", fps=12.5)
    first = client.get(reverse("clips:clip", args=[clip.uid])).content
    cached = media / clip_views.mclip_name(clip)
    assert cached.read_bytes() == first
    (media / clip.joints.name).unlink()  # the source is no longer needed
    assert client.get(reverse("clips:clip", args=[clip.uid])).content == first


def test_urls_reveal_only_the_uid(client):
    clip = make_clip(walking_figure("humanml3d", 5))
    attrs = player_markup.player_attrs(clip, label=3)
    text = " ".join(attrs.values()) + player_markup.motion_player(clip, label=3)
    assert "secret" not in text and "systemA" not in text and str(clip.uid) in text
    assert attrs["data-clip-url"] == f"/clips/{clip.uid}.mclip" and attrs["data-label"] == "3"
    assert "data-fallback-video" not in attrs  # only once a preview has been rendered
    page = client.get(reverse("clips:view", args=[clip.uid])).content.decode()
    assert 'class="motion-player"' in page and "secret" not in page and "frontend/rater.js" in page


def test_nan_clip_is_a_clear_422(client):
    joints = walking_figure("humanml3d", 5)
    joints[2, 0, 0] = np.nan
    clip = make_clip(joints)
    r = client.get(reverse("clips:clip", args=[clip.uid]))
    assert r.status_code == 422
    assert "NaN" in r.content.decode() and "frame 2" in r.content.decode()


def test_unreadable_joints_file_is_a_clear_422(client):
    clip = make_clip(walking_figure("humanml3d", 5))
    with open(clip.joints.path, "wb") as f:
        f.write(b"not an npy file")
    r = client.get(reverse("clips:clip", args=[clip.uid]))
    assert r.status_code == 422 and "not a readable .npy" in r.content.decode()


def test_unknown_clip_and_missing_video_are_404(client):
    assert client.get(f"/clips/{uuid.uuid4()}.mclip").status_code == 404
    clip = make_clip(walking_figure("humanml3d", 5))
    assert client.get(reverse("clips:video", args=[clip.uid])).status_code == 404


def test_video_is_served_once_rendered(client, media):
    clip = make_clip(walking_figure("humanml3d", 5))
    (media / "previews").mkdir()
    (media / "previews" / f"{clip.uid}.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42")
    r = client.get(reverse("clips:video", args=[clip.uid]))
    assert r.status_code == 200 and r["Content-Type"] == "video/mp4"
    assert b"".join(r.streaming_content).startswith(b"\x00\x00\x00\x18ftyp")
    status = client.get(reverse("clips:preview", args=[clip.uid])).json()
    assert status["formats"]["mp4"] is True and status["state"] == "SUCCESS"


def test_video_byte_ranges(client, media):
    clip = make_clip(walking_figure("humanml3d", 5))
    (media / "previews").mkdir()
    body = bytes(range(256)) * 4
    (media / "previews" / f"{clip.uid}.mp4").write_bytes(body)
    url = reverse("clips:video", args=[clip.uid])
    r = client.get(url, HTTP_RANGE="bytes=10-19")
    assert r.status_code == 206 and r.content == body[10:20] and r["Content-Range"] == "bytes 10-19/1024"
    assert client.get(url, HTTP_RANGE="bytes=1000-").content == body[1000:]
    assert client.get(url, HTTP_RANGE="bytes=-4").content == body[-4:]
    bad = client.get(url, HTTP_RANGE="bytes=5000-6000")
    assert bad.status_code == 416 and bad["Content-Range"] == "bytes */1024"
    assert client.get(url)["Accept-Ranges"] == "bytes"


def test_requesting_a_render_needs_staff(client, django_user_model):
    clip = make_clip(walking_figure("humanml3d", 5))
    r = client.post(reverse("clips:preview-render", args=[clip.uid]))
    assert r.status_code == 401 and r.json() == {"error": "login required"}
    # A researcher whose studies do not show the clip is told there is no such clip (access: docs/security.md).
    client.force_login(accounts.researcher("other"))
    assert client.post(reverse("clips:preview-render", args=[clip.uid])).status_code == 404
