"""worker/demo_tasks.py called directly (no Celery) on tiny random-weight demo checkpoints."""
import numpy as np
import pytest
import torch

from tests.fixtures.tiny_models import build_demo_root
from worker import demo_tasks
from worker.motion.wire import decode_joints


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return build_demo_root(tmp_path_factory.mktemp("ckpt"))


@pytest.fixture(autouse=True)
def _registry(root, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(root))
    torch.set_num_threads(1)


def test_generate_reports_words_and_returns_joints():
    out = demo_tasks.generate.run(["a person walks forward blorp", "zz qq", "!!!"], 2, seed=4)
    good, unknown, empty = out["texts"]
    assert good["words"] == ["a", "person", "walk", "forward", "blorp"] and good["unknown"] == ["blorp"]
    assert len(good["motions"]) == 2 and good["error"] == ""
    j = decode_joints(good["motions"][0]["joints"])
    assert j.shape == (good["motions"][0]["n_frames"], 22, 3) and good["motions"][0]["fps"] == 20
    assert unknown["error"] == "the model knows none of these words: zz, qq" and unknown["motions"] == []
    assert "no words" in empty["error"]
    again = demo_tasks.generate.run(["a person walks forward blorp"], 2, seed=4)["texts"][0]
    assert again["motions"] == good["motions"]  # seeded: the same request gives the same motions


def test_long_prompts_report_what_was_dropped():
    r = demo_tasks.generate.run(["walk " * 250], 1)["texts"][0]
    assert len(r["words"]) == 20 and r["dropped"] == 230  # 200 words tokenised, 20 read; 50 never tokenised


def test_describe_crops_long_clips(tmp_path):
    joints = decode_joints(demo_tasks.generate.run(["a person jumps"], 1)["texts"][0]["motions"][0]["joints"])
    long = np.concatenate([joints] * 3)
    np.save(tmp_path / "long.npy", long)
    out = demo_tasks.describe.run(str(tmp_path / "long.npy"))
    assert out["beam"] and len(out["samples"]) == 3
    assert out["cropped_to"] == (393 if len(long) > 393 else None)


def test_token_gallery():
    g = demo_tasks.token_gallery.run(corpus_clips=4)
    seg = decode_joints(g["segments"])
    assert seg.shape == (32 * 4, 22, 3) and g["unit"] == 4 and len(g["usage"]) == 32 and sum(g["usage"]) > 0
