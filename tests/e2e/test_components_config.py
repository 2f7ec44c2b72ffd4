"""``features.components``: the policy reads some driving-force components by name (the
information-matched baselines of issue 15: the state without the ball's direction)."""

from __future__ import annotations

import pytest
from omegaconf import open_dict

from torch_sfa.errors import ConfigError
from torch_sfa.experiment import build, run
from torch_sfa.layers import SFA, Columns, Difference

from .conftest import compose_cfg

POSITIONS = "features.components=[ball_x,ball_y,paddle_y]"


def validate(*overrides: str):
    cfg = compose_cfg(["experiment=smoke", *overrides])
    with open_dict(cfg):
        cfg.paths.output_dir = "unused"
    return build(cfg)


def test_components_put_their_columns_before_the_stack():
    (cols,) = validate("features=driving_force", POSITIONS).features.stack(0)
    assert isinstance(cols, Columns) and cols.indices.tolist() == [0, 1, 4]
    s = validate("features=sfa_driving_force", POSITIONS).features.stack(0)
    assert isinstance(s[0], Columns) and any(isinstance(m, SFA) for m in s[1].modules())
    d = validate("features=driving_force", POSITIONS, "features.deltas=true").features.stack(0)
    assert isinstance(d[0][0], Columns) and isinstance(d[-1], Difference)
    cart = validate("task=cartpole", "features=driving_force", "features.components=[omega]")
    assert cart.features.stack(0)[0].indices.tolist() == [1]


@pytest.mark.parametrize(
    "overrides,why",
    [
        (["features=sfa", POSITIONS], "needs features.source=driving_force"),
        (["features=driving_force", "features.components=[ball_x,ball_z]"], "['ball_z']"),
        (["features=driving_force", "features.components=[ball_x,ball_x]"], "distinct"),
        (["features=driving_force", "features.components=[]"], "at least one"),
        (["task=cartpole", "features=driving_force", POSITIONS], "['ball_x', 'ball_y'"),
    ],
)
def test_bad_components_name_the_key(overrides, why):
    with pytest.raises(ConfigError) as err:
        validate(*overrides)
    assert err.value.key == "features.components" and why in str(err.value), str(err.value)


def test_k_is_checked_against_the_components():
    with pytest.raises(ConfigError) as err:
        validate("features=driving_force", POSITIONS, "features.k=4")
    assert err.value.key == "features.k" and "3 inputs" in str(err.value)


def test_a_run_on_the_positions_sees_three_inputs_that_are_the_positions(tiny):
    metrics = run(tiny("features=driving_force", POSITIONS))
    assert metrics["num_features"] == 3 and metrics["k"] == 3
    corr = metrics["correlation"]
    for name in ("ball_x", "ball_y", "paddle_y"):
        assert abs(corr[name]["corr"]) > 0.999, (name, corr[name])
    # the directions are not among the inputs: only what the positions say of them
    assert abs(corr["dir_x"]["corr"]) < 0.9 and abs(corr["dir_y"]["corr"]) < 0.9
