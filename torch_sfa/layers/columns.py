"""`Columns`: a fixed subset of the features (dim -1), e.g. the driving force without its
ball direction, the information a single frame holds (``features.components``)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from ..errors import ArgumentError


class Columns(nn.Module):
    """``x[..., indices]``: the features at ``indices`` (dim -1), in that order.

    Stateless, nothing to fit, differentiable; the indices are a buffer, so the layer moves
    with ``.to(device)`` and is in ``state_dict``. Every leading dim (sequences, time) is kept.
    """

    def __init__(self, indices: Sequence[int]) -> None:
        super().__init__()
        idx = list(indices)
        if not idx or not all(isinstance(i, int) and not isinstance(i, bool) for i in idx):
            raise ArgumentError("Columns", "indices", indices, "must be a non-empty list of ints")
        if min(idx) < 0 or len(set(idx)) != len(idx):
            raise ArgumentError("Columns", "indices", indices, "must be distinct and >= 0")
        self.register_buffer("indices", torch.tensor(idx, dtype=torch.long))
        self._largest = max(idx)  # a plain int: no device sync per forward
        self.register_load_state_dict_post_hook(Columns._loaded)

    @staticmethod
    def _loaded(module: Columns, incompatible_keys: object) -> None:
        module._largest = int(module.indices.max())

    def forward(self, x: Tensor) -> Tensor:
        largest = self._largest
        if x.shape[-1] <= largest:
            raise ValueError(
                f"Columns: index {largest} needs at least {largest + 1} features (dim -1), "
                f"got shape {tuple(x.shape)}"
            )
        return x.index_select(-1, self.indices)

    def extra_repr(self) -> str:
        return f"indices={self.indices.tolist()}"
