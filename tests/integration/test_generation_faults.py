"""Redis stopped while the web app is up: pages and the job endpoint say "generation service unavailable",
never a 500, and nothing stored is lost."""
import pytest

from backend.celery import app as backend_app
from backend.generation.models import GenerationBatch, GenerationJob
from backend.studies.models import Item, Study, System
from tests.fixtures import accounts
from tests.fixtures.services import point_app_at, start_redis, stop

pytestmark = [pytest.mark.integration, pytest.mark.django_db]


@pytest.fixture
def dead_redis(tmp_path):
    old = backend_app.conf.broker_url, backend_app.conf.result_backend
    proc, url = start_redis(tmp_path)
    point_app_at(backend_app, url)
    yield proc
    if proc.poll() is None:
        stop(proc, timeout=10)
    point_app_at(backend_app, *old)


def test_redis_down_is_a_clear_message_everywhere(dead_redis, client, django_user_model):
    user = accounts.researcher("ada")
    client.force_login(user)
    study = Study.objects.create(owner=user, slug="down", title="Down", kind=Study.Kind.MOTION_RANKING)
    Item.objects.create(study=study, external_id="d0", text="a person walks")
    system = System.objects.create(name="t2m", kind=System.Kind.BUILTIN, generator=System.Generator.TEXT2MOTION,
                                   checkpoint="tiny/t2m")
    from backend.generation import jobs

    job = jobs.start_for_study(study, system, user)  # queued while Redis is up (no worker: it waits)
    stop(dead_redis, timeout=10)

    r = client.get(f"/generation/jobs/{job.uid}.json")
    assert r.status_code == 503
    body = r.json()
    assert "generation service unavailable" in body["error_message"] and body["state"] == "queued"
    page = client.get(f"/studies/{study.slug}/")
    assert page.status_code == 200 and "generation service unavailable" in page.content.decode()
    r = client.post(f"/generation/studies/{study.slug}/generate/", {"offer": "tiny/t2m|t2m"}, follow=True)
    assert r.status_code == 200 and "generation service unavailable" in r.content.decode()
    r = client.post(f"/generation/jobs/{job.uid}/retry/", HTTP_ACCEPT="application/json")
    assert r.status_code == 503 and "generation service unavailable" in r.json()["error"]
    with pytest.raises(jobs.ServiceUnavailable, match="generation service unavailable"):
        jobs.start_for_study(study, system, user)
    health = client.get("/health.json")
    assert health.status_code == 503 and health.json()["redis"]["ok"] is False
    assert client.get("/health/").status_code == 503
    assert GenerationJob.objects.count() == 1 and GenerationBatch.objects.filter(job=job).count() == 1
