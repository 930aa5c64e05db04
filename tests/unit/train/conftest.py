"""Fixtures: a tiny MotionEval-Synth corpus and a tokenizer trained on it (each made once per session)."""
import json
import shutil

import pytest

from tests.torch_threads import one_torch_thread  # noqa: F401 -- autouse: one torch thread
from worker.motion.synth import write_corpus

N_CLIPS = 30


@pytest.fixture(scope="session")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth") / "synth"
    write_corpus(root, N_CLIPS, seed=1, progress=False, jobs=1)
    return root


@pytest.fixture
def corpus_copy(corpus, tmp_path):
    """A copy of the corpus the test may damage."""
    dst = tmp_path / "synth"
    shutil.copytree(corpus, dst)
    return dst


def fast(*args):
    return [*map(str, args), "--no-progress", "--threads", "1", "--seed", "0"]


@pytest.fixture(scope="session")
def tokenizer(corpus, tmp_path_factory):
    """A demo tokenizer trained for 2 epochs, and the corpus tokenised with it (into <corpus>/tokenizer)."""
    from worker.train import tokenize, vq

    out = tmp_path_factory.mktemp("ckpt") / "tokenizer"
    assert vq.main(fast("--data", corpus, "--out", out, "--epochs", 2, "--windows", 2, "--batch-size", 16,
                        "--lr", "1e-3", "--reset-dead", 2)) == 0
    assert tokenize.main(["--data", str(corpus), "--tokenizer", str(out), "--no-progress", "--threads", "1"]) == 0
    return out


def log_of(folder):
    return [json.loads(line) for line in (folder / "train_log.jsonl").read_text().splitlines()]
