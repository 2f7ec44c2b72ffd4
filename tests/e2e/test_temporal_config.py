"""Temporal features through the config (issue 15): features=temporal_sfa, features.deltas,
features.velocities, the beyond_* presets and their driving-force baselines; bad values
name their key."""

from __future__ import annotations

import pytest
from omegaconf import open_dict
from torch import nn

from torch_sfa.errors import ConfigError
from torch_sfa.experiment import build
from torch_sfa.layers import Difference, DifferenceSFA, EchoState, TimeDelay
from torch_sfa.layers.temporal import FirstFeatures

from .conftest import compose_cfg

PRESETS = ("beyond_cartpole", "beyond_pong_hard", "beyond_pong_easy")
#: the temporal policy input each preset appends (features.deltas or features.velocities);
#: None: the plain stack (beyond_pong_easy: its 6 slowest features, features=sfa_k6)
PRESET_INPUT = {
    "beyond_cartpole": Difference,
    "beyond_pong_hard": DifferenceSFA,
    "beyond_pong_easy": None,
}


def validate(*overrides: str):
    cfg = compose_cfg(list(overrides))
    with open_dict(cfg):
        cfg.paths.output_dir = "unused"
    return build(cfg)


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("baseline", [False, True])
def test_beyond_presets_compose_and_build_with_their_baseline(preset, baseline):
    extra = ["features=driving_force"] if baseline else []
    exp = validate(f"experiment={preset}", *extra)
    assert (exp.rl.runs, exp.rl.episodes) == (100, 5000)  # the thesis budget
    assert exp.task.name == {"beyond_cartpole": "cartpole"}.get(preset, "pong")
    if baseline:
        assert exp.features.name == "driving_force" and exp.features.source == "driving_force"
    else:
        assert exp.features.source == "frames" and exp.features.name.startswith("sfa")
    temporal = PRESET_INPUT[preset]
    if temporal is None:  # the whole state against the 6 slowest features
        assert exp.features.k == ("all" if baseline else 6)
        assert exp.features.stack is None if baseline else exp.features.stack(0) is not None
        return
    # the baseline sees the state's differences, or their slow features, too
    last = exp.features.stack(0)[-1]
    assert isinstance(last, temporal)
    assert exp.features.deltas == isinstance(last, Difference)
    if preset == "beyond_cartpole":  # both on the walk that holds the pole
        assert dict(exp.task.walk.aimed) == {"aim_prob": 1.0}
        assert exp.rl.episodes_per_sample == 2 and exp.rl.common_starts  # both: one search
        if not baseline:
            first = exp.features.stack(0)[-2]
            assert isinstance(first, FirstFeatures) and first.k == 16
            sfas = [m for m in exp.features.stack(0).modules() if type(m).__name__ == "SFA"]
            assert [m.lags for m in sfas] == [()] * 4 + [(10, 20, 40)]  # features=sfa_k16_lags
    if preset == "beyond_pong_hard":  # both on the aimed walk, 20x20, one search setting
        assert exp.task.params.image_size == 20 and exp.task.params.paddle_speed == 5.0
        assert exp.task.walk.aimed["aim_prob"] == 0.5
        assert exp.rl.episodes_per_sample == 2 and exp.rl.common_starts
        keep = None if baseline else 8  # the whole state, or the 8 slowest features
        assert (last.out_features, last.keep, last.lags) == (4, keep, (5, 10, 20))


def test_temporal_sfa_places_the_layer():
    def stack(*overrides: str) -> nn.Sequential:
        exp = validate("features=temporal_sfa", "task.image_size=5", *overrides)
        return exp.features.stack(0)

    assert isinstance(stack()[1], Difference)
    assert isinstance(stack("features.stack.temporal=delay")[1], TimeDelay)
    esn = stack("features.stack.temporal=echo_state", "features.stack.at=first_sfa")
    assert isinstance(esn[2], EchoState) and esn[2].seed == 5  # seed 0 + 5 layers
    assert len(stack("features.stack.temporal=none")) == 14  # sfa_stack itself


def test_deltas_append_first_features_and_difference():
    exp = validate("features=sfa", "features.deltas=true", "features.k=6")
    assert (exp.features.k, exp.features.select, exp.features.deltas) == ("all", "first", True)
    s = exp.features.stack(0)
    assert isinstance(s[-2], FirstFeatures) and s[-2].k == 6 and isinstance(s[-1], Difference)
    df = validate("features=driving_force", "features.deltas=true").features.stack(0)
    assert [type(m) for m in df] == [Difference]


def test_velocities_append_difference_sfa_keeping_the_k_features():
    exp = validate("features=sfa", "features.velocities=4", "features.k=6")
    assert (exp.features.k, exp.features.select) == ("all", "first")
    last = exp.features.stack(0)[-1]
    assert isinstance(last, DifferenceSFA) and (last.out_features, last.keep) == (4, 6)
    df = validate("features=driving_force", "features.velocities=2", "features.k=all")
    (layer,) = df.features.stack(0)
    assert isinstance(layer, DifferenceSFA) and layer.keep is None  # all of the state
    assert last.lags == () and layer.lags == ()  # SFA's own basis unless asked


def test_top_lags_reach_the_stacks_last_sfa_through_the_config():
    exp = validate("experiment=beyond_cartpole", "features.stack.top_lags=[10,20,40]")
    stack = exp.features.stack(0)
    sfas = [m for m in stack.modules() if type(m).__name__ == "SFA"]
    assert len(sfas) == 5  # the thesis stack's
    assert sfas[-1].lags == (10, 20, 40) and all(m.lags == () for m in sfas[:-1])


def test_velocity_lags_reach_difference_sfa():
    exp = validate("features=sfa", "features.velocities=4", "features.velocity_lags=[20,5,10]")
    last = exp.features.stack(0)[-1]
    assert isinstance(last, DifferenceSFA) and last.lags == (5, 10, 20)


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["features=sfa", "features.velocities=2", "features.k=auto"], "features.velocities"),
        (
            ["features=sfa", "features.velocities=2", "features.deltas=true"],
            "features.velocities",
        ),
        (["features=sfa", "features.velocities=-1"], "features.velocities"),
        (["features=sfa", "features.velocity_lags=[5]"], "features.velocity_lags"),
        (
            ["features=sfa", "features.velocities=2", "features.velocity_lags=[1,5]"],
            "features.velocity_lags",
        ),
        (
            ["features=sfa", "features.velocities=2", "features.velocity_lags=[5,5]"],
            "features.velocity_lags",
        ),
        (["features=driving_force", "features.velocities=2", "features.k=9"], "features.k"),
        (["features=sfa", "features.velocities=2", "features.k=40"], "features.k"),
        (["features=sfa", "features.deltas=true", "features.k=auto"], "features.deltas"),
        (["features=driving_force", "features.deltas=true", "features.k=9"], "features.k"),
        (["features=temporal_sfa", "features.stack.temporal=lstm"], "features.stack.temporal"),
        (["features=temporal_sfa", "features.stack.at=top"], "features.stack.at"),
        (["features=temporal_sfa", "features.stack.frames=0"], "features.stack.frames"),
        (["features=temporal_sfa", "features.stack.leak_rate=1.5"], "features.stack.leak_rate"),
        (["features=temporal_sfa", "features.stack.units=0"], "features.stack.units"),
        (
            ["features=temporal_sfa", "features.stack.input_scaling=0"],
            "features.stack.input_scaling",
        ),
    ],
)
def test_bad_temporal_values_name_the_key(overrides, key):
    with pytest.raises(ConfigError) as err:
        validate(*overrides)
    assert err.value.key == key


def test_deltas_type_error_names_the_key():
    with pytest.raises(Exception, match="deltas"):
        validate("features=sfa", "features.deltas=maybe")
