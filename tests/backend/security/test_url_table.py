"""Every URL pattern, every study status, every caller: the expected answer of each is written in the one
table below (docs/security.md, "How it is tested").

The URL patterns are enumerated from Django's resolver. A pattern that is missing from TABLE fails
`test_the_table_names_every_url`, so a new view is refused by CI until someone writes down who may open it.
Each row is then requested with GET and POST, for the victim study in each status, by each caller:

    owner          the researcher who created the study
    viewer         a researcher it is shared with as viewer
    editor         a researcher it is shared with as editor
    other          another researcher (no share)
    rater          a crowd rater (no account, the session's identity) holding a task that shows the victim clip
    rater_no_task  a rater of the same study whose tasks show other items
    anonymous      nobody

An answer is one of
    ok     served: some method answered with anything but a refusal (a 400 for an empty form is an answer)
    404    refused as if the study or clip did not exist
    403    refused: may see, may not act (or: not a researcher, the study is not open)
    login  sent to the log-in page (JSON: 401)
A cell holds one answer for every status, or four (draft ready live closed). Refusals must change nothing
in the database, and a caller who may not view the study never sees its title on a page about an
unpublished study.
"""
from datetime import timedelta

import pytest
from django.contrib.auth import get_user_model
from django.core.files.base import ContentFile
from django.core.files.storage import default_storage
from django.db import transaction
from django.test import Client
from django.urls import reverse
from django.utils import timezone

from backend.raters import providers
from backend.raters.models import Assignment, Rater, Task
from backend.results import service
from backend.studies import previews
from backend.studies.models import Study, StudyShare
from tests.backend.security.helpers import fingerprint, make_victim
from tests.backend.security.test_study_access import EXTRA, POST_DATA, all_urls
from tests.fixtures import accounts
from tests.fixtures.clips import make_clip

pytestmark = [pytest.mark.django_db, pytest.mark.slow]

STATUSES = ("draft", "ready", "live", "closed")
CALLERS = ("owner", "viewer", "editor", "other", "rater", "rater_no_task", "anonymous")
VIEWERS = {"owner", "viewer", "editor"}  # may view the study (and see its title)


class Skip(str):
    """A URL that is not tried, with the reason (it is still in the table: someone decided)."""


V = ("ok", "ok", "ok", "404", "login", "login", "login")       # study_view(VIEW)
E = ("ok", "403", "ok", "404", "login", "login", "login")      # study_view(EDIT)
O = ("ok", "403", "403", "404", "login", "login", "login")     # study_view(OWN)
R = ("ok", "ok", "ok", "ok", "login", "login", "login")        # researcher_required
CLIP = "404 404 ok ok"  # a clip only unpublished studies show is for its researchers and its raters
CLIP_ROW = ("ok", "ok", "ok", CLIP, "ok", CLIP, CLIP)
OPEN = "403 403 ok 403"  # the rater flow starts only while the study is live
NONE = ("404",) * 7
ALL = ("ok",) * 7

#                                  owner  viewer  editor  other   rater   no task  anonymous
TABLE = {
    "home": Skip("the landing page builds the demo gallery (corpus clips); it shows no study data"),
    "demo:demo": Skip("the visitor demo page builds its gallery; it shows no study data"),
    "demo:result": Skip("a demo request by its own uuid; no study data"),
    "demo:variants": ALL,
    "demo:tokens": Skip("queues model work on the workers; no study data"),
    "demo:token-clip": Skip("a demo request's token clip by the request's uuid; no study data"),
    "demo:download": NONE,  # tried with the victim study's clip: only the demo's own clips download
    "demo:render": NONE,    # the same
    "demo:api-generate": Skip("queues model work on the workers; no study data"),
    "demo:api-describe": Skip("describes only the demo's own clips (tests/backend/demo); queues model work"),
    "demo:api-result": Skip("a demo request by its own uuid; no study data"),
    "demo:api-health": Skip("asks the workers; no study data"),
    "docs": ALL,
    "doc": ALL,
    "login": ALL,
    "logout": ALL,
    "health": Skip("asks the workers (slow here); file paths only for researchers, no study data"),
    "health_json": Skip("the same as JSON"),
    "studies:list": R,
    "studies:create": R,
    "studies:detail": V,
    "studies:edit": E,
    "studies:close": E,
    "studies:sharing": O,
    "studies:gold": E,
    "studies:import": E,
    "studies:import_problems": E,
    "studies:import_confirm": E,
    "studies:merge_duplicates": E,
    "studies:twin": E,
    "rating:publish": E,
    "rating:progress": V,
    "rating:progress_json": V,
    "review:list": V,
    "review:assignment": V,
    "review:review_assignment": E,
    "review:review_task": E,
    "raters:start": (OPEN, OPEN, OPEN, OPEN, "ok", "ok", OPEN),
    "raters:start?preview=1": ("ok", "ok", "ok", "404", "login", "login", "login"),
    "raters:consent": ("403", "403", "403", "403", "ok", "ok", "403"),
    "raters:next": ALL,
    "raters:task": ("403", "403", "403", "403", "ok", "403", "403"),  # the rater's own task
    "raters:done": ALL,
    "raters:done?preview=1": ALL,  # the preview's end page for viewers, the rater's own page for others
    "raters:preview_task": V,
    "results:detail": V,
    "results:compute": V,
    "results:progress": V,
    "results:figure": V,
    "results:export": V,
    "results:planner": V,
    "results:metrics_upload": E,
    "results:metrics_delete": E,
    "clips:clip": CLIP_ROW,
    "clips:video": CLIP_ROW,
    "clips:poster": CLIP_ROW,
    "clips:view": CLIP_ROW,
    "clips:preview": CLIP_ROW,
    "clips:preview-render": E,
    "generation:study_generate": E,
    "generation:job_json": ("ok", "ok", "ok", "404", "404", "404", "404"),  # JSON: no log-in page
    "generation:job_retry": E,
}

# The rater pages of a live or closed study are public by design: its title is on them (and on those of any
# study, for a rater holding a task in it).
TITLE_PUBLIC = {"raters:start", "raters:consent", "raters:next", "raters:task", "raters:done",
                "raters:done?preview=1"}


def _base(key):
    return key.split("?")[0]


def test_the_table_names_every_url():
    """A URL pattern that is not in TABLE fails here: write down who may open it (and why, for a Skip)."""
    names = {name for _, name, _ in all_urls()}
    missing = sorted(names - {_base(k) for k in TABLE})
    assert not missing, f"URL patterns with no row in TABLE: {missing}"
    stale = sorted({_base(k) for k in TABLE} - names)
    assert not stale, f"rows in TABLE for URL patterns that no longer exist: {stale}"
    for key, row in TABLE.items():
        assert isinstance(row, Skip) or len(row) == len(CALLERS), key
        for cell in () if isinstance(row, Skip) else row:
            assert len(cell.split()) in (1, len(STATUSES)) and set(cell.split()) <= {"ok", "404", "403", "login"}, \
                f"{key}: bad cell {cell!r}"


def expected(key, caller, status):
    cell = TABLE[key][CALLERS.index(caller)].split()
    return cell[0] if len(cell) == 1 else cell[STATUSES.index(status)]


# --- the victim: a study with real work, a clip it shows, raters with and without a task showing it --------

@pytest.fixture
def world(settings, monkeypatch):
    settings.RATE_LIMITS_ENABLED = False
    v = make_victim()
    v.viewer, v.editor = accounts.researcher("vera"), accounts.researcher("eddie")
    StudyShare.objects.create(study=v.study, user=v.viewer, role=StudyShare.Role.VIEWER)
    StudyShare.objects.create(study=v.study, user=v.editor, role=StudyShare.Role.EDITOR)
    items = list(v.study.items.filter(check_kind="").order_by("pk")[:2])
    v.clip = items[0].motion = make_clip(seed=3)
    items[0].save(update_fields=["motion"])
    for ext in ("mp4", "png"):
        default_storage.save(previews.preview_name(v.clip, ext), ContentFile(b"\0\0\0\x18ftypisom" + b"x" * 100))
    v.rater_task = _rater_with_task(v.study, "anon-rater-with-task", items[0])
    v.other_task = _rater_with_task(v.study, "anon-rater-other-item", items[1])
    # A render would go to the shared Redis: the access check is what is tested.
    monkeypatch.setattr(previews, "request_preview", lambda clip: type("R", (), {"id": "t-1"})())
    return v


def _rater_with_task(study, external_id, item):
    rater = Rater.objects.create(provider=study.provider, external_id=external_id)
    a = Assignment.objects.create(study=study, rater=rater, consented_at=timezone.now() - timedelta(minutes=1))
    return Task.objects.create(assignment=a, item=item, position=0,
                               shown_order=list(item.candidates.values_list("pk", flat=True)))


def _client(world, caller) -> Client:
    c = Client()
    user = {"owner": world.owner, "viewer": world.viewer, "editor": world.editor, "other": world.outsider}.get(caller)
    if user is not None:
        c.force_login(user)
    task = {"rater": world.rater_task, "rater_no_task": world.other_task}.get(caller)
    if task is not None:
        session = c.session
        rater = task.assignment.rater
        session[providers.SESSION_KEY] = {world.study.slug: {"provider": rater.provider,
                                                             "external_id": rater.external_id, "params": {}}}
        session.save()
    return c


def _url(world, key) -> str:
    name, _, query = key.partition("?")
    route = next(r for r, n, _ in all_urls() if n == name)
    kwargs = {"slug": world.study.slug} if "<slug:slug>" in route else {}
    kwargs.update(EXTRA.get(name, lambda v: {})(world))
    if name.startswith("clips:") or name in ("demo:download", "demo:render"):
        kwargs["uid"] = world.clip.uid
    if name == "demo:download":
        kwargs["fmt"] = "joints.npy"
    if name.startswith("generation:job"):
        kwargs["uid"] = world.job.uid
    if name == "raters:task":
        kwargs["task_id"] = world.rater_task.pk
    if name == "raters:preview_task":
        kwargs["n"] = 0
    if name == "doc":
        kwargs["name"] = "README"
    return reverse(name, kwargs=kwargs) + (f"?{query}" if query else "")


def _classify(response) -> str | None:
    """The answer class of one response; None for 405 (the view takes the other method)."""
    code = response.status_code
    if code == 405:
        return None
    if code == 401 or (code == 302 and response["Location"].startswith(reverse("login"))):
        return "login"
    if code in (403, 404):
        return str(code)
    return "ok"


def _body(response) -> bytes:
    return b"".join(response.streaming_content) if response.streaming else response.content


def _try(world, key, caller, status):
    """(answer, problems) for one cell, inside a savepoint that is rolled back (the next cell starts afresh)."""
    problems = []
    with transaction.atomic():
        Study.objects.filter(pk=world.study.pk).update(status=status)
        client, url, name = _client(world, caller), _url(world, key), _base(key)
        before = fingerprint()
        answers, bodies = {}, []
        for method in ("get", "post"):
            if method == "get":
                r = client.get(url)
            else:
                r = client.post(url, POST_DATA.get(name, lambda v: {})(world))
            answers[method] = _classify(r)
            bodies.append(_body(r))
        got = {a for a in answers.values() if a is not None}
        answer = got.pop() if len(got) == 1 else (" / ".join(f"{m.upper()} {a}" for m, a in answers.items()))
        if answer in ("404", "403", "login") and fingerprint() != before:
            problems.append("the refused request changed the database")
        title = world.study.title.encode()
        published = status in ("live", "closed")
        title_ok = caller in VIEWERS or (key in TITLE_PUBLIC and (published or caller == "rater"))
        if not title_ok and any(title in b for b in bodies):
            problems.append("the study's title is on the page")
        transaction.set_rollback(True)
    return answer, problems


@pytest.mark.parametrize("key", [k for k, row in TABLE.items() if not isinstance(row, Skip)])
def test_every_caller_gets_the_answer_in_the_table(world, key):
    if key.startswith("results:"):
        service.get_results(world.study, inline=True)  # computed once, outside the rolled-back cells
    wrong = []
    for status in STATUSES:
        for caller in CALLERS:
            answer, problems = _try(world, key, caller, status)
            want = expected(key, caller, status)
            if answer != want:
                problems.insert(0, f"answered {answer!r}, the table says {want!r}")
            wrong += [f"{status:6} {caller:13} {p}" for p in problems]
    assert not wrong, f"{key} ({_url(world, key)}):\n" + "\n".join(wrong)


def test_the_callers_are_who_the_table_says(world):
    """The fixture's callers really differ only in what the table says about them."""
    assert get_user_model().objects.filter(is_staff=True).count() == 4
    assert world.rater_task.item.motion_id == world.clip.pk != world.other_task.item.motion_id
    assert world.rater_task.assignment.study_id == world.other_task.assignment.study_id == world.study.pk
