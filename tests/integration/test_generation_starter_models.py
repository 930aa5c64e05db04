"""The shipped starter models fill a caption-ranking and a motion-ranking study end to end, through the real
service (private Redis, a model worker on its default checkpoints, a web worker on the test database), under
the plain system names the study page offers for the default checkpoints."""

import pytest

from backend.studies.models import Candidate, Study, System
from tests.fixtures.services import generate_on_study_page
from tests.fixtures.studies import caption_study, motion_study

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.django_db(transaction=True)]


def test_starter_models_fill_both_kinds_of_study(starter_service, client):
    cap = caption_study(starter_service, n=4, slug="demo-cap")
    generate_on_study_page(client, cap, "TM2T beam 2")
    beam = System.objects.get(name="TM2T beam 2")
    assert Candidate.objects.filter(item__study=cap, system=beam).exclude(text="").count() == 4
    cap.refresh_from_db()
    assert cap.status == Study.Status.READY

    mot = motion_study(starter_service, ["a person walks forward", "a person waves with the right hand",
                                         "a person jumps up"], slug="demo-mot")
    generate_on_study_page(client, mot, "TM2T text2motion sample")
    t2m = System.objects.get(name="TM2T text2motion sample")
    cands = Candidate.objects.filter(item__study=mot, system=t2m).select_related("motion")
    assert cands.count() == 3 and all(c.motion.n_joints == 22 for c in cands)

