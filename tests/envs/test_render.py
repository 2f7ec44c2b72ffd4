"""Rendering: exact areas, smooth sub-pixel motion, batch invariance, devices."""

import math

import pytest
import torch

from torch_sfa.envs import (
    CartPole,
    CartPoleParams,
    CartPoleState,
    Pong,
    PongParams,
    PongState,
    raster,
)
from torch_sfa.envs import cartpole as C
from torch_sfa.envs import pong as P


def pong_states(n, params, seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    u = torch.rand(4, n, generator=g, dtype=torch.float64)
    bx = params.x_paddle + u[0] * (params.x_max - params.x_paddle)
    by = params.y_min + u[1] * (params.y_max - params.y_min)
    py = params.paddle_min + u[2] * (params.paddle_max - params.paddle_min)
    a = (u[3] * 2 - 1) * 1.2
    z = torch.zeros(n, dtype=torch.int64)
    f = lambda t: t.to(dtype)  # noqa: E731
    return PongState(f(bx), f(by), f(-torch.cos(a)), f(torch.sin(a)), f(py), z, z)


def pong_area(p: PongParams) -> float:
    s = p.image_size / 100
    n = p.image_size
    wall = n * n - (n - 2 * p.wall_width * s) * (n - p.wall_width * s)
    return wall + p.paddle_length * p.paddle_width * s * s + math.pi * (p.ball_radius * s) ** 2


@pytest.mark.parametrize("size", [3, 5, 10, 20, 50, 100, 200])
def test_pong_total_intensity_is_the_drawn_area(size):
    p = PongParams(image_size=size)
    frames = P.render(pong_states(500, p, dtype=torch.float64), p)
    assert frames.shape == (500, size, size) and frames.dtype == torch.float64
    assert frames.min() >= 0 and frames.max() <= 1
    torch.testing.assert_close(
        frames.sum((1, 2)), torch.full((500,), pong_area(p), dtype=torch.float64)
    )


def test_pong_float32_default_and_range():
    env = Pong(64, 5, seed=0)
    obs, _ = env.reset()
    assert obs.dtype == torch.float32 and obs.shape == (64, 5, 5)
    for _ in range(20):
        obs, *_ = env.step(torch.rand(64) * 2 - 1)
        assert obs.min() >= 0 and obs.max() <= 1


@pytest.mark.parametrize("size", [5, 10, 50, 100, 200])
def test_disc_shape_matches_fine_supersampling(size):
    """The strip disc is within a few percent of a pixel of a 64 x 64 supersampled disc."""
    g = torch.Generator().manual_seed(1)
    cx = 1.5 + torch.rand(50, generator=g, dtype=torch.float64) * 2
    cy = 1.5 + torch.rand(50, generator=g, dtype=torch.float64) * 2
    r = 3.0 * size / 100
    vals, idx = raster.disc_patch(cx, cy, r, 8, 8, 4)
    got = torch.zeros(50, 64, dtype=torch.float64).scatter_add_(1, idx, vals).view(50, 8, 8)
    k = 64
    sub = (torch.arange(8 * k, dtype=torch.float64) + 0.5) / k
    inside = (sub[None, :, None] - cy[:, None, None]) ** 2 + (
        sub[None, None, :] - cx[:, None, None]
    ) ** 2 <= r * r
    ref = inside.double().view(50, 8, k, 8, k).mean((2, 4))
    err = (got - ref).abs().max()
    assert err < max(0.02, 0.15 * r * r), float(err)


@pytest.mark.parametrize("size", [5, 10, 50, 100, 200])
def test_tenth_pixel_move_changes_frame_a_little(size):
    """Area coverage: a move changes the frame wherever the ball overlaps a pixel edge
    across the move (a disc strictly inside one pixel keeps that pixel's value)."""
    p = PongParams(image_size=size)
    s = pong_states(40, p, seed=2, dtype=torch.float64)
    px = 100 / size
    r = p.ball_radius / px
    g = torch.Generator().manual_seed(3)
    for field in ("ball_x", "ball_y"):
        # put the centre within r / 2 of a pixel edge, so the ball straddles it
        pos = getattr(s, field) / px
        off = (torch.rand(40, generator=g, dtype=torch.float64) - 0.5) * r
        at_edge = PongState(**{**s.__dict__, field: (torch.round(pos) + off) * px})
        base = P.render(at_edge, p)
        moved = PongState(**{**at_edge.__dict__, field: getattr(at_edge, field) + 0.1 * px})
        diff = (P.render(moved, p) - base).abs().sum((1, 2))
        assert torch.all(diff > 1e-4)
        # moving by 0.1 px sweeps at most 0.1 * diameter of area in and the same out
        assert torch.all(diff <= 2 * 0.1 * (2 * r) + 1e-6)
    base = P.render(s, p)
    moved = PongState(**{**s.__dict__, "paddle_y": s.paddle_y + 0.1 * px})
    diff = (P.render(moved, p) - base).abs().sum((1, 2))
    assert torch.all(diff > 0) and torch.all(diff <= 2 * 0.1 * p.paddle_width / px + 1e-6)


def test_cartpole_tenth_pixel_move_changes_frame_a_little():
    p = CartPoleParams(width=30, height=6)
    env = CartPole(32, params=p, dtype=torch.float64, seed=3)
    env.reset()
    s = env.state
    base = C.render(s, p)
    px = 2 * p.view_half_width / p.width
    moved = CartPoleState(s.theta, s.omega, s.x + 0.1 * px, s.v, s.steps)
    diff = (C.render(moved, p) - base).abs().sum((1, 2))
    assert torch.all(diff > 0) and torch.all(diff < 2.0)


def test_batch_renders_exactly_as_members_alone():
    p = PongParams(image_size=10)
    s = pong_states(37, p, seed=4)
    frames = P.render(s, p)
    for i in (0, 5, 36):
        one = PongState(**{k: v[i : i + 1] for k, v in s.__dict__.items()})
        assert torch.equal(P.render(one, p)[0], frames[i])
    env = CartPole(37, seed=5)
    env.reset()
    for _ in range(5):
        env.step(torch.rand(37) * 2 - 1)
    s = env.state
    frames = C.render(s, env.params)
    for i in (0, 5, 36):
        one = CartPoleState(**{k: v[i : i + 1] for k, v in s.__dict__.items()})
        assert torch.equal(C.render(one, env.params)[0], frames[i])


@pytest.mark.parametrize("wh", [(30, 6), (40, 8), (50, 10), (100, 20), (17, 9)])
def test_cartpole_total_intensity(wh):
    w, h = wh
    p = CartPoleParams(width=w, height=h)
    g = torch.Generator().manual_seed(6)
    n = 200
    theta = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * 0.7
    theta = torch.where(theta.abs() < 0.05, torch.full_like(theta, 0.3), theta)
    x = (torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * 2.0
    z = torch.zeros(n, dtype=torch.float64)
    s = CartPoleState(theta, z, x, z, torch.zeros(n, dtype=torch.int64))
    frames = C.render(s, p)
    assert frames.shape == (n, h, w) and frames.min() >= 0 and frames.max() <= 1
    scale = (w / (2 * p.view_half_width)) ** 2
    # cart + pole (the pole's tiny corner triangle inside the cart counts twice)
    area = p.cart_width * p.cart_height + 2 * p.pole_half_length * p.pole_width
    area = area * scale
    rel = (frames.sum((1, 2)) - area).abs() / area
    assert rel.max() < 0.01, float(rel.max())


def test_walls_are_constant_border_pixels():
    env = Pong(64, 20, seed=7)
    obs, _ = env.reset()
    seen = [obs]
    for _ in range(100):
        seen.append(env.step(torch.rand(64) * 2 - 1)[0])
    frames = torch.stack(seen)
    assert torch.all(frames[..., 0, :] == 1) and torch.all(frames[..., -1, :] == 1)
    assert torch.all(frames[..., :, -1] == 1)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cpu_and_cuda_agree():
    for env_cls, kw in ((Pong, {"image_size": 10}), (CartPole, {"width": 50, "height": 10})):
        cpu = env_cls(64, seed=0, **kw)
        cpu.reset()
        for _ in range(5):
            cpu.step(torch.rand(64) * 2 - 1)
        s = cpu.state
        moved = type(s)(**{k: v.cuda() for k, v in s.__dict__.items()})
        a = cpu.dynamics.render(s, cpu.params)
        b = cpu.dynamics.render(moved, cpu.params).cpu()
        torch.testing.assert_close(a, b, atol=1e-5, rtol=0)
