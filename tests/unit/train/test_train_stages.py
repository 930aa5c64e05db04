"""Each stage trains a few steps on a tiny corpus: the loss goes down and the checkpoint reloads strictly."""
import numpy as np
import pytest
import torch

from worker.motion.dataset import MotionTextDataset, checkpoint_std, load_stats, read_token_file
from worker.motion.text import WordVectorizer
from worker.tm2t import checkpoints
from worker.train import m2t, t2m, t2m_transformer, vq

from .conftest import fast, log_of

pytestmark = pytest.mark.slow


def test_vq_trains_and_reloads(corpus, tmp_path):
    out = tmp_path / "vq"
    assert vq.main(fast("--data", corpus, "--out", out, "--epochs", 4, "--windows", 2, "--batch-size", 16,
                        "--lr", "1e-3", "--reset-dead", 2)) == 0
    log = log_of(out)
    assert [r["epoch"] for r in log] == [1, 2, 3, 4]
    assert log[-1]["rec"] < log[0]["rec"] and log[-1]["val_loss"] < log[0]["val_loss"]
    assert {"val_mpjpe_cm", "val_mpjpe_local_cm", "codes_used"} <= set(log[-1])
    ck = checkpoints.load(out, kind="tokenizer")  # strict
    mean, std = load_stats(corpus)
    np.testing.assert_allclose(ck.std, checkpoint_std(std))  # root and contacts / 5
    np.testing.assert_allclose(ck.mean, mean)
    assert ck.opt["preset"] == "demo" and ck.model.cfg == vq.VQConfig.demo()
    data = torch.load(out / "model" / "latest.tar", weights_only=True)
    assert {"vq_encoder", "opt_vq_encoder", "quantizer", "vq_decoder", "ep", "total_it", "rng", "run"} <= set(data)
    assert data["ep"] == 4


def test_vq_gan_option(corpus, tmp_path):
    out = tmp_path / "vq"
    assert vq.main(fast("--data", corpus, "--out", out, "--epochs", 2, "--windows", 1, "--batch-size", 16,
                        "--gan", "--gan-start", 1)) == 0
    log = log_of(out)
    assert "d_loss" not in log[0] and log[1]["d_loss"] > 0
    assert "opt_discriminator" in torch.load(out / "model" / "latest.tar", weights_only=True)
    checkpoints.load(out, kind="tokenizer")


def test_tokenize_writes_the_official_layout(corpus, tokenizer):
    ds = MotionTextDataset(corpus, "all")
    folder = corpus / tokenizer.name
    for s in ds:
        if s.name != s.clip_id:
            continue
        lines = read_token_file(folder / f"{s.clip_id}.txt", 256)
        assert len(lines) == 5 and all(len(line) == s.length // 4 for line in lines)


def test_m2t_trains_and_reloads(corpus, tokenizer, tmp_path):
    out = tmp_path / "m2t"
    assert m2t.main(fast("--data", corpus, "--tokenizer", tokenizer, "--out", out, "--epochs", 4,
                         "--batch-size", 16, "--lr", "1e-3", "--dropout", "0.3")) == 0
    log = log_of(out)
    assert log[-1]["loss"] < log[0]["loss"] and log[-1]["val_loss"] < log[0]["val_loss"]
    ck = checkpoints.load(out, kind="motion2text")
    assert ck.model.cfg.dropout == 0.3  # the demo's setting, kept in opt.txt
    assert ck.opt["tokenizer_name"] == tokenizer.name and ck.model.cfg.n_codes == 256
    assert ck.model.cfg.n_words == len(WordVectorizer(corpus / "glove").words)  # the corpus's own vocabulary
    # finest.tar is the last epoch that raised the validation BLEU-4 (logged rounded), whatever the loss did.
    bleu = [r["val_bleu4"] for r in log]
    assert all(0 <= b <= 1 for b in bleu) and log[0]["best"]
    assert all(b >= max(bleu[:i], default=0) for i, (b, r) in enumerate(zip(bleu, log)) if r["best"])
    last_best = max(i for i, r in enumerate(log) if r["best"])
    assert torch.load(out / "model" / "finest.tar", weights_only=True)["ep"] == last_best + 1


def test_t2m_trains_with_cycle_loss_and_reloads(corpus, tokenizer, tmp_path):
    cap = tmp_path / "m2t"
    assert m2t.main(fast("--data", corpus, "--tokenizer", tokenizer, "--out", cap, "--epochs", 1,
                         "--batch-size", 16)) == 0
    out = tmp_path / "t2m"
    assert t2m.main(fast("--data", corpus, "--tokenizer", tokenizer, "--out", out, "--epochs", 4,
                         "--batch-size", 16, "--lr", "1e-3", "--cycle", cap, "--tf-ratio", "1.0")) == 0
    log = log_of(out)
    assert log[-1]["loss"] < log[0]["loss"] and "cycle" in log[0]
    assert all(r["tf_probability"] == 1.0 for r in log)
    ck = checkpoints.load(out, kind="text2motion")
    assert ck.opt["tokenizer_name"] == tokenizer.name


def test_t2m_official_schedule():
    assert t2m.tf_probability(0, 0.4, True) == pytest.approx(0.9)
    assert t2m.tf_probability(35, 0.4, True) == pytest.approx(0.1)
    assert t2m.tf_probability(100, 0.4, True) == pytest.approx(0.1)
    assert t2m.tf_probability(17, 0.4, False) == 0.4


def test_t2m_transformer_trains_and_reloads(corpus, tokenizer, tmp_path):
    out = tmp_path / "t2mt"
    assert t2m_transformer.main(fast("--data", corpus, "--tokenizer", tokenizer, "--out", out, "--epochs", 3,
                                     "--batch-size", 16, "--lr", "1e-3")) == 0
    log = log_of(out)
    assert log[-1]["loss"] < log[0]["loss"]
    checkpoints.load(out, kind="text2motion_transformer")


def test_resume_continues_exactly(corpus, tokenizer, tmp_path):
    """Two epochs, then --resume to four, equals four epochs in one go (model, optimiser and RNG restored)."""
    args = ["--data", corpus, "--tokenizer", tokenizer, "--batch-size", 16]
    assert m2t.main(fast(*args, "--out", tmp_path / "a", "--epochs", 4)) == 0
    assert m2t.main(fast(*args, "--out", tmp_path / "b", "--epochs", 2)) == 0
    assert m2t.main(fast(*args, "--out", tmp_path / "b", "--epochs", 4, "--resume")) == 0
    a, b = log_of(tmp_path / "a"), log_of(tmp_path / "b")
    assert [r["epoch"] for r in b] == [1, 2, 3, 4]
    assert [r["loss"] for r in a] == pytest.approx([r["loss"] for r in b], rel=1e-5)
    wa = checkpoints.load(tmp_path / "a").model.state_dict()
    wb = checkpoints.load(tmp_path / "b").model.state_dict()
    assert all(torch.allclose(wa[k], wb[k], atol=1e-6) for k in wa)
