"""The batched vector-environment wrapper shared by Pong and cart-pole.

An environment is a params dataclass plus four pure functions (gymnax style):
``reset_state(params, n, generator, device, dtype)``, ``step_state(state, action,
params) -> (state, reward, terminated, truncated)``, ``render(state, params)`` and
``driving_force(state)``. ``VectorEnv`` adds the Gymnasium vector API around them:
the generator, same-step auto-reset, the ``active`` mask, the time frame and input
checks.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch
from torch import Tensor


def where_state(mask: Tensor, a: Any, b: Any) -> Any:
    """Field-wise ``torch.where(mask, a, b)`` for state dataclasses of ``(B,)`` tensors."""
    out = {}
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        m = mask.view(-1, *([1] * (x.dim() - 1)))
        out[f.name] = torch.where(m, x, y)
    return type(a)(**out)


def take_state(state: Any, idx: Tensor) -> Any:
    """The sub-batch ``idx`` of a state dataclass of ``(B,)`` tensors."""
    return type(state)(**{f.name: getattr(state, f.name)[idx] for f in dataclasses.fields(state)})


def put_state(state: Any, idx: Tensor, sub: Any) -> Any:
    """A copy of ``state`` with the rows ``idx`` replaced by the sub-batch ``sub``."""
    out = {}
    for f in dataclasses.fields(state):
        x = getattr(state, f.name).clone()
        x[idx] = getattr(sub, f.name)
        out[f.name] = x
    return type(state)(**out)


class VectorEnv:
    """Gymnasium-style batched environment; subclasses set the pure functions.

    ``reset(seed) -> (obs, info)`` and ``step(action, active=None) -> (obs, reward,
    terminated, truncated, info)``. Observations are frames in ``[0, 1]``:
    ``(B, H, W)``, or ``(B, 2, H, W)`` with ``time_frame=True`` (current frame first,
    then the previous one; the first frame of an episode is paired with itself, so no
    frame of the last episode leaks in). ``info["episode_starts"]`` ``(B,)`` marks the
    environments whose ``obs`` is the first frame of an episode.

    ``reuse_buffers=True`` renders into a ring of three preallocated frame buffers
    instead of fresh tensors (large fresh tensors cost page faults, about as much as
    the drawing): a returned ``obs`` then stays valid only for the next two steps, so
    copy it to keep it (``collect`` does).
    """

    name = "VectorEnv"
    driving_force_names: tuple[str, ...] = ()

    # pure functions, set by subclasses (staticmethod)
    _reset_state: Any
    _step_state: Any
    _render: Any
    _driving_force: Any

    def __init__(
        self,
        num_envs: int,
        params: Any,
        *,
        time_frame: bool = False,
        device: torch.device | str | None = None,
        seed: int | None = None,
        dtype: torch.dtype = torch.float32,
        reuse_buffers: bool = False,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"{self.name}: num_envs must be an integer >= 1, got {num_envs!r}")
        if dtype not in (torch.float16, torch.bfloat16, torch.float32, torch.float64):
            raise ValueError(f"{self.name}: dtype must be a floating dtype, got {dtype}")
        self.num_envs = num_envs
        self.params = params
        self.time_frame = bool(time_frame)
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.dtype = dtype
        self.generator = torch.Generator(device=self.device)
        self._seed = seed
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))
        self.reuse_buffers = bool(reuse_buffers)
        self._buffers: list[Tensor] = []
        self._next_buffer = 0
        self._state: Any = None
        self._frame: Tensor | None = None
        self._prev: Tensor | None = None

    # ----------------------------------------------------------------- properties
    @property
    def frame_shape(self) -> tuple[int, int]:
        raise NotImplementedError

    @property
    def observation_shape(self) -> tuple[int, ...]:
        h, w = self.frame_shape
        return (2, h, w) if self.time_frame else (h, w)

    @property
    def state(self) -> Any:
        """The current state dataclass of ``(B,)`` tensors."""
        self._require_reset()
        return self._state

    @property
    def driving_force(self) -> Tensor:
        """``(B, F)`` driving force of the current state (names in ``driving_force_names``)."""
        self._require_reset()
        return self._driving_force(self._state)

    def render(self) -> Tensor:
        """``(B, H, W)`` frame of the current state."""
        self._require_reset()
        return self._render(self._state, self.params)

    # -------------------------------------------------------------------- API
    @torch.no_grad()
    def reset(self, seed: int | None = None) -> tuple[Tensor, dict[str, Tensor]]:
        """Start a new episode in every environment; ``seed`` reseeds the generator."""
        if seed is not None:
            self.generator.manual_seed(int(seed))
        self._state = self._reset_state(
            self.params, self.num_envs, self.generator, self.device, self.dtype
        )
        self._frame = self._draw(self._state)
        self._prev = self._frame
        starts = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        return self._obs(), {"episode_starts": starts}

    @torch.no_grad()
    def step(
        self, action: Tensor, active: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Tensor]]:
        """Advance every (active) environment one step, auto-resetting finished ones.

        ``action``: ``(B,)`` floats, clamped to ``[-1, 1]``. ``active``: optional
        ``(B,)`` bool; inactive environments are frozen (state and frames unchanged,
        reward 0, terminated and truncated False, no reset). Where an episode ends, the
        returned ``obs`` is already the first frame of the next episode and
        ``info["episode_starts"]`` is True; ``reward``/``terminated``/``truncated``
        belong to the step that ended it.
        """
        self._require_reset()
        action = self._check_action(action)
        active = self._check_active(active)
        if active is not None and not bool(active.all()):
            return self._step_active(action, active)
        state, reward, terminated, truncated = self._step_state(self._state, action, self.params)
        done = terminated | truncated
        any_done = bool(done.any())
        if any_done:
            fresh = self._reset_state(
                self.params, self.num_envs, self.generator, self.device, self.dtype
            )
            state = where_state(done, fresh, state)
        self._state = state
        frame = self._draw(state)
        if self.time_frame:
            self._prev = (
                torch.where(done[:, None, None], frame, self._frame) if any_done else self._frame
            )
        self._frame = frame
        return self._obs(), reward, terminated, truncated, {"episode_starts": done}

    def _step_active(
        self, action: Tensor, active: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Tensor]]:
        """``step`` of the active environments only: the frozen ones cost nothing but a copy
        (a rollout whose episodes end at different times shrinks as they finish)."""
        idx = active.nonzero().squeeze(1)
        sub, r, te, tr = self._step_state(take_state(self._state, idx), action[idx], self.params)
        done = te | tr
        if bool(done.any()):
            fresh = self._reset_state(
                self.params, idx.numel(), self.generator, self.device, self.dtype
            )
            sub = where_state(done, fresh, sub)
        self._state = put_state(self._state, idx, sub)
        frame_sub = self._render(sub, self.params)
        if self.time_frame:
            prev = self._prev.clone()
            prev[idx] = torch.where(done[:, None, None], frame_sub, self._frame[idx])
            self._prev = prev
        frame = self._frame.clone()
        frame[idx] = frame_sub
        self._frame = frame
        reward = torch.zeros(self.num_envs, dtype=r.dtype, device=self.device)
        terminated = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        truncated = torch.zeros_like(terminated)
        reward[idx], terminated[idx], truncated[idx] = r, te, tr
        return (
            self._obs(),
            reward,
            terminated,
            truncated,
            {"episode_starts": terminated | truncated},
        )

    # ---------------------------------------------------------------- helpers
    def _draw(self, state: Any) -> Tensor:
        if not self.reuse_buffers:
            return self._render(state, self.params)
        if not self._buffers:
            shape = (self.num_envs, *self.frame_shape)
            opts = {"device": self.device, "dtype": self.dtype}
            self._buffers = [torch.empty(shape, **opts) for _ in range(3)]
        buf = self._buffers[self._next_buffer]
        self._next_buffer = (self._next_buffer + 1) % len(self._buffers)
        return self._render(state, self.params, out=buf)

    def _obs(self) -> Tensor:
        if self.time_frame:
            return torch.stack((self._frame, self._prev), dim=1)
        return self._frame

    def _require_reset(self) -> None:
        if self._state is None:
            raise RuntimeError(f"{self.name}: call reset() before step() or reading the state")

    def _check_action(self, action: Any) -> Tensor:
        b = self.num_envs
        action = torch.as_tensor(action, device=self.device)
        if action.dim() == 2 and action.shape[1] == 1:
            action = action[:, 0]
        if tuple(action.shape) != (b,):
            raise ValueError(
                f"{self.name}.step: action must have shape ({b},) (one float per env), "
                f"got {tuple(action.shape)}"
            )
        if not (action.is_floating_point() or action.dtype in (torch.int32, torch.int64)):
            raise ValueError(f"{self.name}.step: action must be numeric, got {action.dtype}")
        action = action.to(self.dtype)
        bad = ~torch.isfinite(action)
        if bool(bad.any()):
            idx = int(bad.nonzero()[0, 0])
            raise ValueError(
                f"{self.name}.step: action is not finite (NaN or inf) for env {idx}: "
                f"{action[idx].item()}"
            )
        return action

    def _check_active(self, active: Any) -> Tensor | None:
        if active is None:
            return None
        active = torch.as_tensor(active, device=self.device)
        if tuple(active.shape) != (self.num_envs,) or active.dtype != torch.bool:
            raise ValueError(
                f"{self.name}.step: active must be a bool tensor of shape ({self.num_envs},), "
                f"got {active.dtype} {tuple(active.shape)}"
            )
        return active

    def __repr__(self) -> str:
        return (
            f"{self.name}(num_envs={self.num_envs}, params={self.params}, "
            f"time_frame={self.time_frame}, device={self.device})"
        )
