"""The evaluator trainer on a tiny corpus: the loss goes down, the folder reloads strictly as an evaluator,
resuming continues the run, bad input is one clear line."""
import json

import pytest

from worker.tm2t import checkpoints
from worker.train import evaluator as trainer

ARGS = ["--batch-size", "8", "--movement-epochs", "1", "--no-progress", "--lr", "1e-3"]


@pytest.mark.slow
def test_trains_reloads_and_resumes(tiny_corpus, tmp_path, capsys):
    out = tmp_path / "ev"
    assert trainer.main(["--data", str(tiny_corpus), "--out", str(out), "--epochs", "4", *ARGS]) == 0
    log = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["phase"] for r in log] == ["movement", "co-embedding", "co-embedding", "co-embedding", "co-embedding"]
    co = [r["loss"] for r in log[1:]]
    assert co[-1] < co[0]  # the contrastive loss decreases
    assert all("val_loss" in r and "val_mm_dist" in r for r in log[1:])
    ck = checkpoints.load(out, kind="evaluator")
    assert ck.model.cfg.dim_coemb_hidden == 128 and ck.mean.shape == (263,) and (out / "glove").is_dir()
    assert trainer.main(["--data", str(tiny_corpus), "--out", str(out), "--epochs", "5", "--resume", *ARGS]) == 0
    assert len((out / "train_log.jsonl").read_text().splitlines()) == 6
    # a resume with another preset is refused, naming the state file
    assert trainer.main(["--data", str(tiny_corpus), "--out", str(out), "--epochs", "6", "--resume",
                         "--preset", "paper", *ARGS]) == 2
    assert "latest.tar" in capsys.readouterr().err


def test_bad_input_is_one_clear_line(tiny_corpus, tmp_path, capsys):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(tiny_corpus, broken)
    victim = (broken / "train.txt").read_text().split()[0]
    (broken / "texts" / f"{victim}.txt").unlink()
    assert trainer.main(["--data", str(broken), "--out", str(tmp_path / "o1"), *ARGS]) == 2
    err = capsys.readouterr().err
    assert f"{victim}.txt" in err and err.count("\n") == 1
    (broken / "train.txt").write_text("\n")
    assert trainer.main(["--data", str(broken), "--out", str(tmp_path / "o2"), *ARGS]) == 2
    assert "train.txt" in capsys.readouterr().err
    shutil.rmtree(broken / "glove")
    assert trainer.main(["--data", str(broken), "--out", str(tmp_path / "o3"), *ARGS]) == 2
    assert "our_vab_data.npy" in capsys.readouterr().err
