"""DifferenceSFA: SFA fitted on the time differences, beside the kept inputs. Checked
against SFA on explicit differences, a bouncing ball whose direction must come out as the
slowest feature, steps against sequences, episode starts, state_dict and its errors."""

from __future__ import annotations

import io
import math

import pytest
import torch

import torch_sfa
from torch_sfa.errors import ArgumentError
from torch_sfa.layers.temporal import is_temporal, step_layers, time_difference


def _bouncing(n: int = 4, t: int = 3000, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(n, t, 4) float64 signals: a ball bouncing between walls at a constant speed (a
    triangle wave whose slope, the direction, flips only at a wall), mixed with a fast
    sinusoid and noise; and the direction (n, t) in {-1, +1}."""
    g = torch.Generator().manual_seed(seed)
    time = torch.arange(t, dtype=torch.float64)
    period = 200.0 + 40 * torch.rand(n, 1, generator=g, dtype=torch.float64)
    phase = torch.rand(n, 1, generator=g, dtype=torch.float64)
    saw = (time / period + phase) % 1.0
    ball = 1 - 2 * (2 * saw - 1).abs()  # triangle wave in [-1, 1]
    direction = torch.where(saw < 0.5, 1.0, -1.0).to(torch.float64)
    fast = torch.sin(2.3 * time + 3 * phase)
    noise = 0.01 * torch.randn(n, t, 2, generator=g, dtype=torch.float64)
    sources = torch.stack((ball, fast.expand(n, t)), -1)
    mix = torch.tensor([[1.0, 0.5, 0.2, -0.3], [0.4, -1.0, 0.7, 0.1]], dtype=torch.float64)
    x = sources @ mix + torch.cat((noise, noise.flip(-1)), -1)
    return x, direction


def test_is_a_temporal_fittable_layer():
    layer = torch_sfa.DifferenceSFA(2, keep=1)
    assert is_temporal(layer) and torch_sfa.layers.is_fittable(layer)
    assert torch_sfa.DifferenceSFA is torch_sfa.layers.DifferenceSFA


def test_equals_sfa_on_explicit_differences_and_keeps_inputs():
    x, _ = _bouncing()
    starts = torch.zeros(x.shape[:-1], dtype=torch.bool)
    starts[:, 1000] = True
    layer = torch_sfa.fit(torch_sfa.DifferenceSFA(3, keep=2), x, episode_starts=starts)
    d = time_difference(x, starts)
    ref = torch_sfa.fit(torch_sfa.SFA(3, clip=True), d, episode_starts=starts)
    # the same statistics up to the shift the moments are accumulated around (the first
    # chunk's), so equal to float64 rounding of a conditioned solve
    torch.testing.assert_close(layer.projection, ref.projection, rtol=1e-7, atol=1e-9)
    y = layer(x, episode_starts=starts)
    assert y.shape == (*x.shape[:-1], 5)
    assert torch.equal(y[..., :2], x[..., :2])
    torch.testing.assert_close(y[..., 2:], ref(d), rtol=1e-7, atol=1e-8)


def test_time_difference_is_zero_at_t0_and_starts():
    x = torch.arange(10, dtype=torch.float64).square().view(1, 5, 2)
    starts = torch.tensor([[False, False, True, False, False]])
    d = time_difference(x, starts)
    assert torch.equal(d[0, 0], torch.zeros(2)) and torch.equal(d[0, 2], torch.zeros(2))
    for t in (1, 3, 4):
        assert torch.equal(d[0, t], x[0, t] - x[0, t - 1])


def test_the_balls_direction_is_the_slowest_feature():
    """Positions are the slowest thing in x, so SFA on x (or on [x, dx]) returns the ball's
    position; in the differences the direction, constant between walls, is the slowest."""
    x, direction = _bouncing()
    layer = torch_sfa.fit(torch_sfa.DifferenceSFA(1), x)
    v = layer(x)[..., 0]
    r = torch.corrcoef(torch.stack((v[:, 1:].flatten(), direction[:, 1:].flatten())))[0, 1]
    assert abs(float(r)) > 0.99
    on_x = torch_sfa.fit(torch_sfa.SFA(1), x)(x)[..., 0]
    r_x = torch.corrcoef(torch.stack((on_x.flatten(), direction.flatten())))[0, 1]
    assert abs(float(r_x)) < 0.2  # SFA on the signal itself gives the position, not this


def test_steps_equal_the_sequence_forward():
    x, _ = _bouncing(n=3, t=400)
    layer = torch_sfa.fit(torch_sfa.DifferenceSFA(2, keep=3), x)
    states = [None]
    steps = []
    for t in range(x.shape[1]):
        y, states = step_layers([layer], x[:, t], states)
        steps.append(y)
    torch.testing.assert_close(torch.stack(steps, 1), layer(x), rtol=0, atol=1e-12)


def test_state_dict_round_trip_with_weights_only():
    x, _ = _bouncing(n=2, t=500)
    layer = torch_sfa.fit(torch_sfa.DifferenceSFA(2, keep=1), x)
    buf = io.BytesIO()
    torch.save(layer.state_dict(), buf)
    buf.seek(0)
    fresh = torch_sfa.DifferenceSFA(2, keep=1)
    fresh.load_state_dict(torch.load(buf, weights_only=True))
    assert torch.equal(fresh(x), layer(x))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"out_features": 0}, "out_features"), ({"out_features": 2, "keep": -1}, "keep")],
)
def test_bad_arguments_name_the_argument(kwargs, name):
    with pytest.raises(ArgumentError, match=name):
        torch_sfa.DifferenceSFA(**kwargs)


def test_keep_more_than_the_inputs_is_an_error():
    x, _ = _bouncing(n=2, t=300)
    layer = torch_sfa.fit(torch_sfa.DifferenceSFA(1, keep=9), x)
    with pytest.raises(ValueError, match="keep=9 is more than the input's 4 features"):
        layer(x)


def test_bad_episode_starts_are_an_error():
    x, _ = _bouncing(n=2, t=300)
    layer = torch_sfa.fit(torch_sfa.DifferenceSFA(1), x)
    with pytest.raises(ValueError, match="episode_starts must have shape"):
        layer(x, episode_starts=torch.zeros(2, 5, dtype=torch.bool))
    assert math.isfinite(float(layer(x).abs().max()))
