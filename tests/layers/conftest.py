"""Shared data generators for the layer tests."""

import torch


def random_walk(t: int, d: int, *, seed: int = 0, dtype=torch.float64, batch: int | None = None):
    """A mixed random walk plus white noise: slow and fast directions, full rank."""
    g = torch.Generator().manual_seed(seed)
    shape = (t, d) if batch is None else (batch, t, d)
    walk = torch.randn(shape, generator=g, dtype=torch.float64).cumsum(-2) * 0.1
    fast = torch.randn(shape, generator=g, dtype=torch.float64)
    mix = torch.randn(d, d, generator=g, dtype=torch.float64)
    return ((walk + fast) @ mix).to(dtype)
