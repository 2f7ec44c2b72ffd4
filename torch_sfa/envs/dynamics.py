"""What a task is: its params type plus pure functions on a batched state (gymnax style).

A state is a dataclass of ``(B, ...)`` tensors, one row per environment. ``VectorEnv``
(``base.py``) drives any ``Dynamics``: it owns the generator, the auto-reset, the
``active`` mask and the time frame, so a task only says how one step goes.

``Dynamics`` is a frozen dataclass of functions rather than a ``typing.Protocol`` of
methods: a task is then a value built from its module's public pure functions (``PONG``
in ``pong.py``), with no class to subclass and nothing private to reach into; it is
hashable and compared by identity of its functions; a new task (or a test's toy task)
is one constructor call; and ``make_params`` can check a task's params in one place.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from torch_sfa.errors import ArgumentError

Reset = Callable[[Any, int, torch.Generator, torch.device, torch.dtype], Any]
Step = Callable[[Any, Tensor, Any], tuple[Any, Tensor, Tensor, Tensor]]


@dataclass(frozen=True)
class Dynamics:
    """One task's params type and pure functions; ``B`` environments at once.

    - ``reset(params, n, generator, device, dtype) -> state``: ``n`` fresh episodes.
    - ``step(state, action, params) -> (state, reward, terminated, truncated)``:
      ``action`` ``(B,)`` floats, the rest ``(B,)``; no reset (the env does that).
    - ``render(state, params, out=None) -> (B, H, W)`` frames in ``[0, 1]``; ``out``, if
      given, is a ``(B, H, W)`` buffer to fill and return.
    - ``driving_force(state) -> (B, F)``, columns named by ``driving_force_names``.
    - ``frame_shape(params) -> (H, W)``.

    ``name`` is the display name used in messages (``"Pong"``); the registry's task name
    (``"pong"``) is its key in ``registry.TASKS``.
    """

    name: str
    params_type: type
    reset: Reset
    step: Step
    render: Callable[..., Tensor]
    driving_force: Callable[[Any], Tensor]
    frame_shape: Callable[[Any], tuple[int, int]]
    driving_force_names: tuple[str, ...]

    def __post_init__(self) -> None:
        if not (isinstance(self.params_type, type) and dataclasses.is_dataclass(self.params_type)):
            raise TypeError(f"Dynamics {self.name!r}: params_type must be a dataclass type")
        fns = ("reset", "step", "render", "driving_force", "frame_shape")
        for fn in fns:
            if not callable(getattr(self, fn)):
                raise TypeError(f"Dynamics {self.name!r}: {fn} must be callable")
        object.__setattr__(self, "driving_force_names", tuple(self.driving_force_names))

    def make_params(self, params: Any = None, **fields: Any) -> Any:
        """``params`` itself, or a ``params_type(**fields)``; not both, so none is ignored.

        Raises ``ArgumentError`` naming the field: a keyword given together with
        ``params``, a keyword that is not a field, or a ``params`` of the wrong type.
        """
        return check_params(self.name, self.params_type, params, fields)


def check_params(owner: str, params_type: type, params: Any, fields: dict[str, Any]) -> Any:
    """``make_params`` of a task (``Dynamics`` or ``GymTask``) named ``owner``."""
    kind = params_type.__name__
    if params is not None:
        if not isinstance(params, params_type):
            raise ArgumentError(owner, "params", params, f"must be a {kind}")
        if fields:
            key = next(iter(fields))
            why = f"conflicts with params= (set {kind} fields in params or as keywords)"
            raise ArgumentError(owner, key, fields[key], why)
        return params
    known = [f.name for f in dataclasses.fields(params_type)]
    for key, value in fields.items():
        if key not in known:
            why = f"is not a {kind} field (fields: {', '.join(known)})"
            raise ArgumentError(owner, key, value, why)
    return params_type(**fields)


def where_state(mask: Tensor, a: Any, b: Any) -> Any:
    """Field-wise ``torch.where(mask, a, b)`` for state dataclasses of ``(B, ...)`` tensors."""
    out = {}
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        m = mask.view(-1, *([1] * (x.dim() - 1)))
        out[f.name] = torch.where(m, x, y)
    return type(a)(**out)


def take_state(state: Any, idx: Tensor) -> Any:
    """The sub-batch ``idx`` of a state dataclass."""
    return type(state)(**{f.name: getattr(state, f.name)[idx] for f in dataclasses.fields(state)})


def put_state(state: Any, idx: Tensor, sub: Any) -> Any:
    """A copy of ``state`` with the rows ``idx`` replaced by the sub-batch ``sub``."""
    out = {}
    for f in dataclasses.fields(state):
        x = getattr(state, f.name).clone()
        x[idx] = getattr(sub, f.name)
        out[f.name] = x
    return type(state)(**out)


def cat_state(a: Any, b: Any) -> Any:
    """The rows of state ``a`` followed by those of ``b`` (one batch, e.g. for one render)."""
    return type(a)(
        **{
            f.name: torch.cat((getattr(a, f.name), getattr(b, f.name)))
            for f in dataclasses.fields(a)
        }
    )


def batch_size(state: Any) -> int:
    """The batch size ``B`` of a state dataclass (its first field's leading dim)."""
    return int(getattr(state, dataclasses.fields(state)[0].name).shape[0])
