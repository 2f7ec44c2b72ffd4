"""Stochastic hill climber (thesis Algorithm 1), batched over independent searches.

Each round mutates the current solution with Gaussian noise (std 0.1, PyBrain's default)
and keeps the challenger if it is at least as good; a worse challenger is accepted with the
Metropolis probability exp(-|f_challenger - f_current| / temperature), and never at
temperature 0 (pure hill climbing). The thesis prints the test as ``exp(|df / T|) < random``,
which is the wrong way round (exp(|.|) >= 1 is never below a uniform draw); we implement the
standard rule ``random < exp(-|df| / T)``.

With ``popsize`` P > 1 the P challengers are evaluated in parallel and the best of them is
the one compared with the current solution. The start point is not evaluated (its fitness
is -inf unless given), so the first challenger always replaces it. Fitness is deterministic
here: the current solution is not re-evaluated.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from torch_sfa.errors import ArgumentError

from .base import SearchOptimizer, check_told

__all__ = ["HCState", "hc_init", "hc_ask", "hc_tell", "HillClimber"]


class HCState(NamedTuple):
    """State of a batch of hill climbers; all fields are tensors.

    Attributes:
        center: ``(..., d)`` the current solution.
        fitness: ``(...)`` its fitness (-inf: not evaluated yet).
        std: ``()`` the mutation std.
        temperature: ``()`` the Metropolis temperature (0: pure hill climbing).
        count: ``()`` int64 evaluations told.
        accepted_worse: ``(...)`` int64 worse challengers accepted so far.
    """

    center: Tensor  # (..., d) current solution
    fitness: Tensor  # (...) its fitness (-inf: not evaluated yet)
    std: Tensor  # () mutation std
    temperature: Tensor  # () Metropolis temperature (0: pure hill climbing)
    count: Tensor  # () int64 evaluations told
    accepted_worse: Tensor  # (...) int64 worse challengers accepted so far


def hc_init(
    center: Tensor, std: float = 0.1, *, temperature: float = 0.0, fitness: Tensor | None = None
) -> HCState:
    """Start hill climbers at ``center`` (..., d), optionally with its known ``fitness``.

    Args:
        center: ``(..., d)``: leading dims are independent climbers.
        std: the mutation std (finite, > 0).
        temperature: the Metropolis temperature (finite, >= 0).
        fitness: the center's fitness, broadcast to the leading dims; None: -inf.

    Returns:
        An `HCState` in the center's dtype and device.
    """
    center = torch.as_tensor(center)
    if not center.is_floating_point():
        center = center.to(torch.get_default_dtype())
    if center.ndim < 1 or center.shape[-1] < 1:
        raise ValueError(f"hc_init: center must have shape (..., d), got {tuple(center.shape)}")
    if not 0 < float(std) < math.inf:
        raise ArgumentError("hc_init", "std", std, "must be a finite number > 0")
    if not 0 <= float(temperature) < math.inf:
        raise ArgumentError("hc_init", "temperature", temperature, "must be a finite number >= 0")
    kw = dict(dtype=center.dtype, device=center.device)
    batch = center.shape[:-1]
    if fitness is None:
        fit = torch.full(batch, float("-inf"), **kw)
    else:
        fit = torch.as_tensor(fitness, **kw).expand(batch).clone()
        if torch.isnan(fit).any():
            raise ValueError("hc_init: fitness contains NaN")
    return HCState(
        center=center.clone(),
        fitness=fit,
        std=torch.tensor(float(std), **kw),
        temperature=torch.tensor(float(temperature), **kw),
        count=torch.zeros((), dtype=torch.int64, device=center.device),
        accepted_worse=torch.zeros(batch, dtype=torch.int64, device=center.device),
    )


def hc_ask(state: HCState, popsize: int = 1, generator: torch.Generator | None = None) -> Tensor:
    """Challengers (..., P, d): the current solution plus N(0, std^2) noise."""
    if int(popsize) < 1:
        raise ValueError(f"hc_ask: popsize must be >= 1, got {popsize}")
    c = state.center
    shape = (*c.shape[:-1], int(popsize), c.shape[-1])
    noise = torch.randn(shape, generator=generator, dtype=c.dtype, device=c.device)
    return c.unsqueeze(-2) + state.std * noise


def hc_tell(
    state: HCState, samples: Tensor, fitness: Tensor, generator: torch.Generator | None = None
) -> HCState:
    """Compare the best of the told challengers with the current solution (Metropolis)."""
    c = state.center
    batch, d = c.shape[:-1], c.shape[-1]
    samples, fitness = check_told("hc_tell", c, samples, fitness)
    best_f, idx = fitness.max(-1)
    best_z = torch.gather(samples, -2, idx[..., None, None].expand(*batch, 1, d)).squeeze(-2)
    better = best_f >= state.fitness
    u = torch.rand(batch, generator=generator, dtype=c.dtype, device=c.device)
    t = state.temperature
    if float(t) > 0:
        prob = torch.exp(-(state.fitness - best_f).abs() / t)
        worse_ok = ~better & (u < prob)
    else:
        worse_ok = torch.zeros_like(better)
    take = better | worse_ok
    return state._replace(
        center=torch.where(take.unsqueeze(-1), best_z, c),
        fitness=torch.where(take, best_f, state.fitness),
        count=state.count + fitness.shape[-1],
        accepted_worse=state.accepted_worse + worse_ok.to(torch.int64),
    )


class HillClimber(SearchOptimizer):
    """Stateful hill climber with the same ask/tell/center/state_dict shape as ``FEM``.

    Args:
        center: the start, ``(R, d)`` or ``(d,)``; it is not evaluated, so the first
            challenger always replaces it.
        std: the mutation std.
        temperature: the Metropolis temperature; 0 never accepts a worse challenger.
        seed: seed of the mutations and acceptance draws.

    Raises:
        torch_sfa.errors.ArgumentError: std not finite and > 0, or temperature not finite
            and >= 0.
    """

    state_type = HCState

    def __init__(
        self,
        center: Tensor,
        std: float = 0.1,
        *,
        temperature: float = 0.0,
        seed: int | None = None,
    ) -> None:
        super().__init__(center, seed, lambda c: hc_init(c, std, temperature=temperature))

    def _ask(self, popsize: int) -> Tensor:
        return hc_ask(self.state, popsize, self.generator)

    def _tell(self, samples: Tensor, fitness: Tensor) -> HCState:
        return hc_tell(self.state, samples, fitness, self.generator)

    def stats(self) -> dict[str, float]:
        f = self.state.fitness
        finite = f[torch.isfinite(f)]
        return {
            "fitness": float(finite.mean()) if finite.numel() else float("nan"),
            "accepted_worse": float(self.state.accepted_worse.double().mean()),
            "evaluations": float(self.state.count),
        }
