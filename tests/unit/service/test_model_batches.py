"""The batch bodies of worker.generate / worker.describe on tiny checkpoints: JSON in, JSON out, per-item
errors, request errors, progress."""
import pytest
import torch

from tests.fixtures import tiny_models
from tests.fixtures.clips import clip_joints
from worker import model_batches
from worker.motion.wire import decode_joints, encode_joints
from worker.tm2t.checkpoints import CheckpointError


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return tiny_models.build(tmp_path_factory.mktemp("ck"))


@pytest.fixture(autouse=True)
def env(root, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(root))
    monkeypatch.setattr(model_batches, "CHUNK", 2)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_generate_returns_compact_motions_and_per_item_errors():
    seen = []
    out = model_batches.generate(checkpoint=tiny_models.T2M, texts=["a person walks forward", "", "the man waves"],
                                 request_ids=["x", "y", "z"], n_samples=2, seed=3,
                                 progress=lambda d, t: seen.append((d, t)))
    assert out["skeleton"] == "humanml3d" and out["fps"] == 20.0
    x, y, z = out["items"]
    assert (x["request_id"], y["request_id"], z["request_id"]) == ("x", "y", "z")
    assert y["error"] == "is empty" and y["motions"] == []
    assert len(x["motions"]) == 2 and x["motions"][0]["dtype"] == "int16"
    assert decode_joints(x["motions"][0]).shape[1:] == (22, 3)
    assert seen == [(2, 3), (3, 3)]
    again = model_batches.generate(checkpoint=tiny_models.T2M, texts=["a person walks forward", "", "the man waves"],
                                   n_samples=2, seed=3)
    assert again["items"][0]["motions"] == x["motions"]  # a seed makes a batch reproducible


def test_describe_takes_inline_clips_and_refuses_short_ones_per_item():
    clips = [{"request_id": "a", "joints": encode_joints(clip_joints(1))},
             {"request_id": "b", "joints": encode_joints(clip_joints(2, frames=3))},
             {"request_id": "c", "joints": {"shape": [1], "dtype": "int16", "unit": "mm", "b64": "AAAA"}}]
    out = model_batches.describe(checkpoint=tiny_models.M2T, clips=clips)
    a, b, c = out["items"]
    assert a["error"] is None and a["caption"]
    assert "at least 4" in b["error"] and "needs 2" in c["error"]


def test_request_errors_fail_the_whole_batch_naming_what():
    with pytest.raises(CheckpointError, match="nowhere/m2t"):
        model_batches.describe(checkpoint="nowhere/m2t", clips=[])
    with pytest.raises(model_batches.RequestError, match="n_samples"):
        model_batches.generate(checkpoint=tiny_models.T2M, texts=["a man"], n_samples=0)
    with pytest.raises(model_batches.RequestError, match="method"):
        model_batches.describe(checkpoint=tiny_models.M2T, clips=[], method="nucleus")
    with pytest.raises(model_batches.RequestError, match="request_ids"):
        model_batches.generate(checkpoint=tiny_models.T2M, texts=["a man"], request_ids=["1", "2"])


def test_inventory_lists_usable_checkpoints_and_what_is_loaded():
    model_batches.describe(checkpoint=tiny_models.M2T, clips=[])
    inv = {c["name"]: c for c in model_batches.inventory("w")["checkpoints"]}
    assert {tiny_models.M2T, tiny_models.T2M} <= set(inv) and "tiny/tokenizer" not in inv  # not a system
    assert inv[tiny_models.M2T]["kind"] == "motion2text" and inv[tiny_models.M2T]["loaded"]


def test_describe_samples_several_captions_per_clip_when_asked():
    clips = [{"request_id": "a", "joints": encode_joints(clip_joints(1))}]
    seen = []
    out = model_batches.describe(checkpoint=tiny_models.M2T, clips=clips, method="sample", n_samples=3, seed=1,
                                 progress=lambda d, t: seen.append((d, t)))
    (item,) = out["items"]
    assert len(item["captions"]) == 3 and item["caption"] == item["captions"][0]
    assert seen[-1] == (3, 3)
    with pytest.raises(model_batches.RequestError, match="needs method 'sample'"):
        model_batches.describe(checkpoint=tiny_models.M2T, clips=clips, n_samples=2)
