"""Issue 18, point 2: model captions are realised at generation when the study asks (on by default for caption
studies); the candidate keeps the model's own words beside the realised text, and the exports show both."""
import pytest

from backend.generation import jobs, storing
from backend.generation.models import GenerationBatch
from backend.results import exports
from backend.studies.models import Candidate, Study, System
from tests.fixtures import accounts, studies

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


@pytest.fixture(autouse=True)
def _media(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path


@pytest.fixture
def owner(django_user_model):
    return accounts.researcher("ada")


def caption_study(owner, n=2, **fields):
    study = studies.caption_study(owner, n=n, slug="c", ground_truth=False, **fields)
    return study, list(study.items.order_by("pk"))


def _start(monkeypatch, study):
    monkeypatch.setattr(jobs, "check_service", lambda: None)
    sent = []
    monkeypatch.setattr(jobs, "send_batches", lambda job, batches: sent.extend(batches))
    system = System.objects.create(name="TM2T beam 2", kind="builtin", generator="motion2text",
                                   checkpoint="demo/m2t", decoding={"method": "beam", "beam_size": 2})
    job = jobs.start_for_study(study, system)
    return job, sent


def test_realisation_is_on_by_default_and_reaches_the_worker(owner, monkeypatch):
    study, _ = caption_study(owner)
    assert study.realise_model_captions is True
    job, sent = _start(monkeypatch, study)
    assert job.params["realise"] is True
    assert jobs.batch_kwargs(job, sent[0])["realise"] is True


def test_a_study_can_keep_the_models_words(owner, monkeypatch):
    study, _ = caption_study(owner, realise_model_captions=False)
    job, sent = _start(monkeypatch, study)
    assert jobs.batch_kwargs(job, sent[0])["realise"] is False


def test_storing_keeps_the_raw_words_beside_the_realised_caption(owner, monkeypatch):
    study, items = caption_study(owner)
    _, sent = _start(monkeypatch, study)
    batch = GenerationBatch.objects.get(pk=sent[0].pk)
    result = {"task": "worker.describe", "items": [
        {"request_id": str(items[0].pk), "caption": "a person walks forward for four steps",
         "raw_caption": "a person walk forward for four step", "realised": True, "error": None},
        {"request_id": str(items[1].pk), "caption": "someone is doing three squats",
         "raw_caption": "someone is do three squat", "realised": True, "error": None}],
        "model_seconds": 0.1, "worker": "w"}
    assert storing.store(batch.pk, result)["stored"] == 2
    c = Candidate.objects.get(item=items[0])
    assert (c.text, c.raw_text) == ("a person walks forward for four steps", "a person walk forward for four step")
    csv = exports.candidates_csv(study)
    assert "a person walks forward for four steps,a person walk forward for four step" in csv
    assert exports.snapshot(study)["content"]["candidates"][1]["raw_text"] == "someone is do three squat"


def test_unrealised_captions_keep_no_raw_copy(owner, monkeypatch):
    study, items = caption_study(owner, n=1, realise_model_captions=False)
    _, sent = _start(monkeypatch, study)
    result = {"task": "worker.describe", "items": [
        {"request_id": str(items[0].pk), "caption": "a person walk", "raw_caption": "a person walk",
         "realised": False, "error": None}], "model_seconds": 0.1, "worker": "w"}
    storing.store(sent[0].pk, result)
    c = Candidate.objects.get(item=items[0])
    assert (c.text, c.raw_text) == ("a person walk", "")


def test_the_researcher_sees_the_setting_before_publishing(rc, researcher):
    study, _ = caption_study(researcher, n=1)
    html = rc.get(f"/studies/{study.slug}/").content.decode()
    assert 'id="realise-setting"' in html and "realised: the models' lemmas inflected" in html
    Study.objects.filter(pk=study.pk).update(realise_model_captions=False)
    html = rc.get(f"/studies/{study.slug}/").content.decode()
    assert "the models' own words (lemmas" in html
    form = rc.get(f"/studies/{study.slug}/edit/")
    assert form.status_code != 200 or 'name="realise_model_captions"' in form.content.decode()
