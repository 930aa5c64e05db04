"""Motion→text caption metrics: the official reference rule, and the scores equal pycocoevalcap's run
directly on the same strings."""
import builtins

import pytest
from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.rouge.rouge import Rouge

from worker.train import caption_metrics as cm

CANDS = ["a person walk forward", "a man jump up and down", "someone wave his right hand", "a person turn left"]
REFS = [["a person walk forward slowly", "a man walk forward", "someone walk ahead", "a person stroll"],
        ["a person jump", "a man jump up and down twice"],
        ["a person wave the right hand"],
        ["a person turn around to the left", "someone turn left", "a man spin left"]]


def test_exactly_three_references():
    assert cm.three_references(["a", "b", "c", "d"]) == ["a", "b", "c"]
    assert cm.three_references(["a", "b"]) == ["a", "b", "a"]
    assert cm.three_references(["a"]) == ["a", "a", "a"]
    with pytest.raises(ValueError):
        cm.three_references([])
    assert cm.reference_string(["a/DET", "person/NOUN", "walk/VERB"]) == "a person walk"


def test_scores_equal_pycocoevalcap_run_directly():
    ours = cm.nlg_scores(CANDS, REFS)
    gts = {i: cm.three_references(r) for i, r in enumerate(REFS)}
    res = {i: [c] for i, c in enumerate(CANDS)}
    bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    assert [ours[f"Bleu_{n}"] for n in range(1, 5)] == pytest.approx(bleu, abs=1e-12)
    assert ours["ROUGE_L"] == pytest.approx(Rouge().compute_score(gts, res)[0], abs=1e-12)
    assert ours["CIDEr"] == pytest.approx(Cider().compute_score(gts, res)[0], abs=1e-12)
    assert ours["empty_candidates"] == 0
    assert 0 < ours["Bleu_4"] < ours["Bleu_1"] <= 1


def test_identical_candidates_score_one_and_empty_ones_nothing():
    refs = [["a person walk forward"] * 3, ["a man jump up and down"] * 3]
    perfect = cm.nlg_scores(["a person walk forward", "a man jump up and down"], refs)
    assert perfect["Bleu_4"] == pytest.approx(1.0, abs=1e-6)
    assert perfect["ROUGE_L"] == pytest.approx(1.0)
    half = cm.nlg_scores(["a person walk forward", ""], refs)
    assert half["empty_candidates"] == 1 and half["ROUGE_L"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="2 candidates but 1"):
        cm.nlg_scores(["a", "b"], refs[:1])


def test_bertscore_missing_is_a_message_not_zero(monkeypatch):
    real_import = builtins.__import__

    def no_bert(name, *args, **kwargs):
        if name == "bert_score":
            raise ImportError("No module named 'bert_score'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_bert)
    value, why = cm.bert_score(CANDS, REFS)
    assert value is None and "not installed" in why and "BERTScore" in why
