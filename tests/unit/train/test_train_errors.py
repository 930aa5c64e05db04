"""Bad input: each a clear error (exit status 2, one line on stderr) naming the file."""
import pytest

from worker.train import m2t, vq

from .conftest import fast

pytestmark = pytest.mark.slow


def _err(capsys, main, args):
    assert main(args) == 2
    return capsys.readouterr().err


def vq_args(data, out, *extra):
    return fast("--data", data, "--out", out, "--epochs", 1, "--windows", 1, "--batch-size", 16, *extra)


def test_empty_split(corpus_copy, tmp_path, capsys):
    (corpus_copy / "val.txt").write_text("\n")
    err = _err(capsys, vq.main, vq_args(corpus_copy, tmp_path / "o"))
    assert "val.txt" in err and "lists no ids" in err


def test_split_without_usable_clip(corpus_copy, tmp_path, capsys):
    ids = (corpus_copy / "val.txt").read_text().split()
    import numpy as np
    for i in ids:  # every val clip too short for the official filter
        np.save(corpus_copy / "new_joint_vecs" / f"{i}.npy", np.load(corpus_copy / "new_joint_vecs" / f"{i}.npy")[:30])
    err = _err(capsys, vq.main, vq_args(corpus_copy, tmp_path / "o"))
    assert str(corpus_copy / "val.txt") in err and "none of its" in err


def test_missing_texts(corpus_copy, tmp_path, capsys):
    first = (corpus_copy / "train.txt").read_text().split()[0]
    (corpus_copy / "texts" / f"{first}.txt").unlink()
    err = _err(capsys, vq.main, vq_args(corpus_copy, tmp_path / "o"))
    assert "train.txt" in err and f"texts/{first}.txt" in err
    import shutil
    shutil.rmtree(corpus_copy / "texts")
    err = _err(capsys, vq.main, vq_args(corpus_copy, tmp_path / "o"))
    assert str(corpus_copy) in err and "texts/" in err


def test_wrong_kind_and_corrupted_checkpoint(corpus, tokenizer, tmp_path, capsys):
    cap = tmp_path / "m2t"
    assert m2t.main(fast("--data", corpus, "--tokenizer", tokenizer, "--out", cap, "--epochs", 1,
                         "--batch-size", 16)) == 0
    err = _err(capsys, m2t.main, fast("--data", corpus, "--tokenizer", cap, "--out", tmp_path / "x"))
    assert str(cap) in err and "is a motion2text checkpoint, not a tokenizer" in err
    import shutil
    bad = tmp_path / "tokenizer"
    shutil.copytree(tokenizer, bad)
    (bad / "model" / "finest.tar").write_bytes(b"not a checkpoint")
    err = _err(capsys, m2t.main, fast("--data", corpus, "--tokenizer", bad, "--out", tmp_path / "y"))
    assert str(bad / "model" / "finest.tar") in err and "weights_only=False" not in err
    err = _err(capsys, m2t.main, fast("--data", corpus, "--tokenizer", tokenizer, "--out", tmp_path / "z",
                                      "--dropout", "1.5"))
    assert "--dropout 1.5" in err and not (tmp_path / "z").exists()


def test_resume_refuses_other_preset_and_damaged_state(corpus, tmp_path, capsys):
    out = tmp_path / "o"
    assert vq.main(vq_args(corpus, out)) == 0
    err = _err(capsys, vq.main, vq_args(corpus, out, "--resume", "--preset", "paper"))
    assert str(out / "model" / "latest.tar") in err and "preset: 'demo' in the run, 'paper' now" in err
    err = _err(capsys, vq.main, vq_args(corpus, out))
    assert "already holds a training run" in err and "--resume" in err
    err = _err(capsys, vq.main, vq_args(corpus, tmp_path / "fresh", "--resume"))
    assert "nothing to resume" in err
    (out / "model" / "latest.tar").write_bytes(b"\x80\x02garbage")
    err = _err(capsys, vq.main, vq_args(corpus, out, "--resume", "--epochs", 2))
    assert str(out / "model" / "latest.tar") in err and "corrupted" in err and "weights_only=False" not in err
