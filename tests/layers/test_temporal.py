"""Temporal layers (Difference, TimeDelay, TimeFrames as a delay embedding, EchoState)
against closed forms: what they give at t=0 and at episode starts, steps equal sequences,
and velocities of known linear systems come out linearly."""

from __future__ import annotations

import math

import pytest
import torch

import torch_sfa
from torch_sfa.errors import ArgumentError
from torch_sfa.layers.temporal import FirstFeatures, is_temporal, run_with_starts, step_layers


def _r2(states: torch.Tensor, target: torch.Tensor) -> float:
    """R^2 of the least-squares fit of target (N,) on states (N, S) plus a bias."""
    a = torch.cat((states, torch.ones(states.shape[0], 1, dtype=states.dtype)), 1)
    coef = torch.linalg.lstsq(a, target.unsqueeze(1)).solution
    res = target - (a @ coef).squeeze(1)
    return 1.0 - float(res.square().sum() / (target - target.mean()).square().sum())


def _steps(layer: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    """Run (N, T, D) through ``layer.step`` one step at a time (every sequence one episode)."""
    states = [None]
    out = []
    for t in range(x.shape[1]):
        y, states = step_layers([layer], x[:, t], states)
        out.append(y)
    return torch.stack(out, 1)


def test_exported():
    for name in ("Difference", "TimeDelay", "EchoState"):
        assert getattr(torch_sfa, name) is getattr(torch_sfa.layers, name)
        assert is_temporal(getattr(torch_sfa, name)())
    assert not is_temporal(torch_sfa.SFA())


# -- Difference ----------------------------------------------------------------------------
def test_difference_closed_form_zero_at_t0_and_episode_starts():
    x = torch.arange(12, dtype=torch.float64).square().view(1, 6, 2)  # (1, 6, 2)
    starts = torch.tensor([[False, False, False, True, False, False]])
    y = torch_sfa.Difference()(x, episode_starts=starts)
    assert y.shape == (1, 6, 4)
    assert torch.equal(y[..., :2], x)
    d = y[..., 2:]
    assert torch.equal(d[0, 0], torch.zeros(2))  # t=0: no predecessor
    assert torch.equal(d[0, 3], torch.zeros(2))  # episode start: none in its episode
    for t in (1, 2, 4, 5):
        assert torch.equal(d[0, t], x[0, t] - x[0, t - 1])
    only = torch_sfa.Difference("difference")(x, episode_starts=starts)
    assert torch.equal(only, d)


def test_difference_without_starts_and_marks():
    x = torch.randn(3, 7, 2, dtype=torch.float64)
    d = torch_sfa.Difference("difference")(x)
    assert torch.equal(d[:, 0], torch.zeros(3, 2))
    assert torch.allclose(d[:, 1:], x[:, 1:] - x[:, :-1])
    starts = torch.zeros(3, 7, dtype=torch.bool)
    starts[1, 3] = True
    assert torch.equal(torch_sfa.Difference().transform_starts(starts), starts)


def test_difference_steps_equal_sequence():
    x = torch.randn(4, 9, 3, dtype=torch.float64)
    for mode in ("both", "difference"):
        layer = torch_sfa.Difference(mode)
        assert torch.allclose(_steps(layer, x), layer(x))


def test_difference_bad_mode():
    with pytest.raises(ArgumentError, match="Difference.*mode"):
        torch_sfa.Difference("velocity")


def test_sfa_on_differences_carries_the_velocity():
    """x_t = sin(w t + phi) plus a fast distractor n_t. A unit-variance sinusoid of frequency
    w has delta = 2 (1 - cos w), and so has its difference (a shifted sinusoid of the same
    frequency): SFA(2) on [x, n, dx, dn] returns two features with that delta, spanning the
    velocity; SFA(2) on [x, n] alone does not carry it."""
    g = torch.Generator().manual_seed(0)
    w, t_len, n_seq = 0.05, 400, 64
    t = torch.arange(t_len, dtype=torch.float64)
    phi = 2 * math.pi * torch.rand(n_seq, 1, generator=g, dtype=torch.float64)
    x = torch.sin(w * t + phi)
    noise = torch.randn(n_seq, t_len, generator=g, dtype=torch.float64)
    data = torch.stack((x, noise), -1)  # (n, T, 2)
    velocity = w * torch.cos(w * t + phi)  # dx/dt

    feats = torch_sfa.Difference()(data)[:, 1:]  # drop t=0 (no difference)
    sfa = torch_sfa.SFA(2).fit(feats)
    y = sfa(feats)
    expected = 2 * (1 - math.cos(w))
    assert torch.allclose(sfa.delta, torch.full((2,), expected, dtype=torch.float64), rtol=0.02)
    v = velocity[:, 1:].reshape(-1)
    assert _r2(y.reshape(-1, 2), v) > 0.999

    plain = torch_sfa.SFA(2).fit(data)
    assert _r2(plain(data).reshape(-1, 2), velocity.reshape(-1)) < 0.1


# -- TimeDelay and TimeFrames ------------------------------------------------------------------
def test_time_delay_closed_form_repeats_episode_first_step():
    x = torch.arange(8, dtype=torch.float64).view(1, 8, 1)
    starts = torch.zeros(1, 8, dtype=torch.bool)
    starts[0, 4] = True
    y = torch_sfa.TimeDelay(frames=3, gap=1)(x, episode_starts=starts)
    assert y.shape == (1, 8, 3)
    expected = [[0, 0, 0], [0, 0, 1], [0, 1, 2], [1, 2, 3], [4, 4, 4], [4, 4, 5], [4, 5, 6]]
    expected += [[5, 6, 7]]
    assert y[0].tolist() == [[float(v) for v in row] for row in expected]
    gap2 = torch_sfa.TimeDelay(frames=2, gap=2)(x, episode_starts=starts)
    assert gap2[0, :, 0].tolist() == [0.0, 0.0, 0.0, 1.0, 4.0, 4.0, 4.0, 5.0]
    assert torch.equal(torch_sfa.TimeDelay(3, 1).transform_starts(starts), starts)


def test_time_delay_steps_equal_sequence():
    x = torch.randn(3, 10, 2, dtype=torch.float64)
    layer = torch_sfa.TimeDelay(frames=4, gap=2)
    assert torch.allclose(_steps(layer, x), layer(x))


def test_time_frames_is_a_delay_embedding_with_more_frames():
    """TimeFrames(frames=4, gap=2) already gives [x_(t-6), x_(t-4), x_(t-2), x_t] (oldest
    first) on the shortened axis: the same as TimeDelay past its first window."""
    x = torch.randn(2, 12, 3, dtype=torch.float64)
    frames = torch_sfa.TimeFrames(frames=4, gap=2)(x)
    assert frames.shape == (2, 6, 12)
    for j, lag in enumerate((6, 4, 2, 0)):
        assert torch.equal(frames[:, :, 3 * j : 3 * j + 3], x[:, 6 - lag : 12 - lag])
    assert torch.equal(torch_sfa.TimeDelay(frames=4, gap=2)(x)[:, 6:], frames)


def test_sfa_on_time_delays_carries_the_velocity():
    """The same closed form as with differences: [x_(t-1), x_t] spans x_t - x_(t-1)."""
    g = torch.Generator().manual_seed(1)
    w, t_len = 0.05, 400
    t = torch.arange(t_len, dtype=torch.float64)
    phi = 2 * math.pi * torch.rand(32, 1, generator=g, dtype=torch.float64)
    data = torch.stack((torch.sin(w * t + phi), torch.randn(32, t_len, generator=g).double()), -1)
    feats = torch_sfa.TimeDelay(frames=2)(data)[:, 1:]
    y = torch_sfa.SFA(2).fit(feats)(feats)
    assert _r2(y.reshape(-1, 2), torch.cos(w * t + phi)[:, 1:].reshape(-1)) > 0.999


# -- EchoState ---------------------------------------------------------------------------------
def _oscillator(n: int, t_len: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Damped oscillators x_t = a r^t cos(w t + phi), a new one at t = t_len // 2 (an episode
    start); returns x (n, T, 1), the velocity x_t - x_(t-1) (n, T) and the starts (n, T)."""
    g = torch.Generator().manual_seed(seed)
    half = t_len // 2
    t = torch.arange(half, dtype=torch.float64)
    parts = []
    for _ in range(2):
        a = 0.5 + torch.rand(n, 1, generator=g, dtype=torch.float64)
        phi = 2 * math.pi * torch.rand(n, 1, generator=g, dtype=torch.float64)
        w = 0.1 + 0.1 * torch.rand(n, 1, generator=g, dtype=torch.float64)
        parts.append(a * 0.995**t * torch.cos(w * t + phi))
    x = torch.cat(parts, 1)
    v = torch.zeros_like(x)
    v[:, 1:] = x[:, 1:] - x[:, :-1]
    starts = torch.zeros(n, t_len, dtype=torch.bool)
    starts[:, half] = True
    return x.unsqueeze(-1), v, starts


def test_echo_state_velocity_is_linearly_recoverable():
    x, v, starts = _oscillator(64, 300, seed=0)
    esn = torch_sfa.EchoState(100, spectral_radius=0.9, input_scaling=0.5, seed=3).fit(x)
    h = esn(x, episode_starts=starts)
    assert h.shape == (64, 300, 100)
    # every step that has a predecessor in its episode (not t=0, not the start)
    keep = torch.ones(300, dtype=torch.bool)
    keep[0] = keep[150] = False
    assert _r2(h[:, keep].reshape(-1, 100), v[:, keep].reshape(-1)) > 0.99
    # the readout fitted on these oscillators predicts the velocity of fresh ones
    x2, v2, s2 = _oscillator(64, 300, seed=1)
    h1 = h[:, keep].reshape(-1, 100)
    a = torch.cat((h1, torch.ones(h1.shape[0], 1, dtype=h1.dtype)), 1)
    coef = torch.linalg.lstsq(a, v[:, keep].reshape(-1, 1)).solution
    h2 = esn(x2, episode_starts=s2)[:, keep].reshape(-1, 100)
    pred = (torch.cat((h2, torch.ones(h2.shape[0], 1, dtype=h2.dtype)), 1) @ coef).squeeze(1)
    target = v2[:, keep].reshape(-1)
    r2 = 1 - float((target - pred).square().sum() / (target - target.mean()).square().sum())
    assert r2 > 0.99


def test_echo_state_resets_at_episode_starts_and_steps_equal_sequence():
    x, _, starts = _oscillator(4, 40, seed=2)
    esn = torch_sfa.EchoState(20, leak_rate=0.5, bias_scaling=0.3, seed=0).fit(x)
    h = esn(x, episode_starts=starts)
    alone = esn(x[:, 20:])  # the second episode on its own, from the zero state
    assert torch.allclose(h[:, 20:], alone)
    assert not torch.allclose(esn(x)[:, 20:], alone)  # without the starts it runs on
    assert torch.allclose(_steps(esn, x[:, :20]), h[:, :20])


def test_echo_state_spectral_radius_and_seed():
    x = torch.randn(2, 30, 5, dtype=torch.float64)
    a = torch_sfa.EchoState(30, spectral_radius=0.7, seed=5).fit(x)
    assert math.isclose(float(torch.linalg.eigvals(a.w).abs().max()), 0.7, rel_tol=1e-9)
    b = torch_sfa.EchoState(30, spectral_radius=0.7, seed=5).fit(x * 3 + 1)
    assert torch.equal(a.w, b.w) and torch.equal(a.w_in, b.w_in)  # the seed alone decides
    assert torch.allclose(a(x), b(x * 3 + 1))  # the input is standardized
    c = torch_sfa.EchoState(30, spectral_radius=0.7, seed=6).fit(x)
    assert not torch.equal(a.w, c.w)
    both = torch_sfa.EchoState(30, include_input=True, seed=5).fit(x)
    assert both(x).shape == (2, 30, 35) and torch.equal(both(x)[..., :5], x)
    assert both.out_features == 35


def test_echo_state_state_dict_round_trip():
    x = torch.randn(2, 30, 5, dtype=torch.float64)
    a = torch_sfa.EchoState(10, seed=1).fit(x)
    b = torch_sfa.EchoState(10)
    b.load_state_dict(a.state_dict())
    assert torch.equal(a(x), b(x))


def test_echo_state_in_a_fitted_stack():
    """torch_sfa.fit fits the reservoir (its input scaling) and the SFA after it."""
    x, v, starts = _oscillator(16, 200, seed=4)
    stack = torch.nn.Sequential(torch_sfa.EchoState(50, seed=0), torch_sfa.SFA(4))
    torch_sfa.fit(stack, x, episode_starts=starts)
    assert stack(x).shape == (16, 200, 4)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"units": 0}, "units"),
        ({"spectral_radius": -1.0}, "spectral_radius"),
        ({"input_scaling": 0.0}, "input_scaling"),
        ({"leak_rate": 1.5}, "leak_rate"),
        ({"leak_rate": 0.0}, "leak_rate"),
        ({"bias_scaling": float("nan")}, "bias_scaling"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_echo_state_bad_arguments(kwargs, name):
    with pytest.raises(ArgumentError) as err:
        torch_sfa.EchoState(**kwargs)
    assert err.value.owner == "EchoState" and err.value.name == name


def test_bad_inputs_name_the_layer():
    with pytest.raises(ValueError, match="Difference: expects"):
        torch_sfa.Difference()(torch.zeros(3))
    with pytest.raises(ValueError, match="TimeDelay: episode_starts must have shape"):
        bad = torch.zeros(2, 4, dtype=torch.bool)
        torch_sfa.TimeDelay()(torch.zeros(2, 5, 1), episode_starts=bad)
    with pytest.raises(ArgumentError, match="TimeDelay"):
        torch_sfa.TimeDelay(frames=0)
    with pytest.raises(torch_sfa.NotFittedError, match="EchoState"):
        torch_sfa.EchoState()(torch.zeros(2, 5, 1))


def test_step_layers_keeps_finished_rows():
    """Rows that stop stepping keep their state; the others go on as if alone."""
    x = torch.randn(3, 6, 2, dtype=torch.float64)
    layers = [torch_sfa.Difference(), FirstFeatures(3)]
    states: list = [None, None]
    out = torch.zeros(3, 6, 3, dtype=torch.float64)
    for t in range(6):
        rows = torch.arange(3) if t < 3 else torch.tensor([0, 2])
        y, states = step_layers(layers, x[rows, t], states, rows=rows, episodes=3)
        out[rows, t] = y
    full = torch_sfa.Difference()(x)[..., :3]
    assert torch.allclose(out[[0, 2]], full[[0, 2]])
    assert torch.allclose(out[1, :3], full[1, :3])


def test_run_with_starts_hands_the_starts_to_temporal_layers():
    x = torch.randn(2, 8, 3, dtype=torch.float64)
    starts = torch.zeros(2, 8, dtype=torch.bool)
    starts[0, 5] = True
    layers = [torch_sfa.Difference(), FirstFeatures(4), torch_sfa.TimeDelay(2)]
    y = run_with_starts(layers, x, starts)
    d = torch_sfa.Difference()(x, episode_starts=starts)[..., :4]
    assert torch.equal(y, torch_sfa.TimeDelay(2)(d, episode_starts=starts))
    assert torch.equal(run_with_starts(layers, x, None), torch.nn.Sequential(*layers)(x))


def test_fit_hands_episode_starts_to_temporal_layers():
    """torch_sfa.fit gives a temporal layer the chunk's episode starts (as a rollout resets
    it per episode), so no difference crosses an episode start during the fit."""
    g = torch.Generator().manual_seed(0)
    x = torch.randn(3, 200, 4, generator=g, dtype=torch.float64).cumsum(1)
    starts = torch.zeros(3, 200, dtype=torch.bool)
    starts[:, [0, 70, 140]] = True
    stack = torch_sfa.fit(
        torch.nn.Sequential(torch_sfa.Difference("difference"), torch_sfa.SFA(2)),
        x,
        episode_starts=starts,
    )
    d = torch.zeros_like(x)
    d[:, 1:] = x[:, 1:] - x[:, :-1]
    d[starts] = 0  # the difference at an episode start is 0
    ref = torch_sfa.SFA(2).fit(d, starts)
    torch.testing.assert_close(stack[1].projection, ref.projection, rtol=0, atol=1e-10)
