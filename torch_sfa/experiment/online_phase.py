"""Online features in the RL phase: `OnlineLearner` walks the world the agent faces now,
measures the policy features on it and lets the stack's `OnlineSFA` layers learn from it.

Why a walk and not the agent's own frames: the thesis fits SFA on a random walk because a
policy's frames cover the court poorly (a good policy keeps the paddle near the ball); the
learner keeps that data distribution, so a frozen and an online pipeline differ only in
whether they learn, and their correlations compare like with like. Each generation's walk
starts fresh from seeds derived from (seed, generation), so a resumed run walks exactly
what an uninterrupted one walks; the stack's statistics travel in the checkpoint.

Prequential measurement (test, then train): the correlation of each generation is taken
on frames the stack has not learned from yet. A step is all or nothing: interrupted, it
puts the stack back as it was, so a checkpoint never holds a half-learned stack.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from contextlib import nullcontext
from typing import Any

import torch

from torch_sfa.analysis import correlation
from torch_sfa.experiment.features import PolicyFeatures
from torch_sfa.experiment.schema import OnlineConfig
from torch_sfa.experiment.sfa_phase import Data, stack_outputs
from torch_sfa.layers import Noise
from torch_sfa.online import online_layers, update
from torch_sfa.seeding import derive_seed


class OnlineLearner:
    """Per RL generation: ``settings.frames`` walk frames of ``task`` with the params of that
    generation, the best |r| of the policy features with each driving-force component on
    them, then an `torch_sfa.online.update` of the stack when it has OnlineSFA layers
    (``learns``; a frozen stack is only measured)."""

    def __init__(
        self,
        features: PolicyFeatures,
        task: Any,
        settings: OnlineConfig,
        *,
        seed: int,
        device: torch.device | str = "cpu",
        source: str = "frames",
        stepping: Callable[[], Any] = nullcontext,
    ) -> None:
        self.features, self.task, self.settings = features, task, settings
        self.seed, self.source, self.stepping = seed, source, stepping
        self.device = torch.device(device)
        self.env = task.make_env(settings.envs, self.device, derive_seed(seed, "online-env"))
        self.learns = bool(online_layers(features.stack))
        self.names = tuple(task.driving_force_names)

    def step(self, generation: int, params: Any) -> dict[str, float]:
        """Walk, measure, learn; returns {driving-force name: best |r|} of this generation."""
        from torch_sfa.envs import collect

        self.env.params = params
        run_seed = derive_seed(self.seed, "online", generation)
        walk = self.task.walk.make(run_seed)
        with self.stepping(), torch.no_grad():
            data = Data.of(collect(self.env, self.settings.steps, walk, seed=run_seed), self.source)
        inputs, starts = data.inputs, data.starts
        stack = self.features.stack
        y = stack_outputs(stack, inputs, starts).index_select(-1, self.features.index)
        best = correlation(y, data.driving_force).abs().max(1).values
        if self.learns:
            for m in stack.modules():
                if isinstance(m, Noise):
                    m.reseed("online", generation)
            before = copy.deepcopy(stack.state_dict())
            try:
                update(stack, inputs, starts, schedule=self.settings.schedule)
            except BaseException:  # e.g. Ctrl-C: the checkpoint gets the stack as it was
                stack.load_state_dict(before)
                raise
        return {name: float(v) for name, v in zip(self.names, best, strict=True)}
