"""The shipped demo models fill a caption-ranking and a motion-ranking study end to end, through the real
service (private Redis, a model worker on its default checkpoints, a web worker on the test database), under
the plain system names the study page offers for the default checkpoints."""

import pytest
from django.db import connection

from backend.generation.models import GenerationJob
from backend.studies.models import Candidate, Study, System
from tests.fixtures import accounts
from tests.fixtures.services import database_url, start_models_worker, start_redis, start_web_worker, stop, wait_job
from tests.fixtures.studies import caption_study, motion_study

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


def _defaults():
    from worker.tm2t import registry

    found = registry.discover()
    return [n for n in (registry.default_name("motion2text"), registry.default_name("text2motion")) if n in found]


@pytest.fixture
def demo_service(tmp_path, settings, monkeypatch, django_user_model, client):
    monkeypatch.delenv("MOTIONEVAL_CHECKPOINTS", raising=False)
    if len(_defaults()) < 2:
        pytest.skip("the registry's default (demo) checkpoints are not installed in this checkout")
    settings.MEDIA_ROOT = tmp_path / "media"
    rproc, url = start_redis(tmp_path)
    models = start_models_worker(url, None, tmp_path / "media", tmp_path / "models.log")
    web = start_web_worker(url, database_url(connection), tmp_path / "media", tmp_path / "web.log")
    user = accounts.researcher("ada")
    client.force_login(user)
    yield user
    stop(web)
    stop(models)
    stop(rproc, timeout=10)


def _generate(client, study, label):
    html = client.get(f"/studies/{study.slug}/").content.decode()
    keys = [k for k in html.split('value="')[1:] if k.split('"')[0].endswith(f"|{label}")]
    assert keys, f"{label} is not offered"
    client.post(f"/generation/studies/{study.slug}/generate/", {"offer": keys[0].split('"')[0]})
    job = GenerationJob.objects.get(study=study)
    seen = wait_job(client, job, timeout=600)
    assert seen[-1]["state"] == "done", seen[-1]
    return seen


def test_demo_models_fill_both_kinds_of_study(demo_service, client):
    cap = caption_study(demo_service, n=4, slug="demo-cap")
    _generate(client, cap, "TM2T beam 2")
    beam = System.objects.get(name="TM2T beam 2")
    assert Candidate.objects.filter(item__study=cap, system=beam).exclude(text="").count() == 4
    cap.refresh_from_db()
    assert cap.status == Study.Status.READY

    mot = motion_study(demo_service, ["a person walks forward", "a person waves with the right hand",
                                      "a person jumps up"], slug="demo-mot")
    _generate(client, mot, "TM2T text2motion sample")
    t2m = System.objects.get(name="TM2T text2motion sample")
    cands = Candidate.objects.filter(item__study=mot, system=t2m).select_related("motion")
    assert cands.count() == 3 and all(c.motion.n_joints == 22 for c in cands)

