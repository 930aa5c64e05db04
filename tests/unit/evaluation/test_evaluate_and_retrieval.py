"""The evaluate CLI and the retrieval baselines, end to end on a tiny corpus with tiny random models (the
numbers are meaningless here; the demo figures are in docs/evaluation.md)."""
import json
import shutil

import numpy as np
import pytest
import torch

from worker.motion.dataset import MotionTextDataset, checkpoint_std, load_stats
from worker.motion.text import WordVectorizer
from worker.tm2t import api, checkpoints, retrieval
from worker.tm2t.evaluator import EvaluatorConfig, TextMotionEvaluator
from worker.tm2t.motion2text import MotionToText, MotionToTextConfig
from worker.tm2t.text2motion import TextToMotion, TextToMotionConfig
from worker.tm2t.vq import VQConfig, VQTokenizer
from worker.train import evaluate, systems
from worker.train import retrieval as retrieval_cli


@pytest.fixture(scope="module")
def model_root(tiny_corpus, tmp_path_factory):
    root = tmp_path_factory.mktemp("ckpts")
    vec = WordVectorizer(tiny_corpus / "glove")
    mean, std = load_stats(tiny_corpus)
    std = checkpoint_std(std)
    torch.manual_seed(0)
    checkpoints.save(root / "VQ_tiny", VQTokenizer(VQConfig(hidden=32, dim_code=16, n_codes=24, n_resblk=1)),
                     mean=mean, std=std)
    m2t = MotionToText(MotionToTextConfig(n_codes=24, n_words=len(vec.words), d_model=32, d_inner=64, n_head=4,
                                          n_enc_layers=1, n_dec_layers=1))
    with torch.no_grad():
        m2t.decoder.trg_word_emb.weight[1].mul_(4)
    checkpoints.save(root / "M2T_tiny", m2t, opt={"tokenizer_name": "VQ_tiny"})
    t2m = TextToMotion(TextToMotionConfig(n_codes=24, dim_txt_hid=16, dim_mot_hid=32, official_quirks=False))
    with torch.no_grad():
        t2m.motion_decoder_step.input_emb.weight[25].mul_(0.2)
    checkpoints.save(root / "T2M_tiny", t2m, opt={"tokenizer_name": "VQ_tiny"})
    shutil.copytree(tiny_corpus / "glove", root / "glove")
    ev = checkpoints.save(root / "evaluator_tiny", TextMotionEvaluator(EvaluatorConfig.demo()), mean=mean, std=std)
    shutil.copytree(tiny_corpus / "glove", ev / "glove")
    assert retrieval_cli.main(["--data", str(tiny_corpus), "--evaluator", str(ev), "--tokenizer",
                               str(root / "VQ_tiny"), "--out", str(root / "retrieval_tiny")]) == 0
    return root


def test_retrieval_answers_a_training_sample_with_itself(model_root, tiny_corpus, monkeypatch):
    monkeypatch.setenv("MOTIONEVAL_CHECKPOINTS", str(model_root))
    train = MotionTextDataset(tiny_corpus, "train")
    samples = [s for s in train if len(s.motion) <= 196][:12]
    words = api.describe([s.motion for s in samples], checkpoint="retrieval_tiny")
    assert words == [s.captions[0].words for s in samples]
    ret = retrieval.load(model_root / "retrieval_tiny")
    vec = WordVectorizer(model_root / "glove")
    index = {s.name: i for i, s in enumerate(train)}
    got = ret.motion_tokens([s.captions[0].tokens for s in samples], vec, n_samples=2)
    assert [got[2 * k] for k in range(len(samples))] == [ret.tokens[index[s.name]] for s in samples]
    assert all(got[2 * k] != got[2 * k + 1] or ret.tokens.count(got[2 * k]) > 1 for k in range(len(samples)))
    motions = api.generate(["a person walks forward"], n_samples=3, checkpoint="retrieval_tiny")
    assert len(motions[0]) == 3 and all(m.ndim == 3 and m.shape[1:] == (22, 3) for m in motions[0])
    assert (model_root / "retrieval_tiny" / "model" / "finest.tar").stat().st_size < 2e6


def test_retrieval_refuses_what_it_cannot_use(model_root, tmp_path):
    with pytest.raises(checkpoints.CheckpointError, match="retrieval baseline"):
        checkpoints.load(model_root / "retrieval_tiny")
    with pytest.raises(checkpoints.CheckpointError, match="not a retrieval baseline"):
        retrieval.load(model_root / "M2T_tiny")
    broken = tmp_path / "retrieval_broken"
    shutil.copytree(model_root / "retrieval_tiny", broken)
    data = torch.load(broken / "model" / "finest.tar", weights_only=True)
    del data["tokens"]
    torch.save(data, broken / "model" / "finest.tar")
    with pytest.raises(checkpoints.CheckpointError, match="missing tokens"):
        retrieval.load(broken)


@pytest.mark.slow
def test_evaluate_cli_table_and_json(model_root, tiny_corpus, tmp_path, capsys):
    out = tmp_path / "result.json"
    rc = evaluate.main(["--data", str(tiny_corpus), "--evaluator", str(model_root / "evaluator_tiny"),
                        "--t2m", str(model_root / "T2M_tiny"), str(model_root / "retrieval_tiny"),
                        "--m2t", str(model_root / "M2T_tiny"), str(model_root / "retrieval_tiny"),
                        "--random-tokens", str(model_root / "VQ_tiny"), "--replications", "2", "--mm-texts", "4", "--mm-samples", "10", "--json", str(out),
                        "--no-progress"])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert "text→motion" in printed and "motion→text" in printed and "shuffled text" in printed
    res = json.loads(out.read_text())
    t2m = res["text_to_motion"]
    assert set(t2m) == {"ground truth", "shuffled text", "random tokens", "T2M_tiny", "retrieval_tiny"}
    for row in t2m.values():
        assert 0 <= row["top1"]["mean"] <= row["top2"]["mean"] <= row["top3"]["mean"] <= 1
        assert row["fid"]["mean"] >= -1e-6 and row["diversity"]["mean"] > 0 and row["top1"]["ci95"] >= 0
    assert "multimodality" in t2m["T2M_tiny"] and "multimodality" not in t2m["ground truth"]
    assert t2m["shuffled text"]["fid"] == t2m["ground truth"]["fid"]  # FID does not look at the texts
    assert t2m["random tokens"]["fid"]["mean"] > t2m["ground truth"]["fid"]["mean"]  # decoded noise is not data
    assert "multimodality" not in t2m["random tokens"]
    m2t = res["motion_to_text"]
    assert {"Bleu_4", "CIDEr", "ROUGE_L", "top3", "mm_dist"} <= set(m2t["M2T_tiny"])
    assert "Bleu_4" not in m2t["ground truth"] and "BERTScore" in res["motion_to_text_notes"]["bertscore"]
    assert res["settings"]["replications"] == 2


def test_random_tokens_baseline_covers_the_ground_truth_lengths(model_root):
    rng = np.random.default_rng(0)
    ids = systems.random_token_lists([40, 7, 3, 196], n_codes=24, unit_length=4, rng=rng)
    assert [len(t) for t in ids] == [10, 1, 1, 49]
    flat = np.concatenate(ids)
    assert flat.min() >= 0 and flat.max() < 24 and len(set(flat.tolist())) > 12  # spread over the codebook
    base = systems.RandomTokens(str(model_root / "VQ_tiny"))
    feats = base.motions([40, 16], np.random.default_rng(1))
    assert [f.shape for f in feats] == [(40, 263), (16, 263)] and all(np.isfinite(f).all() for f in feats)
    again = base.motions([40, 16], np.random.default_rng(1))
    assert all(np.array_equal(a, b) for a, b in zip(feats, again))  # seeded
    assert not np.allclose(feats[0], base.motions([40], np.random.default_rng(2))[0])
    with pytest.raises(checkpoints.CheckpointError, match="tokenizer"):
        systems.RandomTokens(str(model_root / "M2T_tiny"))


def test_evaluate_bad_input(model_root, tiny_corpus, capsys):
    rc = evaluate.main(["--data", str(tiny_corpus), "--evaluator", str(model_root / "M2T_tiny"), "--no-progress"])
    assert rc == 2 and "not an evaluator" in capsys.readouterr().err
    rc = evaluate.main(["--data", str(tiny_corpus), "--evaluator", str(model_root / "evaluator_tiny"),
                        "--split", "val", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "val.txt" in err and "at least 32" in err


def test_evaluator_without_meta_uses_the_official_comp_v6_statistics(model_root, tiny_corpus, tmp_path):
    folder = tmp_path / "evaluator_no_meta"
    shutil.copytree(model_root / "evaluator_tiny", folder)
    shutil.rmtree(folder / "meta")
    ev, mean, std, vec, note = evaluate.load_evaluator(str(folder), tiny_corpus, "cpu")
    data_mean, data_std = load_stats(tiny_corpus)
    assert ev.mean is None and "has no meta/" in note
    assert (mean == data_mean).all() and (std == checkpoint_std(data_std)).all()
    assert (std[:4] == data_std[:4] / 5).all() and (std[4:-4] == data_std[4:-4]).all()
    assert vec.words == WordVectorizer(tiny_corpus / "glove").words
