"""The task registry: lookup, unknown names, and envs equal to the direct constructors."""

import dataclasses

import pytest
import torch

from torch_sfa.envs import (
    CARTPOLE,
    PONG,
    TASKS,
    CartPole,
    CartPoleParams,
    Pong,
    PongParams,
    collect,
    get_dynamics,
    make_env,
    task_names,
)
from torch_sfa.errors import ArgumentError


def test_tasks_and_lookup():
    assert task_names() == ("ale_pong", "cartpole", "pong")
    assert TASKS["pong"] is PONG and TASKS["cartpole"] is CARTPOLE
    assert PONG.params_type is PongParams and CARTPOLE.params_type is CartPoleParams
    assert get_dynamics("pong") is PONG and get_dynamics(CARTPOLE) is CARTPOLE
    with pytest.raises(TypeError):
        TASKS["mine"] = PONG  # read-only: the registry module is the one list


@pytest.mark.parametrize("name", ["pongg", "Pong", "", 3])
def test_unknown_task(name):
    with pytest.raises(ArgumentError, match=r"make_env: task is not a known task") as err:
        make_env(name, 2)
    assert err.value.name == "task" and err.value.value == name
    assert "ale_pong, cartpole, pong" in str(err.value)


def _same(a, b):
    return all(torch.equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


@pytest.mark.parametrize(
    "name, direct, kwargs",
    [
        ("pong", lambda: Pong(6, 10, seed=3), {"image_size": 10, "seed": 3}),
        (
            "pong",
            lambda: Pong(6, 20, 5.0, time_frame=True, seed=3),
            {"params": PongParams(image_size=20, paddle_speed=5.0), "time_frame": True, "seed": 3},
        ),
        ("cartpole", lambda: CartPole(6, 30, 6, seed=3), {"width": 30, "height": 6, "seed": 3}),
        (
            "cartpole",
            lambda: CartPole(6, time_frame=True, reuse_buffers=True, seed=3),
            {"time_frame": True, "reuse_buffers": True, "seed": 3},
        ),
    ],
)
def test_registry_env_equals_the_constructor(name, direct, kwargs):
    a, b = direct(), make_env(name, 6, **kwargs)
    assert a.params == b.params and a.observation_shape == b.observation_shape
    assert a.time_frame == b.time_frame and a.reuse_buffers == b.reuse_buffers
    assert _same(collect(a, 120, seed=5), collect(b, 120, seed=5))


def test_make_env_keywords_are_checked():
    with pytest.raises(ArgumentError, match="Pong: image_size conflicts with params=") as err:
        make_env("pong", 2, PongParams(), image_size=20)
    assert (err.value.name, err.value.value) == ("image_size", 20)
    with pytest.raises(ArgumentError, match="Pong: colour is not a PongParams field") as err:
        make_env("pong", 2, colour=1)
    assert err.value.name == "colour"
    with pytest.raises(ArgumentError) as err:
        make_env("cartpole", 0)
    assert (err.value.owner, err.value.name) == ("CartPole", "num_envs")
