"""One torch thread per test, for the layers that run tiny models (imported by their conftest.py)."""
import pytest
import torch


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny models are all overhead: one thread avoids OpenMP hand-offs on a busy two-core box."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
