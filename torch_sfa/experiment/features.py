"""The policy features: the fitted stack, the chosen outputs, per-column standardization.

``PolicyFeatures(stack, index, mean, std)`` maps observations (..., D) to the k policy inputs.
SFA outputs already have unit variance, but the driving force and raw pixels do not, and a
LinearPolicy searched with an isotropic FEM start needs inputs of similar scale. Per-column
scaling (not whitening) keeps each column's meaning, so the correlation table still names
driving-force components.

A stack with temporal layers (`torch_sfa.layers.temporal`: differences, delays, a
reservoir) keeps per-episode state in rollouts: ``begin_episodes(n)``, then ``step(x, rows)``
once per time step (what `torch_sfa.rl.rollout` calls).
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor, nn

from torch_sfa.errors import ArgumentError


def check_noise_std(value: Any) -> float:
    """The RL feature noise std: a finite number >= 0."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0:
        raise ArgumentError("PolicyFeatures", "noise_std", value, "must be a finite number >= 0")
    return float(value)


class PolicyFeatures(nn.Module):
    """Observations (..., D) -> the k chosen stack outputs, standardized, (..., k).

    Args:
        stack: the fitted feature stack (an ``nn.Identity`` for raw inputs).
        index: ``(k,)`` the stack outputs the policy gets.
        mean, std: ``(k,)`` their standardization (from the SFA-phase data).
        noise_std: Gaussian noise on the standardized features in the RL phase.

    ``noise_std`` > 0 adds Gaussian noise (in units of the standardized features) drawn from
    ``self.generator`` when set; the RL phase reseeds it per generation so a resumed run
    draws the same noise.
    """

    def __init__(
        self, stack: nn.Module, index: Tensor, mean: Tensor, std: Tensor, noise_std: float = 0.0
    ) -> None:
        super().__init__()
        self.stack = stack
        self.register_buffer("index", index.long().clone())
        self.register_buffer("mean", mean.clone())
        self.register_buffer("std", std.clone())
        self.noise_std = check_noise_std(noise_std)
        self.generator: torch.Generator | None = None
        self._stepper: Any = None  # an EpisodeStepper of the stack, set by begin_episodes

    @property
    def out_features(self) -> int:
        return int(self.index.numel())

    def forward(self, x: Tensor, episode_starts: Tensor | None = None) -> Tensor:
        """Whole sequences (..., T, D), or single steps (N, D) of a stack without temporal
        layers. ``episode_starts`` (..., T) go to the stack's temporal layers (a difference
        is then 0 at an episode's first step, as in a rollout); None: one episode per
        sequence. A stack without temporal layers ignores them (its own forward runs)."""
        from torch_sfa.fitting import leaves
        from torch_sfa.layers.temporal import run_with_starts, takes_starts

        layers = leaves(self.stack) if episode_starts is not None else []
        if not takes_starts(layers):
            return self._select(self.stack(x))
        return self._select(run_with_starts(layers, x, episode_starts))

    def begin_episodes(self, n: int) -> None:
        """Start ``n`` episodes: the temporal layers' states are reset (to their state
        before an episode's first step)."""
        from torch_sfa.layers.temporal import EpisodeStepper

        self._stepper = EpisodeStepper(self.stack, n)

    def step(self, x: Tensor, rows: Tensor | None = None) -> Tensor:
        """One time step (M, D) of the episodes ``rows`` (M,) of those begun (None: all of
        them, in order) -> (M, k); without temporal layers, ``forward``."""
        return self._select(self._stepper(x, rows))

    def _select(self, y: Tensor) -> Tensor:
        y = (y.index_select(-1, self.index) - self.mean) / self.std
        if self.noise_std > 0:
            noise = torch.randn(y.shape, generator=self.generator, device=y.device, dtype=y.dtype)
            y = y + self.noise_std * noise
        return y

    def selection_state(self) -> dict[str, Tensor]:
        """The selection and standardization buffers (CPU), what a checkpoint keeps besides
        the stack's state_dict."""
        return {"index": self.index.cpu(), "mean": self.mean.cpu(), "std": self.std.cpu()}


def standardization(y: Tensor, enabled: bool, eps: float = 1e-8) -> tuple[Tensor, Tensor]:
    """Per-column mean and std of ``y`` (..., T, K) (ddof 0); constant columns get std 1."""
    if not enabled:
        return unit_scaling(y.shape[-1], y.dtype, y.device)
    flat = y.reshape(-1, y.shape[-1]).double()
    return scaling(flat.mean(0), flat.std(0, correction=0), y.dtype, eps)


def unit_scaling(k: int, dtype: torch.dtype, device: Any) -> tuple[Tensor, Tensor]:
    """Mean 0 and std 1 for ``k`` columns: standardization switched off."""
    zeros = torch.zeros(k, dtype=dtype, device=device)
    return zeros, torch.ones_like(zeros)


def scaling(
    mean: Tensor, std: Tensor, dtype: torch.dtype, eps: float = 1e-8
) -> tuple[Tensor, Tensor]:
    """The standardization of columns with these (float64) mean and std (ddof 0), in
    ``dtype``: a std of at most ``eps`` (a constant column) becomes 1. The streamed SFA
    phase gives its running moments here, the in-memory one ``standardization``'s."""
    std = torch.where(std > eps, std, torch.ones_like(std))
    return mean.to(dtype), std.to(dtype)
