"""The typed objects an experiment is made of: what ``build`` returns and the phases take.

``Task`` (a registered env task with its params, time frame and walk), ``Walk``,
``Features`` (the policy-feature settings and the stack factory) and ``Experiment`` (all of
it plus the run settings). Plain frozen dataclasses: build them by hand in a test or a
notebook, no config needed.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from torch_sfa.experiment.schema import (
    AnalysisConfig,
    CollectConfig,
    LoggingConfig,
    OnlineConfig,
    RlConfig,
)

Policy = Callable[[Tensor, Any], Tensor]
OptimizerFactory = Callable[[Tensor, int], Any]


@dataclass(frozen=True)
class Walk:
    """The SFA phase's policy: ``RandomWalk`` keywords and, when ``aimed["aim_prob"]`` > 0,
    the task's aimed walk (``aimer``: ``AimedWalk`` for Pong, ``AleAimedWalk`` for ALE
    Pong; None: ``AimedWalk``) around it with the ``aimed`` keywords."""

    random_walk: Mapping[str, Any]
    aimed: Mapping[str, Any] = field(default_factory=dict)
    aimer: Callable[..., Any] | None = None

    def make(self, seed: int) -> Policy:
        """``RandomWalk(seed + 1)``, wrapped in the aimed walk (``seed + 2``) when aiming
        (return a share of the balls, docs/results.md)."""
        from torch_sfa.envs import AimedWalk, RandomWalk

        walk = RandomWalk(**self.random_walk, seed=seed + 1)
        if not self.aimed.get("aim_prob"):
            return walk
        return (self.aimer or AimedWalk)(walk, **self.aimed, seed=seed + 2)


@dataclass(frozen=True)
class Drift:
    """The world changes in the RL phase: from the first generation that starts at or after
    RL episode ``at_episode`` (per search) on, the envs run with ``params``."""

    at_episode: int
    params: Any

    def params_at(self, episodes_done: int, before: Any) -> Any:
        """The params of a generation that starts after ``episodes_done`` episodes."""
        return self.params if episodes_done >= self.at_episode else before


@dataclass(frozen=True)
class Task:
    """One registered task with its params, time frame, SFA-phase walk and optional drift."""

    name: str
    params: Any
    time_frame: bool
    walk: Walk
    drift: Drift | None = None

    def make_env(self, num_envs: int, device: torch.device, seed: int) -> Any:
        """``num_envs`` environments; frames go to a ring of buffers (``collect`` copies
        them and a rollout uses each observation once), and no ``final_obs`` is drawn (the
        phases never read it)."""
        from torch_sfa.envs.registry import make_env

        return make_env(
            self.name,
            num_envs,
            self.params,
            time_frame=self.time_frame,
            device=device,
            seed=seed,
            reuse_buffers=True,
            final_obs=False,
        )

    @property
    def frame_shape(self) -> tuple[int, ...]:
        from torch_sfa.envs.registry import TASKS

        h, w = TASKS[self.name].frame_shape(self.params)
        return (2, h, w) if self.time_frame else (h, w)

    @property
    def driving_force_names(self) -> tuple[str, ...]:
        from torch_sfa.envs.registry import TASKS

        return tuple(TASKS[self.name].driving_force_names)


@dataclass(frozen=True)
class Features:
    """The policy-feature settings; ``stack(seed)`` builds the unfitted stack (None: none)."""

    name: str
    source: str
    k: int | str
    select: str
    standardize: bool
    rl_noise_std: float
    stack: Callable[[int], nn.Module] | None
    deltas: bool = False  # the stack ends with FirstFeatures(k), Difference (k: all, first)


@dataclass(frozen=True)
class Experiment:
    """Everything ``run`` needs, as objects. ``config`` is the resolved plain config (for
    the checkpoint and TensorBoard), never read for settings.

    Attributes:
        seed: the run's seed (data, noise, envs, optimizer derive theirs from it).
        device, threads, step_threads: where and with how many CPU threads it runs.
        resume: False, True (the latest matching checkpoint) or a checkpoint path.
        task: the `Task` (params, walk, time frame, drift).
        features: the `Features` settings and the stack factory.
        optimizer, optimizer_name: ``(center, seed) -> search`` and its class name.
        collect, analysis, rl, logging, online: the settings dataclasses of those groups.
        output_dir, outputs_root: the run's directory and the root searched on resume.
        hparams: the values a sweep compares (TensorBoard hparams).
    """

    seed: int
    device: torch.device
    threads: int
    step_threads: int | None
    resume: bool | Path
    task: Task
    features: Features
    optimizer: OptimizerFactory
    optimizer_name: str
    collect: CollectConfig
    analysis: AnalysisConfig
    rl: RlConfig
    logging: LoggingConfig
    output_dir: Path
    outputs_root: Path
    config: dict[str, Any]
    hparams: dict[str, Any]
    online: OnlineConfig = field(default_factory=OnlineConfig)

    @property
    def title(self) -> str:
        return f"{self.task.name} / {self.features.name}"

    @contextmanager
    def stepping(self) -> Iterator[None]:
        """Limit torch's CPU threads to ``step_threads`` while stepping environments:
        their tensors are small and extra threads cost more than they give."""
        before = torch.get_num_threads()
        if self.device.type == "cpu" and self.step_threads:
            torch.set_num_threads(min(before, self.step_threads))
        try:
            yield
        finally:
            torch.set_num_threads(before)
