"""A preview belongs to the motion: clips with the same content hash (and skeleton) are rendered once, on the
`render` queue; a twin with files gets them linked, a twin being rendered shares that render."""
import hashlib
import os
from types import SimpleNamespace

import pytest
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage

from backend.studies import previews
from backend.studies.models import MotionClip
from tests.backend.studies.motion_files import fk_joints, npy_bytes

pytestmark = pytest.mark.django_db

WALK = npy_bytes(fk_joints(12))
OTHER = npy_bytes(fk_joints(13))


@pytest.fixture
def sent(monkeypatch):
    """Render messages the backend sends (nothing reaches a broker); every task is still running."""
    messages = []

    def send(name, *, args=(), kwargs=None, queue="batch", **options):
        messages.append(SimpleNamespace(name=name, args=list(args), kwargs=kwargs or {}, queue=queue))
        return SimpleNamespace(id=f"task-{len(messages)}")

    monkeypatch.setattr(previews.broker, "send", send)
    monkeypatch.setattr(previews, "_task_state", lambda task_id: ("PENDING", None))
    return messages


def make_clip(data=WALK, skeleton="humanml3d", sha256=None):
    return MotionClip.objects.create(joints=f"clips/{hashlib.sha256(data).hexdigest()[:8]}.npy", skeleton=skeleton,
                                     n_frames=12, n_joints=22, fps=20.0,
                                     sha256=hashlib.sha256(data).hexdigest() if sha256 is None else sha256)


def render(clip, exts=("png", "gif", "mp4")):
    """What the worker leaves in storage for `clip` (the MP4 last)."""
    for ext in exts:
        default_storage.save(previews.preview_name(clip, ext), ContentFile(f"{ext} of {clip.uid}".encode()))


def read(clip, ext):
    with default_storage.open(previews.preview_name(clip, ext), "rb") as f:
        return f.read()


def test_two_clips_of_one_motion_send_one_render_on_the_render_queue(sent):
    a, b = make_clip(), make_clip()
    assert previews.queue_preview(a) == "queued"
    assert previews.queue_preview(b) == "queued"
    assert len(sent) == 1 and sent[0].name == "worker.render_preview" and sent[0].queue == "render"
    assert sent[0].args[2] == previews.preview_prefix(a)
    b.refresh_from_db()
    assert b.preview_state == "queued" and b.preview_task_id == "task-1" and b.preview_requested_at
    assert previews.queue_preview(b) == "queued" and len(sent) == 1  # idempotent

    render(a)  # the one render finishes: the twin that shares it gets the same files under its own names
    assert previews.refresh(b) == "ready"
    assert previews.refresh(a) == "ready"
    for ext in previews.FORMATS:
        assert read(b, ext) == read(a, ext) == f"{ext} of {a.uid}".encode()
    assert len(sent) == 1


def test_a_twin_with_files_is_reused_at_once(sent):
    a = make_clip()
    render(a)
    assert previews.queue_preview(a) == "ready" and not sent
    b = make_clip()
    assert previews.queue_preview(b) == "ready" and not sent
    b.refresh_from_db()
    assert b.preview_state == "ready"
    pa, pb = (default_storage.path(previews.preview_name(c, "mp4")) for c in (a, b))
    assert os.path.samefile(pa, pb)  # a hard link, not a second copy
    default_storage.delete(previews.preview_name(a, "mp4"))  # removing one clip's files leaves the other's
    assert previews.refresh(a) == "none" and previews.refresh(b) == "ready"


def test_a_study_of_twins_queues_one_render_per_motion(sent, settings, django_user_model,
                                                       django_capture_on_commit_callbacks):
    from backend.studies.models import Candidate, Item, Study, System

    settings.PREVIEWS_ON_IMPORT = True
    owner = django_user_model.objects.create_user("owner")
    study = Study.objects.create(title="t", slug="twins", kind=Study.Kind.MOTION_RANKING, owner=owner)
    item = Item.objects.create(study=study, external_id="i1", text="a person walks")
    clips = [make_clip(), make_clip(), make_clip(OTHER)]
    for k, clip in enumerate(clips):
        Candidate.objects.create(item=item, system=System.objects.create(name=f"s{k}"), motion=clip)
    with django_capture_on_commit_callbacks(execute=True):
        previews.queue_study_previews(study)
    assert len(sent) == 2
    assert {m.args[2] for m in sent} == {previews.preview_prefix(clips[0]), previews.preview_prefix(clips[2])}
    assert {c.preview_state for c in MotionClip.objects.all()} == {"queued"}


def test_another_motion_or_skeleton_or_no_real_hash_is_rendered_on_its_own(sent):
    previews.queue_preview(make_clip())
    previews.queue_preview(make_clip(OTHER))
    previews.queue_preview(make_clip(skeleton="kit"))  # same bytes, another skeleton
    previews.queue_preview(make_clip(sha256=""))
    previews.queue_preview(make_clip(sha256=""))
    assert len(sent) == 5


def test_a_failed_twin_does_not_hold_back_a_new_render(sent):
    a = make_clip()
    MotionClip.objects.filter(pk=a.pk).update(preview_state="failed", preview_error="The render failed: x")
    b = make_clip()
    assert previews.queue_preview(b) == "queued" and len(sent) == 1
    assert sent[0].args[2] == previews.preview_prefix(b)


def test_force_renders_again_even_with_a_ready_twin(sent):
    a, b = make_clip(), make_clip()
    render(a)
    assert previews.queue_preview(b, force=True) == "queued" and len(sent) == 1
    assert sent[0].args[2] == previews.preview_prefix(b)
