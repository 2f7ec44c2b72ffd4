"""Every config group option composes and builds; wrong values fail naming the key.

Type and enum errors are OmegaConf's (while Hydra composes, against the schema); range and
cross-field errors are ``ConfigError``s from ``build`` (before any work). Both name the
dotted key.
"""

from __future__ import annotations

import time

import pytest
import torch
from hydra.errors import HydraException, MissingConfigException
from omegaconf import OmegaConf, open_dict

from torch_sfa.errors import ConfigError
from torch_sfa.experiment import build

from .conftest import CONF, compose_cfg, tiny_cfg


def validate(cfg):
    """build() the config with an output dir (outside Hydra run() needs one)."""
    with open_dict(cfg):
        cfg.paths.output_dir = "unused"
    return build(cfg)


GROUPS = ("task", "features", "optimizer", "experiment", "sweep")


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def test_groups_have_the_documented_options():
    assert options("task") == ["ale_pong", "cartpole", "pong", "pong_hard"]
    assert set(options("features")) >= {
        "sfa",
        "pca",
        "pca_ica",
        "driving_force",
        "driving_force_noise",
        "sfa_driving_force",
        "raw",
    }
    assert set(options("optimizer")) == {"fem", "hill_climber"}
    assert {"thesis", "smoke"} <= set(options("experiment"))
    assert "pong_grid" in options("sweep")


@pytest.mark.parametrize(
    "group,option", [(g, o) for g in GROUPS for o in options(g)], ids=lambda v: str(v)
)
def test_every_option_composes_and_validates(group, option):
    cfg = compose_cfg([f"{group}={option}"])
    OmegaConf.resolve(cfg)
    if group == "features" or option in ("pong", "cartpole", "ale_pong"):
        assert cfg[group].name == option
    elif group == "task":  # a preset of a task (pong_hard): the env it builds is the task's
        assert option.startswith(cfg.task.name + "_")
    validate(cfg)
    if group == "sweep":
        hydra = compose_cfg([f"{group}={option}"], hydra=True).hydra
        assert str(hydra.mode) == "RunMode.MULTIRUN"
        assert hydra.sweeper.params


def test_user_keys_exist():
    cfg = compose_cfg()
    for key in (
        "task.image_size",
        "task.paddle_speed",
        "features.k",
        "collect.frames",
        "collect.envs",
        "rl.runs",
        "rl.episodes",
        "seed",
        "device",
        "resume",
    ):
        assert OmegaConf.select(cfg, key, default="MISSING") != "MISSING", key
    cart = compose_cfg(["task=cartpole"])
    assert cart.task.width and cart.task.height
    assert cfg.device == "auto" and cfg.resume is False and cfg.features.k == 8


def test_thesis_preset_and_pong_grid():
    cfg = compose_cfg(["experiment=thesis"])
    assert (cfg.rl.runs, cfg.rl.episodes) == (100, 5000)
    grid = compose_cfg(["sweep=pong_grid"], hydra=True).hydra.sweeper.params
    assert grid["task.image_size"] == "5,10,20,50" and grid["task"] == "pong,pong_hard"


def test_pong_hard_is_pong_with_the_slow_paddle_and_its_walk():
    easy, hard = compose_cfg(["task=pong"]).task, compose_cfg(["task=pong_hard"]).task
    assert (easy.paddle_speed, hard.paddle_speed) == (15.0, 5.0)
    assert hard.name == "pong" and hard.image_size == easy.image_size
    assert dict(hard.walk) == {
        "rate": 0.3,
        "noise": 0.3,
        "retarget_prob": 0.05,
        "aim_prob": 0.0,
        "aim_spread": 10.0,
        "aim_lead": None,
    }
    assert dict(easy.walk) == {
        "rate": 1.0,
        "noise": 0.0,
        "retarget_prob": 0.2,
        "aim_prob": 0.2,
        "aim_spread": 10.0,
        "aim_lead": None,
    }


def test_sfa_linear_is_the_thesis_stacks_first_layer_alone():
    """features=sfa_linear is features=sfa with one layer (Noise -> SFA, no expansion)."""
    linear = compose_cfg(["features=sfa_linear"])
    one_layer = compose_cfg(["features=sfa", "features.stack.layers=1"])
    assert linear.features.name == "sfa_linear" and linear.features.k == 8
    with open_dict(one_layer):
        one_layer.features.name = "sfa_linear"
    assert linear == one_layer
    stack = validate(linear).features.stack(0)
    assert [type(m).__name__ for m in stack] == ["Noise", "SFA"]


def test_output_dirs_are_under_outputs():
    hydra = compose_cfg(hydra=True).hydra
    assert OmegaConf.to_container(hydra.run)["dir"].startswith("${paths.outputs}/runs/")
    assert OmegaConf.to_container(hydra.sweep)["dir"].startswith("${paths.outputs}/multirun/")
    assert compose_cfg().paths.outputs == "outputs"


@pytest.mark.parametrize(
    "override,key",
    [
        ("task.image_size=0", "task.image_size"),
        ("task.paddle_speed=-1", "task.paddle_speed"),
        ("task.ball_speed=inf", "task.ball_speed"),
        ("task.max_bounces=0", "task.max_bounces"),  # every params field is a key
        ("features.k=64", "features.k"),
        ("features.k=many", "features.k"),
        ("features.k=0", "features.k"),
        ("features.rl_noise_std=inf", "features.rl_noise_std"),
        ("features.rl_noise_std=-1", "features.rl_noise_std"),
        ("features.stack.noise_std=inf", "features.stack.noise_std"),
        ("features.stack.layers=0", "features.stack.layers"),
        ("features.stack.top_lags=[1]", "features.stack.top_lags"),
        ("collect.frames=3", "collect.frames"),
        ("analysis.frames=4", "analysis.frames"),
        ("rl.runs=0", "rl.runs"),
        ("rl.episodes=7", "rl.episodes"),
        ("rl.episodes_per_sample=0", "rl.episodes_per_sample"),
        ("rl.episodes_per_sample=4", "rl.episodes"),
        ("rl.checkpoint_every=0", "rl.checkpoint_every"),
        ("logging.frames=-1", "logging.frames"),
        ("seed=-1", "seed"),
        ("threads=0", "threads"),
        ("step_threads=0", "step_threads"),
        ("device=tpu", "device"),
        ("resume=''", "resume"),
        ("features.stack._target_=nowhere.stack", "features.stack._target_"),
        ("optimizer._target_=torch_sfa.optim.Nope", "optimizer._target_"),
        ("optimizer.std=0", "optimizer.std"),
        ("optimizer.std=-1", "optimizer.std"),
        ("optimizer.std=inf", "optimizer.std"),
        ("optimizer.inflation=inf", "optimizer.inflation"),
        ("optimizer.min_std=nan", "optimizer.min_std"),
        ("optimizer.restart_below=8", "optimizer.restart_below"),
        ("optimizer.restart_after=100", "optimizer.restart_after"),
        ("task.walk.rate=0", "task.walk.rate"),
        ("task.walk.rate=inf", "task.walk.rate"),
        ("task.walk.retarget_prob=2", "task.walk.retarget_prob"),
        ("task.walk.noise=-1", "task.walk.noise"),
        ("task.walk.aim_prob=1.5", "task.walk.aim_prob"),
        ("task.walk.aim_spread=-1", "task.walk.aim_spread"),
        ("task.walk.aim_spread=inf", "task.walk.aim_spread"),
        # keys the schema does not know, added with + as Hydra's own message suggests
        ("+rl.episode=5", "rl.episode"),
        ("+task.walk.speed=1", "task.walk.speed"),
        ("+features.stack.depth=3", "features.stack.depth"),
        ("+optimizer.sigma=1", "optimizer.sigma"),
        ("+epochs=3", "epochs"),
    ],
)
def test_wrong_value_names_the_key(override, key):
    cfg = compose_cfg(["experiment=smoke", override])
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        validate(cfg)
    assert str(err.value).startswith(key + "="), str(err.value)
    assert err.value.key == key
    assert time.perf_counter() - t0 < 5  # refused before any work


def test_a_restart_check_shorter_than_the_window_names_restart_after():
    cfg = compose_cfg(["task=pong", "experiment=near_optimal", "optimizer.restart_after=10"])
    with pytest.raises(ConfigError) as err:
        validate(cfg)
    assert err.value.key == "optimizer.restart_after" and "window (50)" in str(err.value)


@pytest.mark.parametrize(
    "override,key",
    [
        ("rl.runs=abc", "rl.runs"),
        ("task.walk.aim_prob=often", "task.walk.aim_prob"),
        ("features.source=pixels", "features.source"),
        ("features.select=fastest", "features.select"),
        ("task.time_frame=maybe", "task.time_frame"),
        ("rl.common_starts=sometimes", "rl.common_starts"),
        ("rl.episode=5", "rl.episode"),  # without +: Hydra refuses it itself
    ],
)
def test_type_errors_are_refused_while_composing(override, key):
    with pytest.raises(HydraException) as err:
        compose_cfg(["experiment=smoke", override])
    assert key in str(err.value) or key.rsplit(".", 1)[-1] in str(err.value), str(err.value)


def test_a_custom_task_of_the_registry_gets_a_schema_from_its_params():
    """A task is its Dynamics (with a params dataclass) in the registry: the schema lists
    every params field, null meaning the params default."""
    from torch_sfa.envs import PongParams
    from torch_sfa.experiment.schema import task_schema

    schema = task_schema("pong", PongParams)
    import dataclasses

    names = [f.name for f in dataclasses.fields(schema)]
    assert names[:4] == ["name", "time_frame", "walk", "drift"]
    assert set(names[4:]) == {f.name for f in dataclasses.fields(PongParams)}
    cfg = OmegaConf.structured(schema)
    assert cfg.image_size is None and cfg.name == "pong"
    drift = [f.name for f in dataclasses.fields(type(OmegaConf.to_object(cfg.drift)))]
    assert drift == ["at_episode", *(f.name for f in dataclasses.fields(PongParams))]


def test_cartpole_size_checked():
    with pytest.raises(ConfigError, match=r"^task\.width="):
        validate(compose_cfg(["task=cartpole", "task.width=0"]))


def test_cartpole_aims_by_balancing():
    """On cart-pole ``task.walk.aim_prob`` / ``aim_spread`` are the `BalancingWalk`'s."""
    from torch_sfa.envs import BalancingWalk

    cfg = compose_cfg(["task=cartpole", "task.walk.aim_prob=0.5", "task.walk.aim_spread=0.3"])
    walk = validate(cfg).task.walk
    assert walk.aimer is BalancingWalk and dict(walk.aimed) == {"aim_prob": 0.5, "aim_spread": 0.3}
    assert isinstance(walk.make(0), BalancingWalk)
    plain = validate(compose_cfg(["task=cartpole", "task.walk.aim_prob=0"])).task.walk
    assert not isinstance(plain.make(0), BalancingWalk)  # 0: the plain walk
    with pytest.raises(ConfigError, match=r"^task\.walk\.aim_prob=1\.5"):
        validate(compose_cfg(["task=cartpole", "task.walk.aim_prob=1.5"]))
    with pytest.raises(ConfigError, match=r"^task\.walk\.aim_spread=-1"):
        validate(compose_cfg(["task=cartpole", "task.walk.aim_prob=1", "task.walk.aim_spread=-1"]))


@pytest.mark.skipif(torch.cuda.is_available(), reason="CUDA is present here")
def test_cuda_without_cuda_fails_naming_device():
    with pytest.raises(ConfigError, match=r"^device='cuda'.*no CUDA"):
        validate(compose_cfg(["device=cuda"]))


def test_unknown_features_name_is_a_clear_hydra_error():
    with pytest.raises((MissingConfigException, HydraException)) as err:
        compose_cfg(["features=nope"])
    msg = str(err.value)
    assert "features/nope" in msg and "sfa" in msg  # names the group and lists the options


@pytest.mark.parametrize(
    "extra,key",
    [
        (["features=driving_force", "features.k=6"], "features.k"),
        (["features=raw", "features.k=26"], "features.k"),
        (["task.image_size=0"], "task.image_size"),
    ],
)
def test_run_fails_before_any_work(tmp_path, extra, key):
    from torch_sfa.experiment import run

    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        run(tiny_cfg(tmp_path / "job", *extra))
    assert str(err.value).startswith(key + "="), str(err.value)
    assert time.perf_counter() - t0 < 5
    assert not (tmp_path / "job" / "checkpoint.pt").exists()


def test_near_optimal_preset_is_the_documented_recipe():
    """docs/results.md's near-optimal run: k 16, 8 episodes per sample, min_std 0.05,
    restarts below 8 after 150 generations."""
    cfg = compose_cfg(["task=pong", "experiment=near_optimal"])
    assert cfg.features.k == 16 and cfg.optimizer.min_std == 0.05
    assert (cfg.optimizer.restart_below, cfg.optimizer.restart_after) == (8.0, 1500)
    assert (cfg.rl.runs, cfg.rl.episodes, cfg.rl.episodes_per_sample) == (20, 40000, 8)
    assert cfg.rl.popsize == 10 and cfg.task.paddle_speed == 15.0
    validate(cfg)
