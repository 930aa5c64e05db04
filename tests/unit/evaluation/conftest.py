"""A tiny MotionEval-Synth corpus (official layout) shared by the evaluation tests, and one thread for torch."""
import pytest

from tests.torch_threads import one_torch_thread  # noqa: F401 -- autouse: one torch thread
from worker.motion.synth.corpus import write_corpus


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "corpus"
    write_corpus(out, 84, seed=3, progress=False, splits=(0.5, 0.1, 0.4), jobs=1)
    return out
