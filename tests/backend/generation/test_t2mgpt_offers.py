"""The second model family in a study's Generate candidates: a T2M-GPT checkpoint in a worker's inventory
is offered with its own presets (the release's sampling from the whole distribution, top-k 10, greedy)."""
import pytest

from backend.generation import systems
from backend.studies.models import Study
from tests.fixtures import accounts

pytestmark = [pytest.mark.django_db]

INVENTORY = {"models-x@a": {"worker": "models-x@a", "root": "/ck", "checkpoints": [
    {"name": "demo/t2m", "kind": "text2motion", "family": "tm2t", "dataset": "t2m", "official": False,
     "default": True, "loaded": True},
    {"name": "demo/t2mgpt", "kind": "t2mgpt", "family": "t2mgpt", "dataset": "t2m", "official": False,
     "default": True, "loaded": False},
    {"name": "t2mgpt/pretrained/VQTransformer_corruption05", "kind": "t2mgpt", "family": "t2mgpt", "dataset": "t2m",
     "official": True, "default": False, "loaded": False},
]}}


def test_t2mgpt_checkpoints_get_their_family_presets(django_user_model):
    offers = {o.name: o for o in systems.offers(INVENTORY)}
    assert offers["T2M-GPT sample"].decoding == {"top_k": None, "max_tokens": None}
    assert offers["T2M-GPT sample"].checkpoint == "demo/t2mgpt"
    assert offers["T2M-GPT greedy"].decoding["top_k"] == 1
    assert "T2M-GPT top-k 10 (t2mgpt/pretrained/VQTransformer_corruption05)" in offers
    assert "TM2T text2motion sample" in offers and "TM2T text2motion sample (demo/t2mgpt)" not in offers
    owner = accounts.researcher("ada")
    study = Study.objects.create(owner=owner, slug="m", title="M", kind=Study.Kind.MOTION_RANKING,
                                 candidates_per_item=2)
    fitting = {o.name for o in systems.offers_for(study, INVENTORY)}
    assert {"T2M-GPT sample", "T2M-GPT greedy", "TM2T text2motion sample"} <= fitting
    system = systems.system_for(offers["T2M-GPT sample"])
    assert system.generator == "text2motion" and system.decoding["top_k"] is None
