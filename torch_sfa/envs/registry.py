"""The task registry: the one list of tasks, by the name a config uses (``task.name``).

``TASKS`` maps a task name to its ``Dynamics`` (a synthetic task: pure torch functions) or
``GymTask`` (a Gymnasium env, e.g. ALE Pong); both carry their params type, frame shape and
driving-force names. ``make_env`` builds the vector env of a named task: a ``VectorEnv``
of a ``Dynamics``, a ``GymnasiumEnv`` of a ``GymTask``. A new task is one module with its
``Dynamics`` (or ``GymTask``) plus one entry here.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from torch_sfa.errors import ArgumentError

from .ale_pong import ALE_PONG
from .base import ENV_OPTIONS, VectorEnv
from .cartpole import CARTPOLE
from .dynamics import Dynamics
from .gym_task import GymTask
from .pong import PONG

Task = Dynamics | GymTask
TASKS: Mapping[str, Task] = MappingProxyType(
    {"pong": PONG, "cartpole": CARTPOLE, "ale_pong": ALE_PONG}
)


def task_names() -> tuple[str, ...]:
    """The registered task names, sorted."""
    return tuple(sorted(TASKS))


def get_dynamics(task: str | Task) -> Task:
    """The ``Dynamics`` (or ``GymTask``) of a task name, or ``task`` itself when it is one.

    An unknown name raises ``ArgumentError("make_env", "task", name, ...)`` listing the
    known names.
    """
    if isinstance(task, (Dynamics, GymTask)):
        return task
    if isinstance(task, str) and task in TASKS:
        return TASKS[task]
    why = f"is not a known task (known: {', '.join(task_names())})"
    raise ArgumentError("make_env", "task", task, why)


def make_env(task: str | Task, num_envs: int, params: Any = None, **kwargs: Any) -> Any:
    """``num_envs`` environments of ``task`` (a name in ``TASKS``, a ``Dynamics`` or a
    ``GymTask``).

    ``params``: an instance of the task's params type, or None for one built from the
    params-field keywords (the rest default); the ``VectorEnv`` options (``time_frame``,
    ``device``, ``seed``, ``dtype``, ``reuse_buffers``, ``final_obs``) go by keyword. Bad
    values raise ``ArgumentError`` naming the field (``image_size``) or option (``num_envs``).
    ``make_env("pong", 8, image_size=20, seed=0)`` equals ``Pong(8, 20, seed=0)``.

    Args:
        task: ``"pong"``, ``"cartpole"``, ``"ale_pong"`` (`task_names`), a `Dynamics` or a
            `GymTask`.
        num_envs: B.
        params: the task's params dataclass instance, or None.
        **kwargs: params fields and env options.

    Returns:
        A `VectorEnv` (a `Dynamics` task) or a `GymnasiumEnv` (a `GymTask`).

    Raises:
        torch_sfa.errors.ArgumentError: an unknown task name, or a bad field or option.
    """
    found = get_dynamics(task)
    if isinstance(found, Dynamics):
        return VectorEnv.build(found, num_envs, params, **kwargs)
    options = {k: kwargs.pop(k) for k in ENV_OPTIONS if k in kwargs}
    return found.make(found.make_params(params, **kwargs), num_envs, **options)
