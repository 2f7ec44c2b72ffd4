"""The task registry: the one list of tasks, by the name a config uses (``task.name``).

``TASKS`` maps a task name to its ``Dynamics`` (which carries its params type);
``make_env`` builds a ``VectorEnv`` of a named task or of any ``Dynamics``. A new task is
one module with its pure functions and ``Dynamics`` plus one entry here.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from torch_sfa.errors import ArgumentError

from .base import VectorEnv
from .cartpole import CARTPOLE
from .dynamics import Dynamics
from .pong import PONG

TASKS: Mapping[str, Dynamics] = MappingProxyType({"pong": PONG, "cartpole": CARTPOLE})


def task_names() -> tuple[str, ...]:
    """The registered task names, sorted."""
    return tuple(sorted(TASKS))


def get_dynamics(task: str | Dynamics) -> Dynamics:
    """The ``Dynamics`` of a task name, or ``task`` itself when it is one.

    An unknown name raises ``ArgumentError("make_env", "task", name, ...)`` listing the
    known names.
    """
    if isinstance(task, Dynamics):
        return task
    if isinstance(task, str) and task in TASKS:
        return TASKS[task]
    why = f"is not a known task (known: {', '.join(task_names())})"
    raise ArgumentError("make_env", "task", task, why)


def make_env(task: str | Dynamics, num_envs: int, params: Any = None, **kwargs: Any) -> VectorEnv:
    """``num_envs`` environments of ``task`` (a name in ``TASKS`` or a ``Dynamics``).

    ``params``: an instance of the task's params type, or None for one built from the
    params-field keywords (the rest default); the ``VectorEnv`` options (``time_frame``,
    ``device``, ``seed``, ``dtype``, ``reuse_buffers``, ``final_obs``) go by keyword. Bad
    values raise ``ArgumentError`` naming the field (``image_size``) or option (``num_envs``).
    ``make_env("pong", 8, image_size=20, seed=0)`` equals ``Pong(8, 20, seed=0)``.
    """
    return VectorEnv.build(get_dynamics(task), num_envs, params, **kwargs)
