"""Argument checks shared by the env params, the walks and ``VectorEnv``.

Each raises ``torch_sfa.errors.ArgumentError(owner, name, value, why)`` for one bad
argument, so a caller (the experiment layer) maps ``err.name`` to its config key
without reading the message. Floats must be finite: ``inf`` and ``nan`` never pass.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import Tensor

from torch_sfa.errors import ArgumentError

FLOAT_DTYPES = (torch.float16, torch.bfloat16, torch.float32, torch.float64)
#: observation dtypes simulated and rendered in float32, then cast (see ``VectorEnv``)
HALF_DTYPES = (torch.float16, torch.bfloat16)


def check_int(owner: str, name: str, value: Any, minimum: int) -> int:
    """``value`` if it is an integer (not a bool) ``>= minimum``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ArgumentError(owner, name, value, f"must be an integer >= {minimum}")
    return value


def check_number(
    owner: str, name: str, value: Any, *, positive: bool = False, maximum: float | None = None
) -> float:
    """``value`` if it is a finite real number ``>= 0`` (``> 0`` if ``positive``), at most
    ``maximum`` when given."""
    if maximum is None:
        why = "must be a finite number " + ("> 0" if positive else ">= 0")
    else:
        why = f"must be a finite number in {'(' if positive else '['}0, {maximum:g}]"
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not number or not math.isfinite(value):
        raise ArgumentError(owner, name, value, why)
    if value < 0 or (positive and value == 0) or (maximum is not None and value > maximum):
        raise ArgumentError(owner, name, value, why)
    return value


def check_dtype(owner: str, dtype: Any) -> torch.dtype:
    """``dtype`` if it is a floating torch dtype the renderers support."""
    if dtype not in FLOAT_DTYPES:
        raise ArgumentError(owner, "dtype", dtype, "must be a floating torch dtype")
    return dtype


def check_action(
    owner: str, action: Any, num_envs: int, device: torch.device, dtype: torch.dtype
) -> Tensor:
    """``(B,)`` finite actions in ``dtype`` from a ``(B,)`` or ``(B, 1)`` numeric input."""
    action = torch.as_tensor(action, device=device)
    if action.dim() == 2 and action.shape[1] == 1:
        action = action[:, 0]
    if tuple(action.shape) != (num_envs,):
        why = f"must have shape ({num_envs},) (one float per env)"
        raise ArgumentError(owner, "action", tuple(action.shape), why)
    if not (action.is_floating_point() or action.dtype in (torch.int32, torch.int64)):
        raise ArgumentError(owner, "action", action.dtype, "must be numeric")
    action = action.to(dtype)
    bad = ~torch.isfinite(action)
    if bool(bad.any()):
        idx = int(bad.nonzero()[0, 0])
        why = f"is not finite (NaN or inf) for env {idx}"
        raise ArgumentError(owner, "action", action[idx].item(), why)
    return action


def check_active(owner: str, active: Any, num_envs: int, device: torch.device) -> Tensor | None:
    """``None`` or a ``(B,)`` bool mask on ``device``."""
    if active is None:
        return None
    active = torch.as_tensor(active, device=device)
    if tuple(active.shape) != (num_envs,) or active.dtype != torch.bool:
        why = f"must be a bool tensor of shape ({num_envs},)"
        raise ArgumentError(owner, "active", f"{active.dtype} {tuple(active.shape)}", why)
    return active


def check_start_groups(owner: str, groups: Any, num_envs: int) -> Tensor:
    """A ``(B,)`` int32 / int64 tensor of start-group ids in ``[0, B)``, returned as int64."""
    groups = torch.as_tensor(groups)
    if tuple(groups.shape) != (num_envs,) or groups.dtype not in (torch.int32, torch.int64):
        why = f"must be an int64 (or int32) tensor of shape ({num_envs},)"
        raise ArgumentError(owner, "start_groups", f"{groups.dtype} {tuple(groups.shape)}", why)
    if num_envs and (int(groups.min()) < 0 or int(groups.max()) >= num_envs):
        why = f"must hold group ids in [0, {num_envs})"
        raise ArgumentError(owner, "start_groups", groups.tolist(), why)
    return groups.long()


def check_dynamics(owner: str, env: Any, dynamics: Any, does: str) -> None:
    """Refuse an env that does not run ``dynamics`` (a walk that reads one task's state):
    a TypeError "owner: does (env.dynamics is NAME), got <the env's task>"."""
    found = getattr(env, "dynamics", None)
    if found is not dynamics:
        got = getattr(found, "name", type(env).__name__)
        raise TypeError(f"{owner}: {does} (env.dynamics is {dynamics.name.upper()}), got {got}")
