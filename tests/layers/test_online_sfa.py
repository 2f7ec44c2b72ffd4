"""OnlineSFA and the stack-level `update`: against batch SFA and a direct float64 solve of
the exponentially weighted moments; alignment, state, errors."""

from __future__ import annotations

import copy
import io
import math

import pytest
import torch

import torch_sfa as ts
from torch_sfa.errors import ArgumentError
from torch_sfa.online import online_layers, online_sfa_stack, update


def _signals(n: int = 4, t: int = 600, d: int = 6, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    slow = torch.randn(n, t, d, generator=g, dtype=torch.float64).cumsum(1) * 0.1
    return slow + torch.randn(n, t, d, generator=g, dtype=torch.float64)


def _weighted_reference(x: torch.Tensor, half_life: float, k: int) -> tuple[torch.Tensor, ...]:
    """The weighted SFA solved directly: every frame weighted by 0.5^(age / half_life),
    age in frames (N frames per time step), Cholesky whitening, eigh."""
    n, t, _ = x.shape
    age = torch.arange(t - 1, -1, -1, dtype=torch.float64) * n
    w = 0.5 ** (age / half_life)
    mean = torch.einsum("ntd,t->d", x, w) / (n * w.sum())
    xc = x - mean
    cov = torch.einsum("ntd,nte,t->de", xc, xc, w) / (n * w.sum())
    dx, wd = x.diff(dim=1), w[1:]
    dcov = torch.einsum("ntd,nte,t->de", dx, dx, wd) / (n * wd.sum())
    inv = torch.linalg.inv(torch.linalg.cholesky(cov))
    vals, vecs = torch.linalg.eigh(inv @ dcov @ inv.T)
    return mean, inv.T @ vecs[:, :k], vals[:k]


def _stationary(n: int, t: int, d: int, seed: int = 0) -> torch.Tensor:
    """Mixed sines of slow and fast frequencies with random phases, plus noise."""
    g = torch.Generator().manual_seed(seed)
    freq = torch.linspace(0.01, 1.0, d, dtype=torch.float64)
    phase = torch.rand(n, 1, d, generator=g, dtype=torch.float64) * 2 * math.pi
    steps = torch.arange(t, dtype=torch.float64)[None, :, None]
    mix = torch.randn(d, d, generator=torch.Generator().manual_seed(99), dtype=torch.float64)
    noise = 0.1 * torch.randn(n, t, d, generator=g, dtype=torch.float64)
    return torch.sin(steps * freq + phase) @ mix + noise


def _abs_corr(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    a = a.reshape(-1, a.shape[-1])
    b = b.reshape(-1, b.shape[-1])
    a, b = a - a.mean(0), b - b.mean(0)
    return ((a * b).sum(0) / (a.norm(dim=0) * b.norm(dim=0))).abs()


def test_updates_without_forgetting_are_batch_sfa():
    x = _signals()
    ref = ts.SFA(3).fit(x)
    online = ts.OnlineSFA(3, solve_every=10**9, align="none")
    for a in range(0, x.shape[1], 37):  # chunks that continue each other in time
        online.update(x[:, a : a + 37])
    online.solve()
    torch.testing.assert_close(online.projection, ref.projection, rtol=0, atol=1e-12)
    torch.testing.assert_close(online.delta, ref.delta, rtol=0, atol=1e-12)
    torch.testing.assert_close(online.mean, ref.mean, rtol=0, atol=1e-12)


def test_forgetting_matches_the_weighted_direct_solve():
    x = _signals()
    half_life = 300.0
    online = ts.OnlineSFA(3, half_life=half_life, solve_every=10**9, align="none")
    for a in range(0, x.shape[1], 50):
        online.update(x[:, a : a + 50])
    online.solve()
    mean, projection, delta = _weighted_reference(x, half_life, 3)
    torch.testing.assert_close(online.delta, delta, rtol=1e-9, atol=1e-12)
    y, y_ref = (x - online.mean) @ online.projection, (x - mean) @ projection
    assert bool((_abs_corr(y, y_ref) > 1 - 1e-10).all())


def test_chunking_does_not_change_the_statistics():
    x = _signals()
    one = ts.OnlineSFA(2, half_life=500.0, solve_every=10**9, align="none").update(x).solve()
    many = ts.OnlineSFA(2, half_life=500.0, solve_every=10**9, align="none")
    for a in range(0, x.shape[1], 7):
        many.update(x[:, a : a + 7])
    many.solve()
    torch.testing.assert_close(many.projection, one.projection, rtol=0, atol=1e-10)


def test_episode_starts_drop_differences_across_chunks():
    x = _signals(t=200)
    starts = torch.zeros(x.shape[:2], dtype=torch.bool)
    starts[:, 100] = True  # the first step of the second chunk starts new episodes
    ref = ts.SFA(2).fit(x, starts)
    online = ts.OnlineSFA(2, solve_every=10**9, align="none")
    online.update(x[:, :100], starts[:, :100]).update(x[:, 100:], starts[:, 100:]).solve()
    torch.testing.assert_close(online.projection, ref.projection, rtol=0, atol=1e-12)


def test_solves_every_solve_every_frames():
    x = _signals()  # 4 sequences: 4 frames per time step
    online = ts.OnlineSFA(2, solve_every=400)
    online.update(x[:, :99])
    assert not online.is_fitted  # 396 frames: not due yet
    online.update(x[:, 99:100])
    assert online.is_fitted and online.solves == 1


def test_alignment_keeps_feature_identity_under_small_changes():
    x = _signals(t=2000)
    fresh = _signals(t=400, seed=1)
    online = ts.OnlineSFA(4, half_life=4000.0, solve_every=10**9).fit(x[:, :1000])
    before = online(fresh)
    online.update(x[:, 1000:1100]).solve()  # a little more data of the same process
    after = online(fresh)
    # the same features, in the same order and with the same sign, changed only a little
    same = (before * after).mean((0, 1)) / (before.std((0, 1)) * after.std((0, 1)))
    assert bool((same > 0.98).all()), same


def test_sign_alignment_keeps_the_slowest_first_order():
    x = _signals(t=2000)
    online = ts.OnlineSFA(3, half_life=4000.0, solve_every=10**9, align="sign").fit(x[:, :1000])
    previous = online.projection.clone()
    online.update(x[:, 1000:]).solve()
    assert bool((online.delta[1:] >= online.delta[:-1]).all())
    _, cov = online._stats.moments.mean_cov()
    assert bool(((online.projection.T @ cov @ previous).diagonal() > 0).all())


def test_fit_keeps_statistics_counted_as_the_window():
    x = _signals(t=2000)
    online = ts.OnlineSFA(2, half_life=1000.0).fit(x)  # 8000 frames, window ~1443
    assert online._stats.moments.n == pytest.approx(online.memory)
    assert online.memory == pytest.approx(1 / (1 - 0.5 ** (1 / 1000.0)))
    batch = ts.SFA(2).fit(x)
    torch.testing.assert_close(online.projection, batch.projection)


def _blocks_of(x: torch.Tensor, steps: int) -> tuple[list[torch.Tensor], torch.Tensor]:
    """x cut into time blocks, and episode starts at every block's first step."""
    starts = torch.zeros(x.shape[:2], dtype=torch.bool)
    starts[:, ::steps] = True
    return [x[:, a : a + steps] for a in range(0, x.shape[1], steps)], starts


def test_window_is_batch_sfa_on_exactly_the_last_blocks():
    x = _signals(t=1000)  # 4 sequences; blocks of 50 steps = 200 frames
    blocks, starts = _blocks_of(x, 50)
    online = ts.OnlineSFA(3, window=600, solve_every=200, align="none")
    assert online.max_blocks == 3
    for i, b in enumerate(blocks):
        online.update(b, starts[:, 50 * i : 50 * i + 50])
    assert online.solves == len(blocks)
    ref = ts.SFA(3).fit(x[:, -150:], starts[:, -150:])
    torch.testing.assert_close(online.projection, ref.projection, rtol=0, atol=1e-10)
    torch.testing.assert_close(online.delta, ref.delta, rtol=0, atol=1e-12)


def test_window_forgets_the_past_exactly():
    old = _signals(t=400, seed=3) * 5 + 2  # another world
    x = _signals(t=600)
    a = ts.OnlineSFA(2, window=400, solve_every=200, align="none").fit(old)
    b = ts.OnlineSFA(2, window=400, solve_every=200, align="none")
    for online in (a, b):
        for t0 in range(0, 600, 50):
            online.update(x[:, t0 : t0 + 50])
    torch.testing.assert_close(a.projection, b.projection, rtol=0, atol=1e-10)


def test_window_state_dict_round_trip():
    x = _signals(t=600)
    a = ts.OnlineSFA(2, window=400, solve_every=200).fit(x[:, :200])
    a.update(x[:, 200:330])
    b = ts.OnlineSFA(2, window=400, solve_every=200)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    b.load_state_dict(torch.load(io.BytesIO(buf.getvalue()), weights_only=True))
    a.update(x[:, 330:]).solve()
    b.update(x[:, 330:]).solve()
    torch.testing.assert_close(b.projection, a.projection, rtol=0, atol=0)


def test_state_dict_resumes_online_learning_exactly():
    x = _signals(t=800)
    a = ts.OnlineSFA(2, half_life=600.0, solve_every=10**9).fit(x[:, :400])
    a.update(x[:, 400:600])
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    b = ts.OnlineSFA(2, half_life=600.0, solve_every=10**9)
    b.load_state_dict(torch.load(io.BytesIO(buf.getvalue()), weights_only=True))
    a.update(x[:, 600:]).solve()
    b.update(x[:, 600:]).solve()
    torch.testing.assert_close(b.projection, a.projection, rtol=0, atol=0)


def test_inference_mode_update_then_autograd_forward():
    x = _signals().float()
    with torch.inference_mode():
        online = ts.OnlineSFA(2, solve_every=100).update(x)
    inp = x[0].clone().requires_grad_(True)
    online(inp).sum().backward()
    assert inp.grad is not None


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"half_life": 0}, "half_life"),
        ({"half_life": float("nan")}, "half_life"),
        ({"half_life": True}, "half_life"),
        ({"solve_every": 0}, "solve_every"),
        ({"solve_every": 2.5}, "solve_every"),
        ({"align": "flip"}, "align"),
        ({"window": 0}, "window"),
        ({"window": 100, "half_life": 50.0}, "window"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, name):
    with pytest.raises(ArgumentError) as err:
        ts.OnlineSFA(2, **kwargs)
    assert err.value.name == name and err.value.owner == "OnlineSFA"


def test_update_errors():
    online = ts.OnlineSFA(2)
    with pytest.raises(ValueError, match="nothing to solve"):
        online.solve()
    online.update(_signals())
    with pytest.raises(ValueError, match="width changed"):
        online.update(_signals(d=5))
    windowed = ts.OnlineSFA(2, window=400, solve_every=200).update(_signals(t=50))
    assert windowed._stats is None  # solved: the block moved to the window
    with pytest.raises(ValueError, match="width changed"):
        windowed.update(_signals(d=5))
    with pytest.raises(ValueError, match="episode"):
        online.update(_signals(), torch.zeros(3, 3, dtype=torch.bool))


# -- the stack ---------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_online_stack_fits_like_the_thesis_stack(dtype):
    x = _signals(n=8, t=400, d=10).float()
    batch = ts.fit(ts.sfa_stack(layers=2, out_features=4, seed=0, matmul_dtype=dtype), x)
    online = ts.fit(online_sfa_stack(layers=2, out_features=4, seed=0, matmul_dtype=dtype), x)
    assert all(m.matmul_dtype == getattr(torch, dtype) for m in online_layers(online))
    torch.testing.assert_close(online(x), batch(x), rtol=0, atol=1e-5)
    assert len(online_layers(online)) == 2


def test_stack_update_at_stationarity_keeps_the_features():
    x = _stationary(n=8, t=3000, d=10).float()
    fresh = _stationary(n=8, t=300, d=10, seed=5).float()
    stack = ts.fit(
        online_sfa_stack(layers=2, out_features=4, seed=0, half_life=8000.0), x[:, :1500]
    )
    before = stack(fresh)
    for a in range(1500, 3000, 100):
        update(stack, x[:, a : a + 100])
    after = stack(fresh)
    assert all(m.solves > 1 for m in online_layers(stack))
    assert bool((_abs_corr(before, after) > 0.95).all())
    assert not stack.training


def test_stack_update_errors():
    with pytest.raises(TypeError, match="no OnlineSFA"):
        update(ts.sfa_stack(layers=1), torch.zeros(2, 5, 3))
    stack = torch.nn.Sequential(ts.SFA(2), ts.OnlineSFA(2))
    with pytest.raises(ValueError, match="SFA is not fitted"):
        update(stack, _signals())
    with pytest.raises(ArgumentError) as err:
        online_sfa_stack(half_life=-1.0)
    assert err.value.owner == "online_sfa_stack" and err.value.name == "half_life"
    assert math.isinf(online_sfa_stack()[1].half_life)


def _span_residual(y: torch.Tensor, ref: torch.Tensor) -> float:
    """How much of y lies outside the span of ref's columns (relative)."""
    y2, r2 = y.reshape(-1, y.shape[-1]).double(), ref.reshape(-1, ref.shape[-1]).double()
    r2 = torch.cat([r2, torch.ones_like(r2[:, :1])], 1)
    fit = r2 @ torch.linalg.lstsq(r2, y2).solution
    return float((y2 - fit).norm() / y2.norm())


def test_sweep_refits_one_layer_at_a_time_on_the_current_lower_layers():
    x = _stationary(n=8, t=1500, d=10).float()
    blocks = [x[:, a : a + 250] for a in range(500, 1500, 250)]  # 2000 frames each
    exact = {"noise_std": 0.0, "input_noise_std": 0.0, "matmul_dtype": "float64"}
    stack = online_sfa_stack(layers=2, out_features=4, window=2000, solve_every=2000, **exact)
    ts.fit(stack, x[:, :500])
    first, second = online_layers(stack)
    update(stack, blocks[0], schedule="sweep")  # layer 1's turn
    assert (first.solves, second.solves) == (2, 1)
    ref1 = ts.SFA(4, clip=True).fit(blocks[0])
    assert _span_residual(first(x), ref1(x)) < 1e-6
    frozen = first.projection.clone()
    update(stack, blocks[1], schedule="sweep")  # layer 2's turn: layer 1 stays
    assert (first.solves, second.solves) == (2, 2)
    assert torch.equal(first.projection, frozen)
    expanded = stack[3](first(blocks[1]))  # PolynomialExpansion of the current layer 1
    ref2 = ts.SFA(4, clip=True).fit(expanded)
    probe = stack[3](first(x))
    assert _span_residual(second(probe), ref2(probe)) < 1e-5
    update(stack, blocks[2], schedule="sweep")
    assert (first.solves, second.solves) == (3, 2)  # layer 1 again


def test_update_refuses_an_unknown_schedule():
    stack = online_sfa_stack(layers=1).eval()
    with pytest.raises(ValueError, match="schedule"):
        update(stack, _signals().float(), schedule="random")


def test_greedy_match_undoes_a_signed_permutation():
    from torch_sfa.layers.online_sfa import _greedy_match

    perm = torch.tensor([2, 0, 3, 1])
    signs = torch.tensor([1.0, -1.0, -1.0, 1.0], dtype=torch.float64)
    cross = torch.eye(4, dtype=torch.float64)[perm] * signs[:, None] * 0.9 + 0.01
    order, sign = _greedy_match(cross)
    assert torch.equal(order, torch.argsort(perm))
    assert torch.equal(sign, signs[torch.argsort(perm)])


def test_greedy_match_fills_unmatched_slots_slowest_first():
    from torch_sfa.layers.online_sfa import _greedy_match

    corr = torch.zeros(4, 4, dtype=torch.float64)
    corr[3, 1] = -0.9  # new output 3 is the previous slot 1, flipped; the rest is new
    free = torch.tensor([2, 0, 1, 3])  # previous slots by slowness: 2 was the slowest
    order, sign = _greedy_match(corr, free)
    assert order.tolist() == [1, 3, 0, 2]  # slot 2 <- new 0 (slowest), slot 0 <- new 1, ...
    assert sign.tolist() == [1, -1, 1, 1]


def test_match_keeps_pure_sfa_features_in_their_previous_slots():
    x = _stationary(n=4, t=3000, d=6)
    kwargs = {"half_life": 8000.0, "solve_every": 10**9}
    matched = ts.OnlineSFA(4, align="match", **kwargs).fit(x[:, :2000])
    plain = ts.OnlineSFA(4, align="none", **kwargs).fit(x[:, :2000])
    before = matched.projection.clone()
    for m in (matched, plain):
        m.update(x[:, 2000:]).solve()
    # the same SFA solution, only reordered and flipped ...
    _, cov, _ = matched._moments()
    gram = matched.projection.T @ cov @ plain.projection  # (K, K) output covariance
    assert bool((gram.abs().amax(1) > 1 - 1e-9).all())  # each output is one plain output
    # ... each in the slot of the previous output it resembles most
    old_std = (before.T @ cov @ before).diagonal().sqrt()
    same = (matched.projection.T @ cov @ before).diagonal() / old_std
    assert bool((same > 0.9).all()), same


def _two_layer_online(**kw):
    exact = {"noise_std": 0.0, "input_noise_std": 0.0, "matmul_dtype": "float64"}
    return online_sfa_stack(layers=2, out_features=4, window=2000, solve_every=2000, **exact, **kw)


def test_swap_serves_the_old_stack_until_the_top_solves_then_the_sweeps_result():
    x = _stationary(n=8, t=1500, d=10).float()
    blocks = [x[:, a : a + 250] for a in range(500, 1500, 250)]  # 2000 frames each
    swept = ts.fit(_two_layer_online(), x[:, :500])
    swapped = copy.deepcopy(swept)
    before = swapped(x).clone()
    for b in blocks[:2]:  # one whole sweep: layer 1's turn, then layer 2's
        update(swept, b, schedule="sweep")
        update(swapped, b, schedule="swap")
        if b is blocks[0]:  # layer 1 has a held solution; the served stack is unchanged
            first = online_layers(swapped)[0]
            assert first.has_pending and torch.equal(swapped(x), before)
            assert not torch.equal(swept(x), before)
    assert not any(m.has_pending for m in online_layers(swapped))  # served together
    torch.testing.assert_close(swapped(x), swept(x), rtol=0, atol=1e-6)


def test_swap_state_round_trip_mid_sweep_and_leaving_swap_serves_what_is_held():
    x = _stationary(n=8, t=1500, d=10).float()
    stack = ts.fit(_two_layer_online(), x[:, :500])
    update(stack, x[:, 500:750], schedule="swap")  # layer 1 now holds a solution
    buf = io.BytesIO()
    torch.save(stack.state_dict(), buf)
    state = torch.load(io.BytesIO(buf.getvalue()), weights_only=True)
    resumed = _two_layer_online()
    resumed.load_state_dict(state)
    assert online_layers(resumed)[0].has_pending
    for s in (stack, resumed):
        update(s, x[:, 750:1000], schedule="swap")
    torch.testing.assert_close(resumed(x), stack(x), rtol=0, atol=0)
    update(stack, x[:, 1000:1250], schedule="swap")  # layer 1 holds again
    held = online_layers(stack)[0]
    assert held.has_pending
    update(stack, x[:, 1250:1500], schedule="sweep")  # leaving swap serves it at once
    assert not held.has_pending
