"""Small helpers for driving the import pages through the test client."""
import uuid

from django.core.files.uploadedfile import SimpleUploadedFile
from django.urls import reverse

from backend.studies.models import Candidate, Item, MotionClip, System


def upload(client, slug, name, data: bytes):
    return client.post(reverse("studies:import", args=[slug]), {"file": SimpleUploadedFile(name, data)})


def confirm(client, slug, preview_response):
    ctx = preview_response.context
    return client.post(reverse("studies:import_confirm", args=[slug]), {"token": ctx["token"], "digest": ctx["digest"]})


def problems(response) -> list[str]:
    plan = response.context["plan"]
    return [str(p) for p in plan.problems]


def snapshot():
    """Everything an import could create, to prove that nothing was stored."""
    return (Item.objects.count(), Candidate.objects.count(), System.objects.count(), MotionClip.objects.count())


def clip_record(source="x.npy", sha256=None):
    """A MotionClip row without a file, for caption tests that do not need real media. Each gets its own
    content hash (distinct motions) unless `sha256` says otherwise."""
    return MotionClip.objects.create(joints=f"clips/{source}", n_frames=40, n_joints=22, fps=20.0, source=source,
                                     sha256=sha256 or uuid.uuid4().hex * 2)
