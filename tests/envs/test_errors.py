"""Bad input gives clear errors."""

import math

import pytest
import torch

from torch_sfa.envs import CartPole, CartPoleParams, Pong, PongParams, RandomWalk, collect


def test_wrong_action_shape():
    env = Pong(4, seed=0)
    env.reset()
    with pytest.raises(ValueError, match=r"Pong.step: action must have shape \(4,\).*\(3,\)"):
        env.step(torch.zeros(3))
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(torch.zeros(4, 2))
    env.step(torch.zeros(4, 1))  # a (B, 1) column is accepted


def test_nan_action_names_the_env():
    env = CartPole(4, seed=0)
    env.reset()
    a = torch.zeros(4)
    a[2] = math.nan
    with pytest.raises(ValueError, match="not finite.*env 2"):
        env.step(a)


def test_bad_active_mask():
    env = Pong(4, seed=0)
    env.reset()
    with pytest.raises(ValueError, match="active must be a bool tensor"):
        env.step(torch.zeros(4), active=torch.ones(4))


def test_step_before_reset():
    with pytest.raises(RuntimeError, match="call reset"):
        Pong(2).step(torch.zeros(2))


@pytest.mark.parametrize("size", [2, 0, -5, 3.5])
def test_bad_image_size(size):
    with pytest.raises(ValueError, match="image_size"):
        Pong(2, size)


@pytest.mark.parametrize(
    "kw",
    [
        {"paddle_speed": -1.0},
        {"ball_speed": -1.0},
        {"ball_speed": 0.0},
        {"ball_speed": 200.0},
        {"paddle_length": -3.0},
        {"ball_radius": float("nan")},
        {"max_steps": 0},
    ],
)
def test_bad_pong_params(kw):
    with pytest.raises(ValueError, match="PongParams"):
        Pong(2, **kw)


@pytest.mark.parametrize("kw", [{"width": 2}, {"height": 1}, {"max_steps": 0}, {"dt": -0.1}])
def test_bad_cartpole_params(kw):
    with pytest.raises(ValueError, match="CartPoleParams"):
        CartPole(2, **kw)


def test_bad_num_envs_and_collect_steps():
    with pytest.raises(ValueError, match="num_envs"):
        Pong(0)
    with pytest.raises(ValueError, match="steps"):
        collect(Pong(2), 0)
    with pytest.raises(ValueError, match="RandomWalk"):
        RandomWalk(rate=0.0)


def test_params_are_plain_dataclasses():
    p = PongParams(image_size=20, paddle_speed=5.0)
    assert Pong(2, params=p).params is p
    assert CartPole(2, params=CartPoleParams(width=40, height=8)).observation_shape == (8, 40)
