"""task=ale_pong through the experiment layer: a tiny run on the real emulator (flat SFA on
downsampled frames, hsfa on the full playfield, the RAM driving force as policy input), and
the clear error where the atari extra is missing."""

from __future__ import annotations

import json
import sys

import pytest

from torch_sfa.envs import ale_pong
from torch_sfa.errors import ConfigError
from torch_sfa.experiment import build, run

from .conftest import compose_cfg, tiny_cfg

ALE = ["task=ale_pong", "task.image_size=10", "rl.max_steps=20", "collect.frames=240"]


def test_missing_extra_is_a_config_error_before_any_work(monkeypatch):
    monkeypatch.setitem(sys.modules, "ale_py", None)  # import ale_py now fails
    with pytest.raises(ConfigError, match="atari extra") as err:
        build(compose_cfg(["task=ale_pong"]))
    assert err.value.key == "task.name"
    with pytest.raises(ImportError, match="atari extra"):
        ale_pong.AlePong(1)


@pytest.mark.parametrize(
    "features",
    [
        ["features=sfa"],
        ["features=driving_force"],
        ["features=pca"],
        ["features=sfa", "collect.stream=true"],  # each pass re-walks the emulator
    ],
    ids=["sfa", "driving_force", "pca", "sfa-streamed"],
)
def test_tiny_runs(tmp_path, features):
    pytest.importorskip("ale_py", reason='needs the atari extra: pip install -e ".[atari]"')
    run(tiny_cfg(tmp_path, *ALE, "analysis.frames=120", *features))
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics["correlation"]) == set(ale_pong.DRIVING_FORCE_NAMES)
    assert metrics["env_steps"] > 0


@pytest.mark.parametrize("features", ["sfa_linear", "driving_force", "pca"])
def test_ale_pong_rl_preset_is_the_measured_recipe_for_every_input(features):
    """experiment=ale_pong_rl (with its baselines on the command line) composes to the
    config of docs/results.md's sweeps (sessions 18 and 19), key for key."""
    measured = ["task=ale_pong", f"features={features}", "rl.runs=3", "rl.episodes=1500"]
    expected = compose_cfg([*measured, "rl.common_starts=true"])
    extra = [] if features == "sfa_linear" else [f"features={features}"]
    assert compose_cfg(["experiment=ale_pong_rl", *extra]) == expected
    assert expected.features.name == features and expected.task.name == "ale_pong"


def test_ale_pong_features_preset_is_the_measured_recipe():
    """experiment=ale_pong_features composes to the config of docs/results.md's session-23
    sweep (the just-in-time walk, linear SFA with the tie-break among 16), key for key."""
    measured = ["task=ale_pong", "task.walk.aim_prob=1.0", "task.walk.aim_lead=2"]
    measured += ["features=sfa_linear", "features.stack.top_lags=[5,10,20]"]
    measured += ["features.stack.top_lag_outputs=16", "rl.runs=1", "rl.episodes=10"]
    assert compose_cfg(["experiment=ale_pong_features"]) == compose_cfg(measured)
    pytest.importorskip("ale_py", reason='needs the atari extra: pip install -e ".[atari]"')
    from torch_sfa.experiment.sfa_phase import make_stack

    exp = build(compose_cfg(["experiment=ale_pong_features", "paths.output_dir=unused"]))
    assert exp.task.walk.aimed["aim_prob"] == 1.0 and exp.task.walk.aimed["aim_lead"] == 2.0
    top = make_stack(exp)[-1]
    assert (top.lags, top.lag_outputs) == ((5, 10, 20), 16)
