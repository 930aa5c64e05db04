"""The generation seam is explicit and refuses honestly until the generation service is wired."""
import pytest

from backend.studies import generation
from backend.studies.models import Candidate, Item, System

from .helpers import clip_record

pytestmark = [pytest.mark.django_db, pytest.mark.postgres]


def test_start_generation_refuses_with_the_reason(make_study):
    study = make_study(slug="g")
    with pytest.raises(generation.GenerationUnavailable, match="not available yet"):
        generation.start_generation(study, [])
    assert generation.GENERATION_AVAILABLE is False


def test_pending_requests_follow_the_message_contract(make_study):
    study = make_study(slug="g", kind="caption_ranking", seed=5)
    beam = System.objects.create(name="TM2T beam 4", kind="builtin", generator="motion2text",
                                 checkpoint="t2m/m2t", decoding={"beam": 4})
    done = Item.objects.create(study=study, external_id="done", motion=clip_record("d.npy"))
    todo = Item.objects.create(study=study, external_id="todo", motion=clip_record("t.npy"))
    Candidate.objects.create(item=done, system=beam, text="already there")
    reqs = generation.pending_requests(study, beam)
    assert [r.request_id for r in reqs] == [f"{todo.pk}:{beam.pk}"]
    req = reqs[0]
    assert req.task_name == "worker.describe"
    assert req.kwargs["checkpoint"] == "t2m/m2t" and req.kwargs["decoding"] == {"beam": 4}
    assert req.kwargs["n_frames"] == 40 and req.kwargs["clip_url"].endswith("clips/t.npy")

    mot = make_study(slug="g2", kind="motion_ranking", seed=9)
    Item.objects.create(study=mot, external_id="d", text="a person waves")
    gen = System.objects.create(name="TM2T t2m", kind="builtin", generator="text2motion")
    (req,) = generation.pending_requests(mot, gen)
    assert req.task_name == "worker.generate" and req.kwargs["text"] == "a person waves" and req.kwargs["seed"] == 9


def test_only_builtin_systems_generate(make_study):
    with pytest.raises(ValueError, match="not a built-in system"):
        generation.pending_requests(make_study(slug="g"), System.objects.create(name="imp"))
