"""Bad input gives clear errors."""

import math

import pytest
import torch

from torch_sfa.envs import (
    AimedWalk,
    CartPole,
    CartPoleParams,
    Pong,
    PongParams,
    RandomWalk,
    collect,
)
from torch_sfa.errors import ArgumentError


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


def test_params_next_to_fields_is_an_error():
    with pytest.raises(ArgumentError, match="Pong: image_size conflicts with params=") as err:
        Pong(4, params=PongParams(), image_size=20)
    assert (err.value.name, err.value.value) == ("image_size", 20)
    with pytest.raises(ArgumentError, match="CartPole: max_steps conflicts with params="):
        CartPole(4, params=CartPoleParams(), max_steps=10)
    with pytest.raises(ArgumentError, match="Pong: paddle_speed conflicts"):
        Pong(4, None, 5.0, params=PongParams())
    with pytest.raises(ArgumentError, match="Pong: colour is not a PongParams field") as err:
        Pong(4, colour=1)
    assert err.value.name == "colour"


def test_constructor_fields_default_to_the_params_dataclass():
    assert Pong(2).params == PongParams()
    assert Pong(2, 20).params == PongParams(image_size=20)
    assert CartPole(2, None, 7, sub_rows=None).params == CartPoleParams(height=7)


INF, NAN = math.inf, math.nan


@pytest.mark.parametrize(
    "make, owner, name, value",
    [
        (lambda: PongParams(image_size=2), "PongParams", "image_size", 2),
        (lambda: PongParams(paddle_speed=INF), "PongParams", "paddle_speed", INF),
        (lambda: PongParams(ball_radius=-INF), "PongParams", "ball_radius", -INF),
        (lambda: PongParams(wall_width=INF), "PongParams", "wall_width", INF),
        (lambda: PongParams(max_angle_deg=90.0), "PongParams", "max_angle_deg", 90.0),
        (lambda: PongParams(paddle_length=95.0), "PongParams", "paddle_length", 95.0),
        (lambda: PongParams(ball_radius=45.0), "PongParams", "ball_radius", 45.0),
        (lambda: PongParams(ball_speed=200.0), "PongParams", "ball_speed", 200.0),
        (lambda: PongParams(ball_strips=True), "PongParams", "ball_strips", True),
        (lambda: CartPoleParams(gravity=INF), "CartPoleParams", "gravity", INF),
        (lambda: CartPoleParams(dt="0.1"), "CartPoleParams", "dt", "0.1"),
        (lambda: CartPoleParams(sub_rows=0), "CartPoleParams", "sub_rows", 0),
        (lambda: RandomWalk(rate=0.0), "RandomWalk", "rate", 0.0),
        (lambda: RandomWalk(rate=INF), "RandomWalk", "rate", INF),
        (lambda: RandomWalk(noise=INF), "RandomWalk", "noise", INF),
        (lambda: RandomWalk(retarget_prob=1.5), "RandomWalk", "retarget_prob", 1.5),
        (lambda: AimedWalk(RandomWalk(), aim_spread=INF), "AimedWalk", "aim_spread", INF),
        (lambda: AimedWalk(RandomWalk(), aim_prob=-0.1), "AimedWalk", "aim_prob", -0.1),
        (lambda: Pong(0), "Pong", "num_envs", 0),
        (lambda: CartPole(2.0), "CartPole", "num_envs", 2.0),
        (lambda: Pong(2, dtype=torch.int64), "Pong", "dtype", torch.int64),
        (lambda: collect(Pong(2), 0), "collect", "steps", 0),
    ],
)
def test_argument_errors_name_the_field(make, owner, name, value):
    with pytest.raises(ArgumentError) as err:
        make()
    e = err.value
    assert (e.owner, e.name) == (owner, name) and isinstance(e, ValueError)
    assert e.value is value or e.value == value
    assert str(e).startswith(f"{owner}: {name} ")


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: RandomWalk(noise=NAN), "noise"),
        (lambda: RandomWalk(retarget_prob=NAN), "retarget_prob"),
        (lambda: AimedWalk(RandomWalk(), aim_prob=NAN), "aim_prob"),
        (lambda: PongParams(ball_speed=NAN), "ball_speed"),
    ],
)
def test_nan_is_rejected(make, name):
    with pytest.raises(ArgumentError, match="must be a finite number") as err:
        make()
    assert err.value.name == name and math.isnan(err.value.value)


def test_step_errors_name_the_argument():
    env = Pong(3, seed=0)
    env.reset()
    with pytest.raises(ArgumentError) as err:
        env.step(torch.tensor([0.0, math.inf, 0.0]))
    assert (err.value.owner, err.value.name, err.value.value) == ("Pong.step", "action", math.inf)
    with pytest.raises(ArgumentError) as err:
        env.step(torch.zeros(3), active=torch.ones(3, dtype=torch.int64))
    assert err.value.name == "active"
