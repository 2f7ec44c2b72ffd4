"""Settings shared by every test folder."""

import pytest
import torch

# Tests run single-threaded: their small batched ops are much faster that way on a shared
# 2-core machine, where idle OpenMP threads spin-wait under contention (25x measured here).
# Set at import too, so module- and session-scoped fixtures run single-threaded as well.
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _one_thread():
    """Restore one thread after a test that changed it (e2e runs set their own)."""
    yield
    torch.set_num_threads(1)
