"""FastICA recovers mixed non-Gaussian sources."""

import pytest
import torch

from torch_sfa import FastICA, fit, pca_ica_stack, pca_stack


def _sources(t=5000):
    g = torch.Generator().manual_seed(0)
    time = torch.arange(t, dtype=torch.float64)
    s = torch.stack(
        [
            torch.sign(torch.sin(time * 0.013)),  # square wave
            torch.rand(t, generator=g, dtype=torch.float64) * 2 - 1,  # uniform
            torch.sin(time * 0.05),  # sine
        ],
        -1,
    )
    mix = torch.tensor([[1.0, 0.5, 0.3], [0.4, 1.0, 0.8], [0.2, 0.6, 1.0]], dtype=torch.float64)
    return s, s @ mix.T


def _best_abs_corr(s, y):
    c = torch.corrcoef(torch.cat([s, y], -1).T)[: s.shape[1], s.shape[1] :]
    return c.abs().max(1).values


@pytest.mark.parametrize("fun", ["logcosh", "pow3"])
def test_recovers_three_sources(fun):
    s, x = _sources()
    ica = FastICA(3, fun=fun, seed=0, max_iter=500).fit(x)
    assert bool(ica.converged)
    assert bool((_best_abs_corr(s, ica(x)) > 0.99).all())


def test_not_converged_warns():
    s, x = _sources(1000)
    with pytest.warns(RuntimeWarning, match="FastICA.*converge"):
        ica = FastICA(3, max_iter=1, tol=1e-12).fit(x)
    assert not bool(ica.converged)


def test_baseline_stacks():
    s, x = _sources(2000)
    x = torch.cat([x, x @ torch.randn(3, 3, dtype=torch.float64)], -1)
    y = fit(pca_stack(3), x)(x)
    assert y.shape == (2000, 3)
    y = fit(pca_ica_stack(3, seed=0), x)(x)
    assert bool((_best_abs_corr(s, y) > 0.99).all())
