"""Adding a task is what docs/architecture.md says: a params dataclass and pure functions in a
``Dynamics``, one registry entry and one config entry. Then the whole system runs on it
(collect, fit, analysis, FEM) with no other change, and its bad values name their keys."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import pytest
import torch
from hydra.core.config_store import ConfigStore
from torch import Tensor

from torch_sfa.envs import Dynamics, registry
from torch_sfa.errors import ArgumentError, ConfigError
from torch_sfa.experiment import build, run
from torch_sfa.experiment.schema import task_schema

from .conftest import compose_cfg


# ---- the whole task: params, state, four pure functions, one Dynamics (about 40 lines) ----------
@dataclass(frozen=True)
class ReachParams:
    width: int = 8
    speed: float = 0.1
    max_steps: int = 30

    def __post_init__(self) -> None:
        if self.width < 2:
            raise ArgumentError("ReachParams", "width", self.width, "must be an integer >= 2")


@dataclass
class ReachState:
    x: Tensor  # (B,) position in [0, 1]; the goal is 0.5
    steps: Tensor  # (B,) int64


def reach_reset(p: ReachParams, n: int, gen: torch.Generator, device, dtype) -> ReachState:
    x = torch.rand(n, generator=gen, device=device, dtype=dtype)
    return ReachState(x, torch.zeros(n, dtype=torch.int64, device=device))


def reach_step(s: ReachState, a: Tensor, p: ReachParams):
    x, steps = (s.x + p.speed * a).clamp(0, 1), s.steps + 1
    reward = 1 - 2 * (x - 0.5).abs()
    return (
        ReachState(x, steps),
        reward,
        torch.zeros_like(steps, dtype=torch.bool),
        steps >= p.max_steps,
    )


def reach_render(s: ReachState, p: ReachParams, out: Tensor | None = None) -> Tensor:
    centres = (torch.arange(p.width, device=s.x.device, dtype=s.x.dtype) + 0.5) / p.width
    frame = (1 - (centres - s.x[:, None]).abs() * p.width).clamp(0, 1)[:, None, :]
    return frame if out is None else out.copy_(frame)


REACH = Dynamics(
    name="Reach",
    params_type=ReachParams,
    reset=reach_reset,
    step=reach_step,
    render=reach_render,
    driving_force=lambda s: s.x[:, None],
    frame_shape=lambda p: (1, p.width),
    driving_force_names=("x",),
)


@pytest.fixture
def reach_task(monkeypatch):
    """The registry entry (one line in envs/registry.py) and the config entry (the
    equivalent of conf/task/reach.yaml: ``defaults: [reach_schema, _self_]``)."""
    monkeypatch.setattr(registry, "TASKS", MappingProxyType({**registry.TASKS, "reach": REACH}))
    ConfigStore.instance().store(group="task", name="reach", node=task_schema("reach", ReachParams))


def test_the_whole_system_runs_on_a_new_task(reach_task, tmp_path):
    overrides = ["task=reach", "experiment=smoke", "logging.figures=false", "task.width=6"]
    overrides += ["collect.frames=4000", "features.stack.layers=2", "features.stack.out_features=8"]
    cfg = compose_cfg([*overrides, f"paths.output_dir={tmp_path}"])
    exp = build(cfg)
    assert exp.task.params == ReachParams(width=6) and exp.task.frame_shape == (1, 6)
    metrics = run(cfg)
    assert metrics["episodes"] == 6 and set(metrics["correlation"]) == {"x"}
    assert abs(metrics["correlation"]["x"]["corr"]) > 0.9  # SFA finds the position
    assert (tmp_path / "checkpoint.pt").is_file()


def test_a_new_task_s_bad_value_names_its_key(reach_task):
    cfg = compose_cfg(["task=reach", "task.width=1", "paths.output_dir=unused"])
    with pytest.raises(ConfigError, match=r"^task\.width=1"):
        build(cfg)
    cfg = compose_cfg(["task=reach", "+task.height=3", "paths.output_dir=unused"])
    with pytest.raises(ConfigError, match=r"^task\.height=3"):
        build(cfg)
