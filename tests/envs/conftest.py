"""Shared fixtures for the environment tests."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    """Run single-threaded: the test machine's cores are shared, and OpenMP spin-waits
    make small batched ops much slower under contention."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
