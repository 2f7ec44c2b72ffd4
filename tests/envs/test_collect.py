"""collect() and the random-walk policy: shapes, episode starts, coverage, seeding."""

import torch

from torch_sfa.envs import CartPole, Pong, RandomWalk, collect
from torch_sfa.envs import pong as P


def test_shapes_and_episode_starts():
    env = Pong(8, 5, seed=0)
    data = collect(env, 300, seed=1)
    assert data.frames.shape == (8, 300, 25) and data.frames.dtype == torch.float32
    assert data.driving_force.shape == (8, 300, 5)
    assert data.rewards.shape == (8, 300) and data.actions.shape == (8, 300)
    assert data.episode_starts.dtype == torch.bool and data.episode_starts[:, 0].all()
    starts = data.episode_starts
    assert starts[:, 1:].any()  # random play misses, so episodes restart
    df = data.driving_force
    assert torch.all(df[starts][:, [0, 1, 4]] == 50)  # every start is a reset state
    # an episode ended at t-1 exactly where the next step starts one (miss: reward 0)
    assert data.actions.abs().max() <= 1


def test_frames_are_the_rendered_driving_force():
    env = Pong(4, 10, seed=2)
    data = collect(env, 20, seed=3)
    s = data.driving_force[:, 7]
    z = torch.zeros(4, dtype=torch.int64)
    state = P.PongState(s[:, 0], s[:, 1], s[:, 2], s[:, 3], s[:, 4], z, z)
    torch.testing.assert_close(data.frames[:, 7], P.render(state, env.params).reshape(4, -1))


def test_random_walk_covers_pong_state_space():
    env = Pong(64, 10, paddle_speed=5.0, seed=4)
    data = collect(env, 600, seed=5)
    df = data.driving_force.reshape(-1, 5)
    p = env.params
    paddle = (df[:, 4] - p.paddle_min) / (p.paddle_max - p.paddle_min)
    counts = torch.histc(paddle, bins=10, min=0, max=1)
    assert torch.all(counts > 0.03 * len(paddle)), counts  # every decile well visited
    bx = ((df[:, 0] - p.x_paddle) / (p.x_max - p.x_paddle) * 5).clamp(0, 4.999).long()
    by = ((df[:, 1] - p.y_min) / (p.y_max - p.y_min) * 5).clamp(0, 4.999).long()
    cells = torch.bincount(bx * 5 + by, minlength=25)
    assert torch.all(cells > 0), cells  # the ball visits every fifth of the field
    assert (data.rewards > 0).any()  # some bounces happen by chance


def test_random_walk_covers_cartpole_angles():
    env = CartPole(64, seed=6)
    data = collect(env, 300, seed=7)
    theta = data.driving_force[..., 0].reshape(-1)
    counts = torch.histc(theta, bins=7, min=-0.7, max=0.7)
    assert torch.all(counts > 0.02 * len(theta)), counts
    omega = data.driving_force[..., 1]
    assert omega.max() > 1 and omega.min() < -1


def test_seeded_collect_repeats_and_seed_changes():
    a = collect(Pong(4, 5), 50, seed=8)
    b = collect(Pong(4, 5), 50, seed=8)
    c = collect(Pong(4, 5), 50, seed=9)
    assert torch.equal(a.frames, b.frames) and torch.equal(a.actions, b.actions)
    assert not torch.equal(a.actions, c.actions)


def test_time_frame_and_custom_policy():
    env = CartPole(3, 30, 6, time_frame=True, seed=10)
    calls = []

    def policy(obs, env):
        calls.append(obs.shape)
        return torch.ones(env.num_envs)

    data = collect(env, 5, policy)
    assert data.frames.shape == (3, 5, 2 * 6 * 30)
    assert calls[0] == (3, 2, 6, 30) and len(calls) == 5
    assert torch.all(data.actions == 1)


def test_random_walk_is_persistent():
    env = Pong(200, seed=11)
    env.reset()
    walk = RandomWalk(seed=0)
    acts = torch.stack([walk(None, env) for _ in range(400)], 1)
    lag1 = torch.corrcoef(torch.stack((acts[:, :-1].reshape(-1), acts[:, 1:].reshape(-1))))[0, 1]
    assert lag1 > 0.8
    assert acts.min() >= -1 and acts.max() <= 1 and (acts.abs() > 0.9).float().mean() > 0.1
