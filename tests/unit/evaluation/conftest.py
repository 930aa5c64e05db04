"""A tiny MotionEval-Synth corpus (official layout) shared by the evaluation tests, and one thread for torch."""
import pytest
import torch

from worker.motion.synth.corpus import write_corpus


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "corpus"
    write_corpus(out, 84, seed=3, progress=False, splits=(0.5, 0.1, 0.4), jobs=1)
    return out
