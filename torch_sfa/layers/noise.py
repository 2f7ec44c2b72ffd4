"""Additive Gaussian noise while training (like Dropout): regularizes SFA's covariances."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from .base import SUPPORTED_DTYPES


class Noise(nn.Module):
    """Adds N(0, std^2) noise in training mode; the identity in eval mode.

    ``relative`` scales ``std`` by a spread of the input estimated (ddof=0) on each chunk:
    ``True`` or ``"feature"`` by its RMS standard deviation sqrt(mean_i var_i), so one
    setting suits pixels and unit-variance SFA outputs alike; ``"total"`` by its total
    standard deviation sqrt(sum_i var_i), so one setting suits images of every size (the
    per-pixel spread of a small moving object shrinks as the image grows; measured on Pong
    from 5x5 to 50x50, see docs/results.md). Randomness: an explicit
    ``generator`` (it must live on the data's device), or ``seed`` (a generator per
    device, created lazily and seeded with ``seed``), or torch's global RNG.
    """

    def __init__(
        self,
        std: float,
        *,
        relative: bool | str = False,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        super().__init__()
        if not std >= 0:
            raise ValueError(f"Noise: std must be >= 0, got {std}")
        if seed is not None and generator is not None:
            raise ValueError("Noise: give seed or generator, not both")
        if relative not in (False, True, "feature", "total"):
            raise ValueError(
                f"Noise: relative must be False, True, 'feature' or 'total', got {relative!r}"
            )
        self.std = float(std)
        self.relative = relative
        self.seed = seed
        self.generator = generator
        self._generators: dict[str, torch.Generator] = {}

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
            self._generators[key] = torch.Generator(device=device).manual_seed(self.seed)
        return self._generators[key]

    def forward(self, x: Tensor) -> Tensor:
        if not isinstance(x, Tensor) or x.dtype not in SUPPORTED_DTYPES:
            raise TypeError(
                f"Noise: expects a float32/float64 tensor, got {type(x)} {getattr(x, 'dtype', '')}"
            )
        if not self.training or self.std == 0:
            return x
        std = self.std
        if self.relative:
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
        return f"std={self.std}, relative={self.relative}, seed={self.seed}"
