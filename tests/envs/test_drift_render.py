"""The picture-only drift fields of PongParams: the camera moved by whole pixels, a grey court."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from torch_sfa.envs import Pong, PongParams
from torch_sfa.envs.pong import render, reset_state
from torch_sfa.errors import ArgumentError


def _frames(**fields) -> torch.Tensor:
    params = PongParams(image_size=20, **fields)
    state = reset_state(params, 3, torch.Generator().manual_seed(0), torch.device("cpu"))
    return render(state, params)


def test_camera_moves_the_picture_by_whole_pixels():
    plain = _frames()
    moved = _frames(camera_x=2, camera_y=-1)
    torch.testing.assert_close(moved[:, :-1, 2:], plain[:, 1:, :-2], rtol=0, atol=0)
    assert bool((moved[:, :, :2] == 0).all()) and bool((moved[:, -1:] == 0).all())


def test_court_brightness_is_an_affine_grey_court():
    plain = _frames()
    grey = _frames(court_brightness=0.25)
    torch.testing.assert_close(grey, 0.25 + 0.75 * plain)
    assert float(grey.min()) == pytest.approx(0.25) and float(grey.max()) <= 1.0


def test_drift_fields_leave_the_game_unchanged():
    a = Pong(4, 10, 15.0, seed=3)
    b = Pong(4, 10, 15.0, seed=3, camera_x=1, court_brightness=0.5)
    a.reset(seed=3), b.reset(seed=3)
    act = torch.linspace(-1, 1, 4)
    for _ in range(30):
        _, ra, ta, _, _ = a.step(act)
        _, rb, tb, _, _ = b.step(act)
        assert torch.equal(ra, rb) and torch.equal(ta, tb)
    assert torch.equal(a.driving_force, b.driving_force)


def test_a_drifted_env_is_the_same_env_with_replaced_params():
    env = Pong(2, 10, 15.0, seed=0)
    env.reset(seed=0)
    env.params = dataclasses.replace(env.params, camera_y=1)
    obs, *_ = env.step(torch.zeros(2))
    assert bool((obs[:, 0] == 0).all())


@pytest.mark.parametrize(
    ("field", "value"),
    [("camera_x", 10), ("camera_y", -10), ("camera_x", 1.5), ("camera_x", True),
     ("court_brightness", 1.0), ("court_brightness", -0.1), ("court_brightness", float("nan"))],
)  # fmt: skip
def test_bad_drift_fields_name_the_field(field, value):
    with pytest.raises(ArgumentError) as err:
        PongParams(image_size=10, **{field: value})
    assert err.value.name == field
