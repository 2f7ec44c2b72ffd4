"""Small versions of the thesis experiments (docs/results.md): each checks the direction of a
published result on a short run, so a change that breaks a result fails the suite."""

import pytest
import torch

import torch_sfa
from torch_sfa.envs import CartPole, Pong, RandomWalk, collect
from torch_sfa.optim import FEM
from torch_sfa.rl import rollout

from .walks import pong_walk


def _pong_data(size: int, envs: int, steps: int, seed: int, walk=None):
    walk = pong_walk(seed) if walk is None else walk
    return collect(Pong(envs, image_size=size, seed=seed), steps, walk)


@pytest.fixture(scope="module")
def pong10():
    """The thesis stack fitted on a short 10x10 random walk, and held-out data."""
    train = _pong_data(10, 16, 600, seed=0)
    stack = torch_sfa.fit(
        torch_sfa.stacks.sfa_stack(seed=0), train.frames, episode_starts=train.episode_starts
    )
    test = _pong_data(10, 16, 500, seed=1000)
    return stack, train, test


def test_table_4_1_sfa_finds_ball_y_and_paddle_at_10x10(pong10):
    stack, _, test = pong10
    _, corr = torch_sfa.best_correlations(stack(test.frames), test.driving_force)
    ball_x, ball_y, dir_x, dir_y, paddle = corr.abs().tolist()
    assert ball_y > 0.8 and paddle > 0.8 and ball_x > 0.7
    # the direction is not in a single frame (the thesis: "do not make sense")
    assert dir_y < 0.5


def test_table_4_1_returning_balls_lifts_ball_x(pong10):
    """The aimed walk (rallies in the data) gives a more linear slowest ball-x feature than
    the plain walk, which misses most balls (docs/results.md, section 1)."""
    stack, _, test = pong10
    plain_walk = {"rate": 1.0, "noise": 0.0, "retarget_prob": 0.2}
    plain = _pong_data(10, 16, 600, seed=0, walk=RandomWalk(**plain_walk, seed=1))
    plain_test = _pong_data(10, 16, 500, seed=1000, walk=RandomWalk(**plain_walk, seed=1001))
    plain_stack = torch_sfa.fit(
        torch_sfa.stacks.sfa_stack(seed=0), plain.frames, episode_starts=plain.episode_starts
    )
    _, c_aimed = torch_sfa.best_correlations(stack(test.frames), test.driving_force)
    y_plain = plain_stack(plain_test.frames)
    _, c_plain = torch_sfa.best_correlations(y_plain, plain_test.driving_force)
    assert float(c_aimed.abs()[0]) > float(c_plain.abs()[0]) + 0.02, (c_aimed, c_plain)


def test_sfa_beats_pca_on_the_ball(pong10):
    stack, train, test = pong10
    pca = torch_sfa.fit(torch_sfa.stacks.pca_stack(8), train.frames)
    _, c_sfa = torch_sfa.best_correlations(stack(test.frames)[..., :8], test.driving_force)
    _, c_pca = torch_sfa.best_correlations(pca(test.frames), test.driving_force)
    assert float(c_sfa.abs()[1]) > float(c_pca.abs()[1]) + 0.05  # ball_y


def test_figure_4_1_a_few_features_are_slower_than_every_pixel(pong10):
    stack, train, _ = pong10
    _, eta_px = torch_sfa.slowness(train.frames, train.episode_starts)
    _, eta_y = torch_sfa.slowness(stack(train.frames), train.episode_starts)
    slower = int((eta_y < eta_px.min()).sum())
    assert 1 <= slower <= 16  # thesis: 8-9 at 10x10


def test_figure_4_8_walls_are_constant_only_in_large_images():
    for size, constant in ((5, False), (20, True)):
        data = _pong_data(size, 4, 200, seed=0)
        var = data.frames.reshape(-1, size * size).var(0)
        assert bool((var == 0).any()) is constant


def test_section_4_2_cartpole_driving_force_is_faster_than_the_slowest_features():
    env = CartPole(16, width=30, height=6, seed=0)
    data = collect(env, 600, seed=0)
    stack = torch_sfa.fit(
        torch_sfa.stacks.sfa_stack(layers=2, seed=0),
        data.frames,
        episode_starts=data.episode_starts,
    )
    _, eta_y = torch_sfa.slowness(stack(data.frames), data.episode_starts)
    _, eta_df = torch_sfa.slowness(data.driving_force, data.episode_starts)
    assert float(eta_y[0]) < float(eta_df.min())


def _fem_on_driving_force(data, make_env, generations: int, max_steps: int) -> list[float]:
    """FEM (std 0.5, inflation 1.2; 8 runs x popsize 10) on the driving force standardized
    on ``data``; ``make_env(num_envs, seed)`` builds each generation's environments.
    Returns the mean return per generation."""
    width = data.driving_force.shape[-1]
    df = data.driving_force.reshape(-1, width)
    mean, std = df.mean(0), df.std(0).clamp_min(1e-6)

    def features(x):
        return (x - mean) / std

    runs, popsize = 8, 10
    fem = FEM(torch.zeros(runs, width + 1), std=0.5, seed=0, inflation=1.2)
    curve = []
    for g in range(generations):
        params = fem.ask(popsize)
        env = make_env(runs * popsize, g)
        result = rollout(env, features, params, max_steps, source="driving_force", seed=g)
        fem.tell(params, result.returns.float())
        curve.append(float(result.returns.mean()))
    return curve


def test_figure_4_9_fem_learns_pong_on_the_driving_force():
    """RL on the (standardized) driving force: the mean reward rises within 300 episodes."""
    curve = _fem_on_driving_force(
        _pong_data(10, 8, 300, seed=0),
        lambda n, seed: Pong(n, image_size=5, seed=seed),
        generations=30,
        max_steps=1000,
    )
    first, last = sum(curve[:5]) / 5, sum(curve[-5:]) / 5
    assert last > first + 1.0, curve


def test_figure_4_15_fem_learns_cartpole_on_the_driving_force():
    """Cart-pole RL on the standardized driving force: the return rises within 200 episodes
    (docs/results.md, section 5; episodes capped at 200 steps to keep the test short)."""
    curve = _fem_on_driving_force(
        collect(CartPole(8, width=30, height=6, seed=0), 300, seed=0),
        lambda n, seed: CartPole(n, width=30, height=6, max_steps=200, seed=seed),
        generations=20,
        max_steps=200,
    )
    first, last = sum(curve[:3]) / 3, sum(curve[-3:]) / 3
    assert last > first + 50.0, curve
