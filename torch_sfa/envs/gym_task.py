"""``GymTask``: a registry task backed by a Gymnasium environment (``task=ale_pong``).

The synthetic tasks are a ``Dynamics`` (pure torch functions that ``VectorEnv`` drives);
a Gymnasium env is a stateful object in its own library, so its registry entry says how
to build a ``GymnasiumEnv`` from the task's params instead. Both carry what the config
and the experiment read: ``params_type`` (the config schema is generated from it),
``frame_shape(params)``, ``driving_force_names`` and ``make_params``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .dynamics import check_params


@dataclass(frozen=True)
class GymTask:
    """One Gymnasium-backed task: ``make(params, num_envs, **options) -> GymnasiumEnv``
    (options: the ``VectorEnv`` keywords ``time_frame``, ``device``, ``seed``, ``dtype``,
    ``reuse_buffers``, ``final_obs``), ``frame_shape(params) -> (H, W)``, and
    ``missing() -> str | None``: why it cannot run here (an optional extra not
    installed), checked before any long work."""

    name: str
    params_type: type
    make: Callable[..., Any]
    frame_shape: Callable[[Any], tuple[int, int]]
    driving_force_names: tuple[str, ...]
    missing: Callable[[], str | None]
    #: the task's ``AimedWalk`` (same keywords: walk, aim_prob, aim_spread, seed), if any
    aimed_walk: Callable[..., Any] | None = None

    def __post_init__(self) -> None:
        if not dataclasses.is_dataclass(self.params_type):
            raise TypeError(f"GymTask {self.name!r}: params_type must be a dataclass type")
        object.__setattr__(self, "driving_force_names", tuple(self.driving_force_names))

    def make_params(self, params: Any = None, **fields: Any) -> Any:
        """As ``Dynamics.make_params``."""
        return check_params(self.name, self.params_type, params, fields)
