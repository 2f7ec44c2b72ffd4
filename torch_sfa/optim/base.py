"""The stateful ask/tell wrapper shared by FEM and the hill climber (evotorch-style classes)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import torch
from torch import Tensor

from torch_sfa.seeding import seeded_generator


def check_told(
    name: str, center: Tensor, samples: Tensor, fitness: Tensor
) -> tuple[Tensor, Tensor]:
    """Validate what a ``tell`` gets: samples (..., P, d) and fitness (..., P) matching the
    center's batch, no NaN fitness; return both in the center's dtype and device."""
    batch, d = center.shape[:-1], center.shape[-1]
    samples = torch.as_tensor(samples, device=center.device).to(center.dtype)
    fitness = torch.as_tensor(fitness, device=center.device).to(center.dtype)
    if samples.ndim != center.ndim + 1 or samples.shape[:-2] != batch or samples.shape[-1] != d:
        raise ValueError(
            f"{name}: samples must have shape {(*batch, 'P', d)}, got {tuple(samples.shape)}"
        )
    if fitness.shape != samples.shape[:-1]:
        raise ValueError(
            f"{name}: fitness must have shape {tuple(samples.shape[:-1])}, "
            f"got {tuple(fitness.shape)}"
        )
    if torch.isnan(fitness).any():
        raise ValueError(f"{name}: fitness contains NaN")
    return samples, fitness


class SearchOptimizer:
    """Holds a functional optimizer's NamedTuple state and generator; higher fitness is better.

    ``center`` (R, d) is R independent searches, (d,) one. State is kept in float64; samples
    come back in the center's dtype. The generator is part of ``state_dict`` so a resumed run
    continues exactly. Subclasses set ``state_type`` and implement ``_ask`` / ``_tell``.
    """

    state_type: type[NamedTuple]
    #: state fields a saved state may lack (added later): they are kept from this search
    added_fields: tuple[str, ...] = ()

    def __init__(self, center: Tensor, seed: int | None, init: Callable[[Tensor], Any]) -> None:
        name = type(self).__name__
        center = torch.as_tensor(center)
        self.dtype = center.dtype if center.is_floating_point() else torch.get_default_dtype()
        if center.ndim not in (1, 2):
            raise ValueError(f"{name}: center must be (R, d) or (d,), got {tuple(center.shape)}")
        self.unbatched = center.ndim == 1
        c = center.to(torch.float64)
        self.state = init(c.unsqueeze(0) if self.unbatched else c)
        self.generator = seeded_generator(seed, c.device)

    def _ask(self, popsize: int) -> Tensor:
        raise NotImplementedError

    def _tell(self, samples: Tensor, fitness: Tensor) -> Any:
        raise NotImplementedError

    @property
    def center(self) -> Tensor:
        c = self.state.center.to(self.dtype)
        return c[0] if self.unbatched else c

    def ask(self, popsize: int = 1) -> Tensor:
        """Samples (R, P, d), or (P, d) for an unbatched center."""
        s = self._ask(popsize).to(self.dtype)
        return s[0] if self.unbatched else s

    def tell(self, samples: Tensor, fitness: Tensor) -> None:
        """Update with ``fitness`` (R, P) (or (P,)) of ``samples`` (R, P, d) (or (P, d))."""
        samples, fitness = torch.as_tensor(samples), torch.as_tensor(fitness)
        if self.unbatched:
            if samples.ndim != 2 or fitness.ndim != 1:
                raise ValueError(
                    f"{type(self).__name__}.tell: expected samples (P, d) and fitness (P,), "
                    f"got {tuple(samples.shape)} and {tuple(fitness.shape)}"
                )
            samples, fitness = samples.unsqueeze(0), fitness.unsqueeze(0)
        self.state = self._tell(samples, fitness)

    def state_dict(self) -> dict:
        out = {k: v.clone() for k, v in self.state._asdict().items()}
        out["generator"] = self.generator.get_state()
        out["unbatched"] = self.unbatched
        return out

    def load_state_dict(self, state_dict: dict) -> None:
        fields = self.state_type._fields
        current = self.state._asdict()
        state_dict = {**{k: current[k] for k in self.added_fields}, **state_dict}
        missing = set(fields) - set(state_dict)
        if missing:
            raise ValueError(
                f"{type(self).__name__}.load_state_dict: missing keys {sorted(missing)}"
            )
        for k in ("center", "cov"):  # the (R, d) of the search; settings may differ
            if k not in fields:
                continue
            new, old = torch.as_tensor(state_dict[k]), getattr(self.state, k)
            if new.shape != old.shape:
                raise ValueError(
                    f"{type(self).__name__}.load_state_dict: '{k}' has shape "
                    f"{tuple(new.shape)}, this search has {tuple(old.shape)}; build it with a "
                    "center of the saved (R, d) shape"
                )
        self.state = self.state_type(**{k: state_dict[k].clone() for k in fields})
        self.unbatched = bool(state_dict.get("unbatched", self.unbatched))
        if "generator" in state_dict:
            self.generator.set_state(state_dict["generator"])
