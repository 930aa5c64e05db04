"""Pieces of the starter-models command that need no training: stage processes, failures, shipping."""
import pytest

from worker.train import starter
from worker.train.loop import TrainError


def test_a_failing_stage_is_reported_with_its_log(tmp_path):
    job = starter.Job("vq", "worker.train.vq", ["--data", str(tmp_path / "missing"), "--out", str(tmp_path / "o")])
    with pytest.raises(TrainError) as err:
        starter.run_jobs([job], tmp_path, progress=False)
    msg = str(err.value)
    assert str(tmp_path / "vq.log") in msg and "the vq stage failed (exit 2)" in msg
    assert str(tmp_path / "missing" / "Mean.npy") in msg and "not found" in msg


def test_shipping_copies_weights_without_optimiser_states(tmp_path):
    src, dst = tmp_path / "src", tmp_path / "dst"
    (src / "model").mkdir(parents=True)
    (src / "meta").mkdir()
    for name, data in (("opt.txt", b"name: x\n"), ("model/finest.tar", b"w"), ("model/latest.tar", b"big"),
                       ("meta/mean.npy", b"m"), ("train_log.jsonl", b"{}\n")):
        (src / name).write_bytes(data)
    starter._copy_model(src, dst)
    assert sorted(p.relative_to(dst).as_posix() for p in dst.rglob("*") if p.is_file()) == [
        "meta/mean.npy", "model/finest.tar", "opt.txt", "train_log.jsonl"]


def test_demo_refuses_a_used_work_folder(tmp_path, capsys):
    (tmp_path / "w").mkdir()
    (tmp_path / "w" / "x").write_text("")
    assert starter.main(["--work", str(tmp_path / "w"), "--out", str(tmp_path / "o")]) == 2
    assert "already exists" in capsys.readouterr().err
    assert starter.main(["--work", str(tmp_path / "none"), "--out", str(tmp_path / "o"), "--only-ship"]) == 2
    assert "holds no trained models" in capsys.readouterr().err
