"""Pong physics: field bounds, exact reflection, the paddle rule, rewards and episode ends."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torch_sfa.envs import Pong, PongParams, PongState
from torch_sfa.envs import pong as P

PARAMS = PongParams()


def make_state(bx, by, dx, dy, py=50.0, bounces=0, steps=0, dtype=torch.float64):
    t = lambda v: torch.tensor([float(v)], dtype=dtype)  # noqa: E731
    i = lambda v: torch.tensor([int(v)])  # noqa: E731
    return PongState(t(bx), t(by), t(dx), t(dy), t(py), i(bounces), i(steps))


def follow(env: Pong) -> torch.Tensor:
    """A perfect player for Pong easy: move the paddle towards the ball's y."""
    s = env.state
    return ((s.ball_y - s.paddle_y) / env.params.paddle_speed).clamp(-1, 1)


def test_reset_matches_thesis():
    env = Pong(2000, seed=0)
    env.reset()
    s = env.state
    assert torch.all(s.ball_x == 50) and torch.all(s.ball_y == 50) and torch.all(s.paddle_y == 50)
    norm = torch.hypot(s.dir_x, s.dir_y)
    torch.testing.assert_close(norm, torch.ones_like(norm))
    assert torch.all(s.dir_x < 0)  # heads to the paddle first
    alpha = torch.rad2deg(torch.atan2(s.dir_y, -s.dir_x))
    assert alpha.min() >= -70 and alpha.max() <= 70
    assert alpha.min() < -65 and alpha.max() > 65 and abs(float(alpha.mean())) < 5
    assert env.driving_force.shape == (2000, 5)
    assert env.driving_force_names == ("ball_x", "ball_y", "dir_x", "dir_y", "paddle_y")


def test_ball_never_leaves_the_field():
    env = Pong(256, 10, paddle_speed=5.0, seed=1)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    p = env.params
    for _ in range(400):
        env.step(torch.rand(256, generator=gen) * 2 - 1)
        s = env.state
        assert torch.all((s.ball_x >= p.x_paddle) & (s.ball_x <= p.x_max))
        assert torch.all((s.ball_y >= p.y_min) & (s.ball_y <= p.y_max))
        assert torch.all((s.paddle_y >= p.paddle_min) & (s.paddle_y <= p.paddle_max))


@settings(max_examples=60, deadline=None)
@given(
    y=st.floats(PARAMS.y_min, PARAMS.y_max),
    x=st.floats(40.0, PARAMS.x_max),
    angle=st.floats(-80.0, 80.0),
    right=st.booleans(),
)
def test_reflection_is_exact(y, x, angle, right):
    """Angle in = angle out: the new position is the straight path mirrored at the walls."""
    a = math.radians(angle)
    dx = math.cos(a) if right else -math.cos(a)
    dy = math.sin(a)
    s = make_state(x, y, dx, dy)
    new, reward, term, _ = P.step_state(s, torch.zeros(1, dtype=torch.float64), PARAMS)
    # reference: unfold by hand, one reflection at most per axis
    ux, uy = x + 10 * dx, y + 10 * dy
    ex, edx = (2 * PARAMS.x_max - ux, -dx) if ux > PARAMS.x_max else (ux, dx)
    if uy > PARAMS.y_max:
        ey, edy = 2 * PARAMS.y_max - uy, -dy
    elif uy < PARAMS.y_min:
        ey, edy = 2 * PARAMS.y_min - uy, -dy
    else:
        ey, edy = uy, dy
    if ux >= PARAMS.x_paddle:  # the paddle plane is tested elsewhere
        assert abs(float(new.ball_x) - ex) < 1e-9 and abs(float(new.ball_y) - ey) < 1e-9
        assert float(new.dir_x) == edx and float(new.dir_y) == edy
        # travelled path length is the speed: |angle| is preserved
        assert abs(math.atan2(abs(float(new.dir_y)), abs(float(new.dir_x))) - abs(a)) < 1e-12


def test_reflection_on_top_wall_by_hand():
    # 45 degrees up-left from (50, 10): crosses y_min = 8 after 2 units of y, mirrored back
    d = 1 / math.sqrt(2)
    s = make_state(50.0, 10.0, -d, -d)
    new, *_ = P.step_state(s, torch.zeros(1, dtype=torch.float64), PARAMS)
    assert float(new.ball_y) == pytest.approx(8 + (10 * d - 2))
    assert float(new.ball_x) == pytest.approx(50 - 10 * d)
    assert float(new.dir_y) == pytest.approx(d) and float(new.dir_x) == pytest.approx(-d)


def test_paddle_rule_boundary():
    """Hit iff |ball_y - paddle_y| <= paddle_length / 2 + ball_radius where the ball
    reaches the paddle face; a hit mirrors the ball and pays 1."""
    reach = PARAMS.paddle_length / 2 + PARAMS.ball_radius  # 13
    x0 = PARAMS.x_paddle + 5.0  # reaches the face half-way through the step
    zero = torch.zeros(1, dtype=torch.float64)
    for offset, hit in ((reach - 1e-6, True), (reach + 1e-6, False), (0.0, True)):
        s = make_state(x0, 50.0 + offset, -1.0, 0.0, py=50.0)
        new, reward, term, trunc = P.step_state(s, zero, PARAMS)
        assert bool(reward == 1.0) is hit
        assert bool(term) is (not hit)
        if hit:
            assert float(new.ball_x) == pytest.approx(PARAMS.x_paddle + 5.0)
            assert float(new.dir_x) == 1.0 and int(new.bounces) == 1


def test_reward_counts_bounces_and_stops_at_ten():
    env = Pong(16, 10, paddle_speed=15.0, seed=3)
    env.reset()
    total = torch.zeros(16)
    ended = torch.zeros(16, dtype=torch.bool)
    flips = torch.zeros(16)
    for _ in range(1000):
        before = env.state.dir_x.clone()
        obs, r, term, trunc, info = env.step(follow(env))
        live = ~ended
        total += r * live
        hit = (before < 0) & (r > 0)
        flips += hit * live
        assert torch.all(r[r > 0] == 1.0)
        newly = (term | trunc) & live
        assert not torch.any(trunc & live)
        ended |= newly
        if ended.all():
            break
    assert ended.all()
    assert torch.all(total == 10)  # the 10th bounce is rewarded and ends the episode
    assert torch.all(flips == total)


def test_termination_on_miss_resets_in_same_step():
    env = Pong(1, 10, paddle_speed=15.0, seed=4)
    env.reset()
    # run away from the ball
    for _ in range(100):
        away = -torch.sign(env.state.ball_y - env.state.paddle_y)
        away[away == 0] = 1.0
        obs, r, term, trunc, info = env.step(away)
        if term.any():
            break
    assert bool(term) and float(r) == 0.0 and not bool(trunc)
    assert bool(info["episode_starts"])
    s = env.state
    assert float(s.ball_x) == 50 and float(s.paddle_y) == 50 and int(s.steps) == 0
    torch.testing.assert_close(obs, P.render(s, env.params))


def test_truncation_at_max_steps():
    env = Pong(32, max_steps=3, seed=5)
    env.reset()
    for _ in range(3):
        _, _, term, trunc, info = env.step(torch.zeros(32))
    assert not term.any() and trunc.all() and info["episode_starts"].all()
    assert torch.all(env.state.steps == 0)


def test_paddle_velocity_mapping():
    env = Pong(3, paddle_speed=5.0, seed=0)
    env.reset()
    env.step(torch.tensor([0.5, 3.0, -1.0]))
    torch.testing.assert_close(env.state.paddle_y, torch.tensor([52.5, 55.0, 45.0]))


def test_active_mask_freezes():
    env = Pong(8, seed=6, time_frame=True)
    obs0, _ = env.reset()
    for _ in range(3):
        obs0, *_ = env.step(torch.rand(8) * 2 - 1)
    before = env.driving_force.clone()
    active = torch.tensor([True, False] * 4)
    for _ in range(30):
        obs, r, term, trunc, info = env.step(torch.ones(8), active=active)
        assert torch.all(r[~active] == 0) and not term[~active].any()
        assert not trunc[~active].any() and not info["episode_starts"][~active].any()
    assert torch.equal(env.driving_force[~active], before[~active])
    assert torch.equal(obs[~active], obs0[~active])
    assert not torch.equal(env.driving_force[active], before[active])


def test_seeded_runs_repeat():
    def run(env, seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for t in range(60):
            a = torch.sin(torch.arange(6.0) + t)
            out.append(env.step(a)[0])
        return torch.stack(out)

    a = run(Pong(6, seed=0), 11)
    b = run(Pong(6, seed=99), 11)
    assert torch.equal(a, b)
    c = Pong(6, seed=11)
    assert torch.equal(c.reset()[0], a[0])
    assert not torch.equal(run(Pong(6), 12), a)


def test_time_frame_pairs_current_and_previous():
    env = Pong(4, 10, time_frame=True, seed=7)
    assert env.observation_shape == (2, 10, 10)
    obs, info = env.reset()
    assert obs.shape == (4, 2, 10, 10) and torch.equal(obs[:, 0], obs[:, 1])
    for _ in range(40):
        prev = obs
        obs, *_, info = env.step(torch.ones(4))
        starts = info["episode_starts"]
        assert torch.equal(obs[~starts, 1], prev[~starts, 0])
        assert torch.equal(obs[starts, 1], obs[starts, 0])


def test_hard_game_is_winnable_with_anticipation():
    """At paddle speed 5 a player that aims at the predicted crossing point wins all."""
    p = PongParams(paddle_speed=5.0)
    env = Pong(32, params=p, seed=8)
    env.reset()
    total = torch.zeros(32)
    ended = torch.zeros(32, dtype=torch.bool)
    for _ in range(700):
        s = env.state
        # where the ball will next cross the paddle face (unfolded straight line)
        right = s.dir_x > 0
        dist = torch.where(right, 2 * p.x_max - s.ball_x - p.x_paddle, s.ball_x - p.x_paddle)
        y_aim, _ = P.fold(s.ball_y + s.dir_y * dist / s.dir_x.abs(), p.y_min, p.y_max)
        _, r, term, trunc, _ = env.step(((y_aim - s.paddle_y) / p.paddle_speed).clamp(-1, 1))
        total += r * ~ended
        ended |= term | trunc
        if ended.all():
            break
    assert torch.all(total == 10)


def test_following_the_ball_loses_at_hard_speed():
    """Pong hard needs anticipation: just following the ball's y misses steep balls."""
    env = Pong(64, paddle_speed=5.0, seed=9)
    env.reset()
    missed = torch.zeros(64, dtype=torch.bool)
    for _ in range(60):
        _, r, term, _, _ = env.step(follow(env))
        missed |= term & (r == 0)
    assert missed.float().mean() > 0.2


def test_reuse_buffers_gives_the_same_frames():
    a, b = Pong(8, 10, seed=1), Pong(8, 10, seed=1, reuse_buffers=True, time_frame=True)
    prev = b.reset()[0][:, 0].clone()
    a.reset()
    for t in range(30):
        act = torch.cos(torch.arange(8.0) * t)
        oa = a.step(act)[0]
        ob, *_, info = b.step(act)
        assert torch.equal(oa, ob[:, 0])
        cont = ~info["episode_starts"]
        assert torch.equal(ob[cont, 1], prev[cont])
        prev = ob[:, 0].clone()
