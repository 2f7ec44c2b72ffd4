"""Fixtures shared by every test folder."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    """Run each test single-threaded: the tests' small batched ops are much faster that way
    on a shared 2-core machine, where idle OpenMP threads spin-wait under contention."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
