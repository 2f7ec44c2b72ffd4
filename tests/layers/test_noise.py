"""Noise: active only in training mode, reproducible, relative scaling."""

import pytest
import torch

from torch_sfa import Noise


def test_identity_in_eval_mode():
    x = torch.randn(5, 100, 3)
    n = Noise(1.0).eval()
    assert n(x) is x


def test_training_adds_gaussian_noise_of_given_std():
    x = torch.zeros(20000, 4, dtype=torch.float64)
    y = Noise(0.5, seed=0)(x)
    assert abs(float(y.std()) - 0.5) < 0.01 and abs(float(y.mean())) < 0.01
    assert y.dtype == torch.float64


def test_seed_and_generator_reproducible():
    x = torch.zeros(50, 3)
    torch.testing.assert_close(Noise(1.0, seed=3)(x), Noise(1.0, seed=3)(x))
    g1, g2 = torch.Generator().manual_seed(7), torch.Generator().manual_seed(7)
    torch.testing.assert_close(Noise(1.0, generator=g1)(x), Noise(1.0, generator=g2)(x))
    assert not torch.equal(Noise(1.0, seed=3)(x), Noise(1.0, seed=4)(x))


def test_relative_std_scales_with_input_rms_std():
    x = torch.randn(20000, 5, dtype=torch.float64) * 100 + 1000
    noise = Noise(0.1, relative=True, seed=0)(x) - x
    assert abs(float(noise.std()) - 10.0) < 0.3


def test_gradient_passes_through():
    x = torch.randn(10, 2, requires_grad=True)
    Noise(0.1, seed=0)(x).sum().backward()
    torch.testing.assert_close(x.grad, torch.ones_like(x))


def test_relative_total_scales_with_the_total_spread():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(20000, 16, generator=g, dtype=torch.float64) * torch.arange(1, 17)
    total = float(x.var(0, correction=0).sum().sqrt())
    rms = float(x.var(0, correction=0).mean().sqrt())
    noisy_total = Noise(0.01, relative="total", seed=1).train()(x) - x
    noisy_rms = Noise(0.01, relative=True, seed=1).train()(x) - x
    assert abs(float(noisy_total.std()) / (0.01 * total) - 1) < 0.02
    assert abs(float(noisy_rms.std()) / (0.01 * rms) - 1) < 0.02
    assert total == pytest.approx(rms * 4, rel=1e-12)  # sqrt(16) features


def test_relative_rejects_unknown_modes():
    with pytest.raises(ValueError, match="Noise: relative must be"):
        Noise(0.1, relative="pixel")
