"""``VectorEnv``: the Gymnasium-style batched environment that drives any ``Dynamics``.

A task is a ``Dynamics`` (``dynamics.py``: params type plus pure functions, gymnax
style); ``VectorEnv`` adds what every task shares: the generator, same-step auto-reset,
the ``active`` mask, the time frame, the frame-buffer ring and the input checks. There is
one env class; ``Pong(...)`` and ``CartPole(...)`` are constructors returning one.
"""

from __future__ import annotations

import inspect
from typing import Any

import torch
from torch import Tensor

from torch_sfa.seeding import seeded_generator

from .checks import (
    HALF_DTYPES,
    check_action,
    check_active,
    check_dtype,
    check_int,
    check_start_groups,
)
from .dynamics import Dynamics, batch_size, cat_state, put_state, take_state, where_state


class VectorEnv:
    """``num_envs`` environments of one task, stepped together.

    ``reset(seed) -> (obs, info)`` and ``step(action, active=None) -> (obs, reward,
    terminated, truncated, info)``. Observations are frames in ``[0, 1]``:
    ``(B, H, W)``, or ``(B, 2, H, W)`` with ``time_frame=True`` (current frame first,
    then the previous one; the first frame of an episode is paired with itself, so no
    frame of the last episode leaks in). ``info["episode_starts"]`` ``(B,)`` marks the
    environments whose ``obs`` is the first frame of an episode. On a step where an
    episode ended, ``info`` also holds ``"final_obs"`` ``(B, *observation_shape)``, the
    observation the ended episode's last step produced (Gymnasium 1.x's same-step autoreset
    name; rows where ``episode_starts`` is False repeat ``obs``), ``"_final_obs"`` (the
    ``episode_starts`` mask, Gymnasium's spelling) and ``"final_driving_force"`` ``(B, F)``
    likewise; on other steps these keys are absent (nothing is rendered or copied). The
    final frames are drawn in the same render call as the new ones, but the entries still
    cost a few small copies per step where an episode ended; ``final_obs=False`` skips them
    (``collect``, which never reads them, switches them off while it runs).

    ``dtype`` is the observations' dtype. float16 and bfloat16 envs simulate and render
    in float32 (``compute_dtype``) and cast each frame: half precision would wreck the
    anti-aliasing (NaN, negative pixels) and the physics; their state, actions, rewards
    and driving force stay float32.

    ``params=None`` means the defaults of ``dynamics.params_type``. ``seed=None`` draws
    fresh entropy. ``reuse_buffers=True`` renders into a ring of three preallocated frame
    buffers instead of fresh tensors (large fresh tensors cost page faults, about as much
    as the drawing): a returned ``obs`` then stays valid only for the next two steps, so
    copy it to keep it (``collect`` does).

    Args:
        dynamics: the task (`Dynamics`, e.g. ``PONG``).
        params: an instance of ``dynamics.params_type``, or None for its defaults.
        num_envs: B, the number of environments.
        time_frame: observe the current and the previous frame, ``(B, 2, H, W)``.
        device: where the state and the frames live (default CPU).
        seed: seed of the env's generator (episode starts, ball directions, ...).
        dtype: the observations' dtype (float32, float64, float16 or bfloat16).
        reuse_buffers: render into a ring of three frame buffers (see above).
        final_obs: put ``final_obs`` / ``final_driving_force`` into ``info``.

    Raises:
        torch_sfa.errors.ArgumentError: a bad option (``num_envs``, ``dtype``, ...), naming
            it.
        TypeError: ``dynamics`` is not a `Dynamics`.

    Examples:
        ```python
        import torch
        from torch_sfa.envs import Pong

        env = Pong(4, image_size=10, seed=0)  # a VectorEnv of the PONG dynamics
        obs, info = env.reset()
        assert obs.shape == (4, 10, 10) and bool(info["episode_starts"].all())
        obs, reward, terminated, truncated, info = env.step(torch.zeros(4))
        assert env.driving_force.shape == (4, 5)  # ball_x, ball_y, dir_x, dir_y, paddle_y
        ```
    """

    def __init__(
        self,
        dynamics: Dynamics,
        params: Any,
        num_envs: int,
        *,
        time_frame: bool = False,
        device: torch.device | str | None = None,
        seed: int | None = None,
        dtype: torch.dtype = torch.float32,
        reuse_buffers: bool = False,
        final_obs: bool = True,
    ) -> None:
        if not isinstance(dynamics, Dynamics):
            raise TypeError(f"VectorEnv: dynamics must be a Dynamics, got {type(dynamics)}")
        self.dynamics = dynamics
        self.params = dynamics.make_params(params)
        self.num_envs = check_int(self.name, "num_envs", num_envs, 1)
        self.dtype = check_dtype(self.name, dtype)
        self.compute_dtype = torch.float32 if dtype in HALF_DTYPES else dtype
        self.time_frame = bool(time_frame)
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.generator = seeded_generator(seed, self.device)
        self.reuse_buffers = bool(reuse_buffers)
        self.final_obs = bool(final_obs)
        self._buffers: list[Tensor] = []
        self._next_buffer = 0
        self._state: Any = None
        self._frame: Tensor | None = None
        self._prev: Tensor | None = None

    @classmethod
    def build(
        cls, dynamics: Dynamics, num_envs: int, params: Any = None, **kwargs: Any
    ) -> VectorEnv:
        """A ``VectorEnv`` from keywords: its own options (``time_frame``, ``device``, ``seed``,
        ``dtype``, ``reuse_buffers``, ``final_obs``) by name, every other keyword a params field
        (``image_size=20``), which ``params=`` excludes (``Dynamics.make_params``)."""
        options = {k: kwargs.pop(k) for k in ENV_OPTIONS if k in kwargs}
        return cls(dynamics, dynamics.make_params(params, **kwargs), num_envs, **options)

    # ----------------------------------------------------------------- properties
    @property
    def name(self) -> str:
        """The task's display name (``"Pong"``), used in messages."""
        return self.dynamics.name

    @property
    def driving_force_names(self) -> tuple[str, ...]:
        return self.dynamics.driving_force_names

    @property
    def frame_shape(self) -> tuple[int, int]:
        """``(H, W)`` of one rendered frame."""
        return self.dynamics.frame_shape(self.params)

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
        return self.dynamics.driving_force(self._state)

    def render(self) -> Tensor:
        """``(B, H, W)`` frame of the current state."""
        self._require_reset()
        return self.dynamics.render(self._state, self.params).to(self.dtype)

    # -------------------------------------------------------------------- API
    @torch.no_grad()
    def reset(
        self, seed: int | None = None, *, start_groups: Tensor | None = None
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Start a new episode in every environment; ``seed`` reseeds the generator.

        ``start_groups``: optional ``(B,)`` int64 group ids in ``[0, G)``; the envs of a
        group start from one state (G fresh states are drawn, one per group), so policies
        played in one group face the same start (common random numbers)."""
        if seed is not None:
            self.generator.manual_seed(int(seed))
        if start_groups is None:
            self._state = self._fresh(self.num_envs)
        else:
            groups = check_start_groups(f"{self.name}.reset", start_groups, self.num_envs)
            self._state = take_state(self._fresh(int(groups.max()) + 1), groups.to(self.device))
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

        Returns:
            ``(obs, reward, terminated, truncated, info)``: obs ``(B, *observation_shape)``,
            reward ``(B,)``, terminated and truncated ``(B,)`` bool, and ``info`` with
            ``episode_starts`` (and ``final_obs``, ``_final_obs``,
            ``final_driving_force`` on a step where an episode ended).

        Raises:
            RuntimeError: before the first ``reset``.
            torch_sfa.errors.ArgumentError: an action or mask of the wrong shape or dtype.
        """
        self._require_reset()
        owner = f"{self.name}.step"
        action = check_action(owner, action, self.num_envs, self.device, self.compute_dtype)
        active = check_active(owner, active, self.num_envs, self.device)
        if active is not None and not bool(active.all()):
            return self._step_active(action, active)
        state, reward, terminated, truncated = self.dynamics.step(self._state, action, self.params)
        done = terminated | truncated
        any_done = bool(done.any())
        state, frame, ended = self._restart_and_render(state, done, any_done, self._draw)
        if ended is not None:
            if self.reuse_buffers:
                frame = self._next_buffer_view().copy_(frame)
            ended = (*ended, self._frame[ended[0]])  # their frames before this step
        self._state = state
        if self.time_frame:
            self._prev = (
                torch.where(done[:, None, None], frame, self._frame) if any_done else self._frame
            )
        self._frame = frame
        obs, info = self._obs(), {"episode_starts": done}
        if ended is not None:
            info.update(self._finals(obs, done, *ended))
        return obs, reward, terminated, truncated, info

    def _step_active(
        self, action: Tensor, active: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Tensor]]:
        """``step`` of the active environments only: the frozen ones cost nothing but a copy
        (a rollout whose episodes end at different times shrinks as they finish)."""
        idx = active.nonzero().squeeze(1)
        if idx.numel() == 0:  # nothing moves
            reward = torch.zeros(self.num_envs, dtype=self.compute_dtype, device=self.device)
            stopped = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            return self._obs(), reward, stopped, stopped.clone(), {"episode_starts": stopped}
        sub, r, te, tr = self.dynamics.step(take_state(self._state, idx), action[idx], self.params)
        done = te | tr

        def render(state: Any) -> Tensor:
            return self.dynamics.render(state, self.params).to(self.dtype)

        sub, frame_sub, ended = self._restart_and_render(sub, done, bool(done.any()), render)
        if ended is not None:  # rows of the sub-batch -> rows of the batch
            rows = idx[ended[0]]
            ended = (rows, *ended[1:], self._frame[rows])  # their frames before this step
        self._state = put_state(self._state, idx, sub)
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
        obs, starts = self._obs(), terminated | truncated
        info = {"episode_starts": starts}
        if ended is not None:
            info.update(self._finals(obs, starts, *ended))
        return obs, reward, terminated, truncated, info

    def _restart_and_render(
        self, state: Any, done: Tensor, any_done: bool, draw: Any
    ) -> tuple[Any, Tensor, tuple[Tensor, Any, Tensor] | None]:
        """Restart the episodes that ended (the rows of ``done``) and ``draw`` the frames.

        With ``final_obs`` the ended episodes' final states are drawn in the same render
        call; returns ``(state, frames, ended)``, ``ended`` being ``(rows, final states,
        their frames)`` or None when no episode ended or ``final_obs`` is off.
        """
        if not any_done:
            return state, draw(state), None
        if not self.final_obs:
            state = where_state(done, self._fresh(done.shape[0]), state)
            return state, draw(state), None
        rows = done.nonzero().squeeze(1)
        last = take_state(state, rows)  # the ended episodes' final state, before the reset
        state = where_state(done, self._fresh(done.shape[0]), state)
        frame, last_frame = self._render_with(state, last)
        return state, frame, (rows, last, last_frame)

    def _render_with(self, state: Any, last: Any) -> tuple[Tensor, Tensor]:
        """Frames of ``state`` and of the ended episodes' ``last`` states, in ``dtype``, drawn
        in one render call (the final frames then cost a few rows, not a second render)."""
        frames = self.dynamics.render(cat_state(state, last), self.params).to(self.dtype)
        n = frames.shape[0] - batch_size(last)
        return frames[:n], frames[n:]

    def _finals(
        self, obs: Tensor, done: Tensor, idx: Tensor, ended: Any, frame: Tensor, prev: Tensor
    ) -> dict[str, Tensor]:
        """The ``info`` entries of a step where the episodes in rows ``idx`` ended: their last
        observation (``ended``: their state before the reset, ``frame`` its frame; ``prev``:
        their frame before the step) and driving force; the other rows repeat ``obs`` and
        the driving force."""
        final_obs = obs.clone()
        final_obs[idx] = torch.stack((frame, prev), dim=1) if self.time_frame else frame
        force = self.dynamics.driving_force(self._state).clone()
        force[idx] = self.dynamics.driving_force(ended).to(force.dtype)
        return {"final_obs": final_obs, "_final_obs": done, "final_driving_force": force}

    # ---------------------------------------------------------------- helpers
    def _fresh(self, n: int) -> Any:
        return self.dynamics.reset(self.params, n, self.generator, self.device, self.compute_dtype)

    def _draw(self, state: Any) -> Tensor:
        if not self.reuse_buffers:
            return self.dynamics.render(state, self.params).to(self.dtype)
        buf = self._next_buffer_view()
        if self.compute_dtype != self.dtype:
            return buf.copy_(self.dynamics.render(state, self.params))
        return self.dynamics.render(state, self.params, out=buf)

    def _next_buffer_view(self) -> Tensor:
        """The next ``(B, H, W)`` buffer of the ring (``reuse_buffers``)."""
        if not self._buffers:
            shape = (self.num_envs, *self.frame_shape)
            opts = {"device": self.device, "dtype": self.dtype}
            self._buffers = [torch.empty(shape, **opts) for _ in range(3)]
        buf = self._buffers[self._next_buffer]
        self._next_buffer = (self._next_buffer + 1) % len(self._buffers)
        return buf

    def _obs(self) -> Tensor:
        if self.time_frame:
            return torch.stack((self._frame, self._prev), dim=1)
        return self._frame

    def _require_reset(self) -> None:
        if self._state is None:
            raise RuntimeError(f"{self.name}: call reset() before step() or reading the state")

    def __repr__(self) -> str:
        return (
            f"VectorEnv({self.name}, params={self.params}, num_envs={self.num_envs}, "
            f"time_frame={self.time_frame}, device={self.device})"
        )


#: The keywords of ``VectorEnv`` that are not params fields (``VectorEnv.build`` splits on them).
ENV_OPTIONS = tuple(
    p.name
    for p in inspect.signature(VectorEnv.__init__).parameters.values()
    if p.kind is p.KEYWORD_ONLY
)
