"""slowness (Delta, eta) and correlation tables."""

import math

import numpy as np
import torch

from torch_sfa import slowness
from torch_sfa.analysis import best_correlations, correlation


def test_eta_counts_oscillations_of_a_sine():
    t = 2000
    time = torch.arange(t, dtype=torch.float64)
    y = torch.stack(
        [5 * torch.sin(2 * math.pi * 3 * time / t) + 2, torch.sin(2 * math.pi * 10 * time / t)], -1
    )
    delta, eta = slowness(y)
    torch.testing.assert_close(
        eta, torch.tensor([3.0, 10.0], dtype=torch.float64), rtol=1e-3, atol=0
    )
    w = 2 * math.pi * 3 / t
    assert abs(float(delta[0]) - w**2) / w**2 < 1e-3


def test_episode_starts_exclude_crossings_and_constant_is_nan():
    y = torch.zeros(10, 2, dtype=torch.float64)
    y[5:, 0] = 1.0
    starts = torch.zeros(10, dtype=torch.bool)
    starts[5] = True
    delta, eta = slowness(y, starts)
    assert float(delta[0]) == 0.0 and math.isnan(float(delta[1]))
    assert float(slowness(y)[0][0]) > 0


def test_correlation_matches_numpy_and_best_is_signed():
    g = torch.Generator().manual_seed(0)
    f = torch.randn(3, 100, 4, generator=g, dtype=torch.float64)
    d = torch.stack(
        [-2 * f[..., 1] + 0.1 * torch.randn(3, 100, generator=g, dtype=torch.float64), f[..., 3]],
        -1,
    )
    r = correlation(f, d)
    ref = np.corrcoef(np.concatenate([d.reshape(-1, 2), f.reshape(-1, 4)], 1).T)[:2, 2:]
    np.testing.assert_allclose(r.numpy(), ref, atol=1e-12)
    idx, corr = best_correlations(f, d)
    assert idx.tolist() == [1, 3] and float(corr[0]) < -0.99 and float(corr[1]) > 0.999
