"""From the policy's continuous action to an environment's action.

The library's policies (``LinearPolicy``, ``RandomWalk``) give one float per environment
in ``[-1, 1]``. A Gymnasium environment takes its own actions: ``DiscreteActions`` cuts
``[-1, 1]`` into equal bins, one per listed discrete action (Pong: down / no-op / up), and
``BoxActions`` maps it affinely onto a one-dimensional ``Box``. ``default_action_map``
picks one from an action space.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor

from torch_sfa.errors import ArgumentError


class DiscreteActions:
    """``a`` in ``[-1, 1]`` -> ``actions[i]`` for the i-th of ``len(actions)`` equal bins.

    ``DiscreteActions((3, 0, 2))`` is ALE Pong's down / no-op / up: ``a < -1/3`` is LEFT
    (3, the paddle goes down), ``a > 1/3`` RIGHT (2, up), the middle third NOOP. A
    persistent random walk on ``a`` (``RandomWalk``) is then a random action held for
    several steps, and a linear policy's sign and size pick the move.

    Args:
        actions: the env's discrete action indices, from the bin of -1 to the bin of +1.

    Raises:
        torch_sfa.errors.ArgumentError: no actions, or one that is not an index >= 0.
    """

    def __init__(self, actions: Sequence[int]) -> None:
        values = tuple(actions)
        if not values or not all(isinstance(v, (int, np.integer)) and v >= 0 for v in values):
            raise ArgumentError(
                "DiscreteActions", "actions", actions, "must be action indices >= 0"
            )
        self.actions = tuple(int(v) for v in values)
        self._table = np.asarray(self.actions, dtype=np.int64)

    def __call__(self, action: Tensor) -> np.ndarray:
        n = len(self.actions)
        a = action.detach().to("cpu", torch.float64).clamp(-1.0, 1.0).numpy()
        idx = np.minimum(((a + 1.0) * 0.5 * n).astype(np.int64), n - 1)
        return self._table[idx]

    def check(self, space: Any, owner: str) -> None:
        """Refuse an action space these actions are not in."""
        n = getattr(space, "n", None)
        if n is None or max(self.actions) >= int(n):
            why = f"must be actions of the env's action space {space}"
            raise ArgumentError(owner, "actions", self.actions, why)

    def __repr__(self) -> str:
        return f"DiscreteActions({self.actions})"


class BoxActions:
    """``a`` in ``[-1, 1]`` -> ``low + (a + 1) / 2 * (high - low)`` for a Box of one value.

    Args:
        low: the action for ``a = -1``.
        high: the action for ``a = 1`` (finite, above ``low``).
        shape: the Box's shape (one value).
    """

    def __init__(self, low: float, high: float, shape: tuple[int, ...] = (1,)) -> None:
        if not (np.isfinite(low) and np.isfinite(high) and low < high):
            raise ArgumentError(
                "BoxActions", "low, high", (low, high), "must be finite, low < high"
            )
        if int(np.prod(shape)) != 1:
            raise ArgumentError("BoxActions", "shape", shape, "must hold one value")
        self.low, self.high, self.shape = float(low), float(high), tuple(shape)

    def __call__(self, action: Tensor) -> np.ndarray:
        a = action.detach().to("cpu", torch.float64).clamp(-1.0, 1.0).numpy()
        value = self.low + (a + 1.0) * 0.5 * (self.high - self.low)
        return value.astype(np.float32).reshape(-1, *self.shape)

    def check(self, space: Any, owner: str) -> None:
        """Refuse a space that is not a Box of this shape."""
        if getattr(space, "shape", None) != self.shape or not hasattr(space, "low"):
            raise ArgumentError(owner, "actions", self, f"must match the action space {space}")

    def __repr__(self) -> str:
        return f"BoxActions({self.low}, {self.high}, {self.shape})"


ActionMap = DiscreteActions | BoxActions


def default_action_map(space: Any, owner: str) -> ActionMap:
    """Bins over every action of a ``Discrete`` space in index order, or the affine map onto
    a one-value ``Box``; any other space needs an explicit map."""
    n = getattr(space, "n", None)
    if n is not None:
        return DiscreteActions(tuple(range(int(n))))
    shape = getattr(space, "shape", None)
    if shape is not None and hasattr(space, "low") and int(np.prod(shape)) == 1:
        return BoxActions(float(np.min(space.low)), float(np.max(space.high)), tuple(shape))
    why = f"cannot be driven by one value per env: pass actions=DiscreteActions(...) ({space})"
    raise ArgumentError(owner, "action_space", space, why)
