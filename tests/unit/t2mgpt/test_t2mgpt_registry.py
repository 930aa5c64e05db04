"""The shipped T2M-GPT demo models in the family-aware registry, the inventory and the inference API."""
import numpy as np
import pytest

from worker import model_batches
from worker.t2mgpt import checkpoints, family
from worker.tm2t import api, registry

pytestmark = pytest.mark.skipif(not (registry.T2MGPT_STARTER_ROOT / "t2mgpt" / "opt.txt").is_file(),
                                reason="the T2M-GPT demo models are not shipped in this checkout")


@pytest.fixture(autouse=True)
def empty_root(tmp_path, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(tmp_path / "root"))


def test_every_kind_belongs_to_one_family():
    kinds = [k for f in registry.FAMILIES.values() for k in f.kinds]
    assert len(kinds) == len(set(kinds))
    assert registry.family_of("t2mgpt") == registry.family_of("t2mgpt_vqvae") == "t2mgpt"
    assert registry.family_of("motion2text") == "tm2t"
    assert set(family.GENERATORS) <= set(registry.generator_kinds())


def test_demo_models_are_offered_beside_tm2t_ones():
    entries = registry.discover()
    gpt, vq = entries[registry.STARTER_T2MGPT], entries["demo/t2mgpt_vqvae"]
    assert (gpt.kind, gpt.family, vq.kind) == ("t2mgpt", "t2mgpt", "t2mgpt_vqvae")
    assert "demo/t2m" in entries and entries["demo/t2m"].family == "tm2t"
    assert registry.tokenizer_for(gpt).name == "demo/t2mgpt_vqvae"
    assert registry.default_name("text2motion", family="t2mgpt") == "demo/t2mgpt"
    assert registry.default_name("text2motion") == "demo/t2m"  # TM2T's default is unchanged
    listed = {c["name"]: c for c in model_batches.inventory()["checkpoints"]}
    assert listed["demo/t2mgpt"]["default"] and listed["demo/t2mgpt"]["family"] == "t2mgpt"
    ck = checkpoints.load_gpt(gpt.path)
    assert ck.text_encoder == "corpus" and not ck.official  # the corpus encoder stands in for CLIP


def test_demo_model_generates_through_the_api_and_the_batch_service():
    motions = api.generate(["a person walks forward", "someone jumps"], 2, checkpoint="demo/t2mgpt", seed=0)
    assert [len(m) for m in motions] == [2, 2]
    assert all(j.shape[1:] == (22, 3) and 4 <= len(j) <= 200 and np.isfinite(j).all() for m in motions for j in m)
    again = api.generate(["a person walks forward", "someone jumps"], 2, checkpoint="demo/t2mgpt", seed=0)
    assert all(np.array_equal(a, b) for ma, mb in zip(motions, again) for a, b in zip(ma, mb))
    out = model_batches.generate(checkpoint="demo/t2mgpt", texts=["a person walks forward", "zebra"], top_k=None,
                                 max_tokens=None, seed=0)
    assert out["items"][0]["error"] is None and len(out["items"][0]["motions"]) == 1
    assert "vocabulary" in out["items"][1]["error"]
    assert out["skeleton"] == "humanml3d"
