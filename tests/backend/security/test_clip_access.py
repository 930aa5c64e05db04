"""Who may fetch a clip (backend/studies/access.py, `clip_audience`), beyond the URL table: demo clips, clips
that several studies share, candidate clips of a motion-ranking study, cache headers and query counts."""
import pytest
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage
from django.test import Client
from django.urls import reverse
from django.utils import timezone

from backend.demo.models import GalleryClip
from backend.raters import providers
from backend.raters.models import Assignment, Rater, Task
from backend.studies import access, previews
from backend.studies.clip_views import IMMUTABLE, PRIVATE
from backend.studies.models import Item, Study, StudyShare
from tests.fixtures import accounts
from tests.fixtures.clips import make_clip
from tests.fixtures.studies import live_study

pytestmark = pytest.mark.django_db

CLIP_URLS = ("clips:clip", "clips:video", "clips:poster", "clips:view", "clips:preview")


def _previews(clip):
    for ext in ("mp4", "png"):
        default_storage.save(previews.preview_name(clip, ext), ContentFile(b"\0\0\0\x18ftypisom" + b"x" * 100))


def _answers(client, clip):
    return {name: client.get(reverse(name, args=[clip.uid])).status_code for name in CLIP_URLS}


def _as_rater(client, study, rater):
    session = client.session
    session[providers.SESSION_KEY] = {study.slug: {"provider": rater.provider, "external_id": rater.external_id,
                                                   "params": {}}}
    session.save()


def test_the_demo_clips_are_anyones_even_when_a_draft_study_shows_them(client):
    clip = make_clip(seed=1)
    _previews(clip)
    GalleryClip.objects.create(index=0, name="walk", captions=["a person walks"], clip=clip)
    study = live_study(status=Study.Status.DRAFT, n_items=1)
    Item.objects.filter(study=study).update(motion=clip)
    assert set(_answers(client, clip).values()) == {200}
    assert client.get(reverse("clips:clip", args=[clip.uid]))["Cache-Control"] == IMMUTABLE


def test_a_clip_a_live_study_shows_is_public_whatever_else_shows_it(client):
    live = live_study(n_items=1)
    clip = live.items.get().motion
    _previews(clip)
    live_study(status=Study.Status.DRAFT, n_items=1, slug="s2")
    Item.objects.filter(study__slug="s2").update(motion=clip)
    assert set(_answers(client, clip).values()) == {200}
    r = client.get(reverse("clips:clip", args=[clip.uid]))
    assert r["Cache-Control"] == IMMUTABLE and "Cookie" not in r.get("Vary", "")
    assert client.get(reverse("clips:video", args=[clip.uid]))["Cache-Control"] == "public, max-age=3600"
    # The study is unpublished again (a test, not a real transition): its clips are private at once.
    Study.objects.filter(pk=live.pk).update(status=Study.Status.READY)
    assert set(_answers(client, clip).values()) == {404}


def test_a_clip_no_study_shows_stays_public(client):
    """Clips that no study (and no demo) shows are served as before: there is no study to ask."""
    clip = make_clip(seed=2)
    assert client.get(reverse("clips:clip", args=[clip.uid])).status_code == 200


def test_a_private_clip_is_private_to_the_browser_and_checked_again_on_revalidation(client):
    study = live_study(status=Study.Status.DRAFT, n_items=1)
    clip = study.items.get().motion
    _previews(clip)
    url = reverse("clips:clip", args=[clip.uid])
    assert client.get(url).status_code == 404
    owner = study.owner
    client.force_login(owner)
    r = client.get(url)
    assert r.status_code == 200 and r["Cache-Control"] == PRIVATE and r["ETag"]
    for name in ("clips:video", "clips:poster", "clips:view", "clips:preview"):
        assert client.get(reverse(name, args=[clip.uid]))["Cache-Control"] == PRIVATE, name
    assert client.get(url, HTTP_IF_NONE_MATCH=r["ETag"]).status_code == 304
    # A share that is removed stops the clip at once: a cached copy is revalidated, and the answer is 404.
    other = accounts.researcher("vera")
    share = StudyShare.objects.create(study=study, user=other, role=StudyShare.Role.VIEWER)
    client.force_login(other)
    assert client.get(url).status_code == 200
    share.delete()
    assert client.get(url, HTTP_IF_NONE_MATCH=r["ETag"]).status_code == 404


def test_a_rater_sees_the_candidate_clips_of_their_own_tasks_only():
    study = live_study(kind=Study.Kind.MOTION_RANKING, status=Study.Status.READY, n_items=2)
    first, second = study.items.order_by("pk")
    rater = Rater.objects.create(provider=study.provider, external_id="anon-r1")
    a = Assignment.objects.create(study=study, rater=rater, consented_at=timezone.now())
    Task.objects.create(assignment=a, item=first, position=0,
                        shown_order=list(first.candidates.values_list("pk", flat=True)))
    client = Client()
    _as_rater(client, study, rater)
    for cand in first.candidates.all():
        assert client.get(reverse("clips:clip", args=[cand.motion.uid])).status_code == 200
    for cand in second.candidates.all():
        assert client.get(reverse("clips:clip", args=[cand.motion.uid])).status_code == 404
    # The same identity in another browser session is nobody: the session is what holds the task.
    assert Client().get(reverse("clips:clip", args=[first.candidates.first().motion.uid])).status_code == 404


def test_rendering_a_preview_needs_edit_rights(client, monkeypatch):
    monkeypatch.setattr(previews, "request_preview", lambda clip: type("R", (), {"id": "t-1"})())
    study = live_study(status=Study.Status.DRAFT, n_items=1)
    url = reverse("clips:preview-render", args=[study.items.get().motion.uid])
    user = accounts.researcher("eddie")
    client.force_login(user)
    assert client.post(url).status_code == 404
    share = StudyShare.objects.create(study=study, user=user, role=StudyShare.Role.VIEWER)
    assert client.post(url).status_code == 403
    share.role = StudyShare.Role.EDITOR
    share.save()
    assert client.post(url).status_code == 202


def test_the_decision_takes_few_queries(client, django_assert_max_num_queries):
    study = live_study(status=Study.Status.DRAFT, n_items=1)
    clip = study.items.get().motion
    public = live_study(n_items=1, slug="s2").items.get().motion
    with django_assert_max_num_queries(2):  # the clip, the studies that show it
        assert client.get(reverse("clips:clip", args=[public.uid])).status_code == 200
    with django_assert_max_num_queries(3):  # and whether the demo owns it
        assert client.get(reverse("clips:clip", args=[clip.uid])).status_code == 404
    client.force_login(study.owner)
    with django_assert_max_num_queries(6):  # and the session, the user, their studies
        assert client.get(reverse("clips:clip", args=[clip.uid])).status_code == 200
    request = type("R", (), {"user": study.owner, "session": {}})()
    assert access.clip_audience(request, clip) == access.PRIVATE and access.can_see_clip(request, clip)


def test_an_mturk_preview_of_an_unpublished_study_shows_nothing(client):
    study = live_study(status=Study.Status.DRAFT, provider=Study.Provider.MTURK_LEGACY, title="Secret HIT 5Z",
                       instructions="Rank the secret captions")
    r = client.get(f"/r/{study.slug}/", {"assignmentId": providers.MTURK_PREVIEW, "hitId": "H1"})
    assert r.status_code == 403 and b"Secret HIT 5Z" not in r.content and b"secret captions" not in r.content
    Study.objects.filter(pk=study.pk).update(status=Study.Status.LIVE)
    r = client.get(f"/r/{study.slug}/", {"assignmentId": providers.MTURK_PREVIEW, "hitId": "H1"})
    assert r.status_code == 200 and b"Secret HIT 5Z" in r.content
