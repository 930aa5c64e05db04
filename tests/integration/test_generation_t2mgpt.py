"""The second model family through the real service: the shipped T2M-GPT demo model is offered on a
motion-ranking study's page under its family's preset names and fills the study (private Redis, a model
worker, a web worker on the test database)."""

import pytest

from backend.studies.models import Candidate, System
from tests.fixtures.services import generate_on_study_page
from tests.fixtures.studies import motion_study

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


def test_t2mgpt_demo_model_fills_a_motion_study(starter_service, client):
    from worker.tm2t import registry

    if registry.STARTER_T2MGPT not in registry.discover():
        pytest.skip("the T2M-GPT demo models are not shipped in this checkout")
    mot = motion_study(starter_service, ["a person walks forward", "a person jumps up"], slug="gpt-mot")
    html = client.get(f"/studies/{mot.slug}/").content.decode()
    assert "T2M-GPT greedy" in html and "TM2T text2motion sample" in html  # both families offered
    generate_on_study_page(client, mot, "T2M-GPT sample")
    system = System.objects.get(name="T2M-GPT sample")
    assert system.checkpoint == "demo/t2mgpt" and system.decoding["top_k"] is None
    cands = Candidate.objects.filter(item__study=mot, system=system).select_related("motion")
    assert cands.count() == 2 and all(c.motion.n_joints == 22 for c in cands)
