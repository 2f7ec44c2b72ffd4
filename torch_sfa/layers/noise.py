"""Additive Gaussian noise while training (like Dropout): regularizes SFA's covariances."""

from __future__ import annotations

from typing import Any, Literal

import torch
from torch import Tensor, nn

from ..errors import ArgumentError
from ..seeding import derive_seed, seeded_generator
from .arguments import check_nonnegative, check_seed
from .data import check_float

Relative = Literal["none", "feature", "total"]
#: the values of ``relative``; the bools False and True are aliases of "none" and "feature"
RELATIVE_MODES: tuple[Relative, ...] = ("none", "feature", "total")


def relative_mode(owner: str, name: str, value: Any) -> Relative:
    """The ``relative`` choice as one of RELATIVE_MODES (False -> "none", True -> "feature")."""
    if isinstance(value, bool):
        return "feature" if value else "none"
    if isinstance(value, str) and value in RELATIVE_MODES:
        return value  # type: ignore[return-value]
    raise ArgumentError(
        owner, name, value, "must be 'none', 'feature' or 'total' (or False/True for none/feature)"
    )


class Noise(nn.Module):
    """Adds N(0, std^2) noise in training mode; the identity in eval mode.

    ``relative`` scales ``std`` by a spread of the input estimated (ddof=0) on each chunk:
    ``"none"`` not at all (``std`` is absolute); ``"feature"`` by its RMS standard
    deviation sqrt(mean_i var_i), so one setting suits pixels and unit-variance SFA outputs
    alike; ``"total"`` by its total standard deviation sqrt(sum_i var_i), so one setting
    suits images of every size (the per-pixel spread of a small moving object shrinks as
    the image grows; see docs/results.md). ``False`` and ``True`` are accepted as aliases
    of ``"none"`` and ``"feature"``. Randomness: an explicit ``generator`` (it must live on
    the data's device), or ``seed`` (a generator per device, created lazily and seeded with
    ``seed``), or torch's global RNG when both are None.

    Args:
        std: the noise's standard deviation (absolute, or relative to the input's spread).
        relative: ``"none"``, ``"feature"`` or ``"total"`` (or False / True).
        seed: seed of the layer's own generators; `torch_sfa.fit` reseeds them at the
            start of every fit (`reseed`), so a seeded stack refits identically.
        generator: an explicit ``torch.Generator`` (not together with ``seed``).

    Shapes:
        any ``(..., D)`` in, the same out.

    Raises:
        torch_sfa.errors.ArgumentError: a negative ``std``, an unknown ``relative``, or
            both ``seed`` and ``generator``.
    """

    def __init__(
        self,
        std: float,
        *,
        relative: Relative | bool = "none",
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        self.std = check_nonnegative("Noise", "std", std)
        self.relative: Relative = relative_mode("Noise", "relative", relative)
        self.seed = check_seed("Noise", "seed", seed)
        if generator is not None and not isinstance(generator, torch.Generator):
            raise ArgumentError("Noise", "generator", generator, "must be a torch.Generator")
        if seed is not None and generator is not None:
            raise ArgumentError("Noise", "generator", generator, "cannot be given with a seed")
        self.generator = generator
        self._generators: dict[str, torch.Generator] = {}
        self._tags: tuple[int | str, ...] = ()

    def reseed(self, *tags: int | str) -> Noise:
        """Restart the draws of ``seed`` (the generators are recreated on next use), so the
        next forward draws what a fresh layer would. No effect with an explicit
        ``generator`` (the caller owns it) or the global RNG. `torch_sfa.fit` calls it.
        With ``tags`` the draws restart from ``derive_seed(seed, *tags)`` instead: another
        reproducible stream per tag (online learning reseeds per RL generation)."""
        self._generators.clear()
        self._tags = tags
        return self

    def _generator(self, device: torch.device) -> torch.Generator | None:
        if self.generator is not None:
            if torch.device(self.generator.device).type != device.type:
                raise ValueError(
                    f"Noise: the generator is on {self.generator.device}, the data on {device}"
                )
            return self.generator
        if self.seed is None:
            return None
        key = str(device)
        if key not in self._generators:
            seed = derive_seed(self.seed, *self._tags) if self._tags else self.seed
            self._generators[key] = seeded_generator(seed, device)
        return self._generators[key]

    def forward(self, x: Tensor) -> Tensor:
        check_float("Noise", x)
        if not self.training or self.std == 0:
            return x
        std = self.std
        if self.relative != "none":
            x2 = x.detach().reshape(-1, x.shape[-1]) if x.ndim else x.detach().reshape(1, 1)
            var = x2.var(0, correction=0) if x2.shape[0] > 1 else x2.new_zeros(1)
            var = var.sum() if self.relative == "total" else var.mean()
            std = std * float(var.sqrt())
        if std == 0:
            return x
        noise = torch.randn(
            x.shape, generator=self._generator(x.device), dtype=x.dtype, device=x.device
        )
        return x + noise.mul_(std)

    def extra_repr(self) -> str:
        return f"std={self.std}, relative={self.relative!r}, seed={self.seed}"
