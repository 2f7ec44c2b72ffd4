"""Fixtures shared by every test folder."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    """Run each test single-threaded: the small batched ops of the tests are much faster so
    on a shared 2-core machine, where OpenMP spin-waits under contention."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
