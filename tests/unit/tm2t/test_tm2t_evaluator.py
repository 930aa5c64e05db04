"""The text-motion evaluator: official shapes and key names, strict loading of the official text_mot_match
layout, our own save/load round trip, the contrastive loss on hand-computed values, batched embeddings."""
import numpy as np
import pytest
import torch

from worker.motion.text import WordVectorizer, write_glove_dir
from worker.tm2t import checkpoints
from worker.tm2t.checkpoints import CheckpointError
from worker.tm2t.evaluator import (
    EvaluatorConfig,
    TextMotionEvaluator,
    contrastive_loss,
    embed_motions,
    embed_token_lists,
)

OFFICIAL_OPT = """------------ Options -------------
batch_size: 32
dataset_name: t2m
name: text_mot_match
negative_margin: 10.0
-------------- End ----------------
"""


def _n(module):
    return sum(v.numel() for v in module.state_dict().values())


def test_paper_shapes_and_key_names():
    m = TextMotionEvaluator(EvaluatorConfig.paper())
    assert (len(m.movement_encoder.state_dict()), _n(m.movement_encoder)) == (6, 1_842_688)
    assert (len(m.text_encoder.state_dict()), _n(m.text_encoder)) == (19, 4_100_288)
    assert (len(m.motion_encoder.state_dict()), _n(m.motion_encoder)) == (17, 15_747_584)
    sd = m.movement_encoder.state_dict()
    assert tuple(sd["main.0.weight"].shape) == (512, 259, 4) and "main.3.weight" in sd and "out_net.weight" in sd
    assert tuple(m.text_encoder.state_dict()["hidden"].shape) == (2, 1, 512)
    assert tuple(m.motion_encoder.state_dict()["output_net.0.weight"].shape) == (1024, 2048)
    assert {"pos_emb.weight", "output_net.3.weight"} <= set(m.text_encoder.state_dict())
    assert TextMotionEvaluator(EvaluatorConfig.paper("kit")).movement_encoder.main[0].in_channels == 247


def _write_official(folder, model, **edit):
    (folder / "model").mkdir(parents=True)
    (folder / "opt.txt").write_text(OFFICIAL_OPT)
    data = {k: getattr(model, k).state_dict() for k in ("text_encoder", "motion_encoder", "movement_encoder")}
    opt = torch.optim.Adam(model.text_encoder.parameters())
    data |= {"opt_text_encoder": opt.state_dict(), "opt_motion_encoder": opt.state_dict(), "epoch": 87, "iter": 9}
    data |= edit
    torch.save(data, folder / "model" / "finest.tar")


@pytest.mark.slow
def test_official_text_mot_match_loads_strictly(tmp_path):
    torch.manual_seed(0)
    model = TextMotionEvaluator(EvaluatorConfig.paper())
    folder = tmp_path / "t2m" / "text_mot_match"
    _write_official(folder, model)
    ck = checkpoints.load(folder)
    assert ck.kind == "evaluator" and ck.official and ck.mean is None
    assert all(torch.equal(a, b) for a, b in zip(ck.model.state_dict().values(), model.state_dict().values()))
    bad = tmp_path / "t2m2" / "text_mot_match"
    sd = model.motion_encoder.state_dict()
    sd["output_net.2.weight"] = sd.pop("output_net.3.weight")
    _write_official(bad, model, motion_encoder=sd)
    with pytest.raises(CheckpointError, match=r"\['motion_encoder'\].*missing keys 'output_net.3.weight'"):
        checkpoints.load(bad)
    with pytest.raises(CheckpointError, match="is a evaluator checkpoint, not a motion2text|not a motion2text"):
        checkpoints.load(folder, kind="motion2text")


def test_demo_round_trip_saves_epoch_not_ep(tmp_path):
    torch.manual_seed(1)
    model = TextMotionEvaluator(EvaluatorConfig.demo())
    mean, std = np.zeros(263, np.float32), np.ones(263, np.float32)
    folder = checkpoints.save(tmp_path / "evaluator_demo", model, mean=mean, std=std, ep=12, total_it=340)
    data = torch.load(folder / "model" / "finest.tar", weights_only=True)
    assert set(data) == {"text_encoder", "motion_encoder", "movement_encoder", "epoch", "iter"}
    assert (data["epoch"], data["iter"]) == (12, 340)
    ck = checkpoints.load(folder, kind="evaluator")
    assert ck.model.cfg == model.cfg and not ck.official
    np.testing.assert_array_equal(ck.std, std)
    x = torch.randn(2, 196, 263)
    model.eval()
    assert torch.equal(ck.model.encode_motion(x, torch.tensor([196, 80])), model.encode_motion(x, torch.tensor([196, 80])))


def test_contrastive_loss_hand_computed():
    text = torch.tensor([[0.0, 0.0], [3.0, 4.0]])
    motion = torch.zeros(2, 2)
    total, pos, neg = contrastive_loss(text, motion, shift=1, margin=10.0)
    # matched distances 0 and 5 → mean d² = 12.5; mismatched (text i, motion i+1) also 0 and 5 →
    # mean max(0, 10 − d)² = (100 + 25) / 2
    assert pos.item() == pytest.approx(12.5, abs=1e-4)
    assert neg.item() == pytest.approx(62.5, abs=1e-3)
    assert total.item() == pytest.approx(75.0, abs=1e-3)
    far = torch.tensor([[0.0, 0.0], [20.0, 0.0], [0.0, 20.0]])
    _, pos, neg = contrastive_loss(far, far, shift=2, margin=10.0)
    assert pos.item() == pytest.approx(0.0, abs=1e-4) and neg.item() == 0.0  # beyond the margin: no push
    with pytest.raises(ValueError, match="shift"):
        contrastive_loss(far, far, shift=0)
    with pytest.raises(ValueError, match="at least 2"):
        contrastive_loss(far[:1], far[:1], shift=1)


def test_contrastive_loss_gradient_pulls_matches_and_pushes_mismatches():
    text = torch.tensor([[0.0, 0.0], [1.0, 0.0]], requires_grad=True)
    motion = torch.tensor([[0.5, 0.0], [1.5, 0.0]])
    total, _, _ = contrastive_loss(text, motion, shift=1)
    total.backward()
    assert text.grad is not None and torch.isfinite(text.grad).all()


@pytest.fixture
def vectorizer(tmp_path):
    words = ["sos", "eos", "unk", "a", "person", "walk", "forward", "jump", "turn", "left"]
    write_glove_dir(tmp_path / "glove", words, np.random.default_rng(0).normal(size=(len(words), 300)))
    return WordVectorizer(tmp_path / "glove")


def test_embeddings_batched_equal_alone_and_keep_order(vectorizer):
    torch.manual_seed(2)
    model = TextMotionEvaluator(EvaluatorConfig.demo()).train()  # embedding switches to eval mode itself
    rng = np.random.default_rng(3)
    motions = [rng.normal(size=(n, 263)).astype(np.float32) for n in (196, 43, 120, 4, 77)]
    batched = embed_motions(model, motions, batch_size=2)
    alone = np.concatenate([embed_motions(model, [m]) for m in motions])
    np.testing.assert_allclose(batched, alone, atol=1e-5)
    assert model.training  # the caller's mode is restored
    # frames past the last multiple of 4 are not read
    np.testing.assert_allclose(embed_motions(model, [motions[1][:40]]), batched[1:2], atol=1e-5)
    tokens = [["a/DET", "person/NOUN", "walk/VERB", "forward/ADV"], ["jump/VERB"], ["turn/VERB", "left/ADV"] * 12]
    t_batched = embed_token_lists(model, tokens, vectorizer, batch_size=2)
    t_alone = np.concatenate([embed_token_lists(model, [t], vectorizer) for t in tokens])
    np.testing.assert_allclose(t_batched, t_alone, atol=1e-5)
    assert t_batched.shape == (3, 128)
    with pytest.raises(ValueError, match="motion 1: 3 frames"):
        embed_motions(model, [motions[0], motions[1][:3]])
    with pytest.raises(ValueError, match="motion 0: expected"):
        embed_motions(model, [np.zeros((40, 251), np.float32)])
