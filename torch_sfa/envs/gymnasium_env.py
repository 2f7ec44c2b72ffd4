"""``GymnasiumEnv``: any Gymnasium environment with image observations behind the library's
vector-env API, so ``collect``, the random walk, ``rollout`` and the experiment run on it
unchanged.

Conventions (the same as ``VectorEnv``): observations are frames in ``[0, 1]``, ``(B, H, W)``
grayscale (``(B, H, W, C)`` with ``grayscale=False``; ``(B, 2, H, W)`` with
``time_frame=True``: the current frame, then the previous one, an episode's first frame
paired with itself); actions are one float per env in ``[-1, 1]``, mapped to the env's
actions by an action map (``action_maps.py``); an episode that ends restarts in the same
step (Gymnasium's ``AutoresetMode.SAME_STEP``), ``info["episode_starts"]`` marks the new
first frames, and ``final_obs`` / ``final_driving_force`` hold the ended episodes' last ones.

The pipeline, per env in Gymnasium wrappers (so it runs wherever the env runs, in this
process or in the workers of ``vectorization="async"``): frame skip (max-pooling the last
two frames, ``gymnasium.wrappers.MaxAndSkipObservation``, with ``max_pool``), the step
limit (``TimeLimit``, in agent steps), the driving force (a user function of the env,
recorded into ``info``); then on the whole batch in torch: to float in ``[0, 1]`` (uint8 /
255, a float Box by its bounds), grayscale (ITU-R 601 luma, as torchvision and ALE),
``crop`` ``(top, left, height, width)`` (torchvision's order), ``resize`` with
antialiasing: ``resize_mode="bilinear"`` (torchvision's and Pillow's antialiased bilinear)
or ``"area"`` (pixel-area averages, OpenCV's ``INTER_AREA`` as in Gymnasium's
``AtariPreprocessing``; block means for integer factors, and cheaper) or ``"max"`` (the
brightest pixel of each block, ``adaptive_max_pool2d``: a small bright object, such as
Pong's ball, keeps its full contrast instead of being averaged into the background).

``active``: Gymnasium vector envs step every env, so an inactive env is still stepped
(with its mapped action) underneath, and its outputs are held: same frame and driving
force, reward 0, never done. Frozen as seen from the caller, which is what ``rollout``
needs (a finished episode drops out).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from torch_sfa.errors import ArgumentError
from torch_sfa.layers.arguments import check_choice

from .action_maps import ActionMap, default_action_map
from .checks import HALF_DTYPES, check_action, check_active, check_dtype, check_int
from .checks import check_start_groups as check_groups

#: ITU-R BT.601 luma weights (torchvision's ``rgb_to_grayscale``, ALE's grayscale)
LUMA = (0.299, 0.587, 0.114)
RESIZE_MODES = ("bilinear", "area", "max")
VECTORIZATIONS = ("sync", "async")
EXTRA = 'pip install -e ".[atari]" (gymnasium, ale-py)'


def require_gymnasium() -> Any:
    """The ``gymnasium`` module, or an ImportError naming the optional extra."""
    try:
        import gymnasium
    except ImportError as err:  # the optional extra is not installed
        raise ImportError(f"GymnasiumEnv needs gymnasium: {EXTRA}") from err
    return gymnasium


def _make_one(*args: Any) -> Any:
    """One wrapped env (`gym_wrappers.make_wrapped`), imported where it runs (module level, so
    ``AsyncVectorEnv`` can pickle the factory)."""
    require_gymnasium()
    from .gym_wrappers import make_wrapped

    return make_wrapped(*args)


class GymnasiumEnv:
    """``num_envs`` copies of a Gymnasium env (an id for ``gymnasium.make``, or a factory
    called with ``env_kwargs``), stepped as one vector env; see the module docstring.

    It has the API of `VectorEnv` (``reset``, ``step(action, active)``,
    ``driving_force``, ``observation_shape``, ...) plus ``close()``; observations are
    ``(B, H, W)`` floats in [0, 1] (``(B, H, W, 3)`` with ``grayscale=False``). Needs the
    ``atari`` extra (Gymnasium; ``ale-py`` for the ALE ids).

    Args:
        env: a Gymnasium id (``"ALE/Pong-v5"``) or a factory returning one env.
        num_envs: B.
        env_kwargs: keywords for ``gymnasium.make`` or the factory.
        wrappers: Gymnasium wrappers applied first, in order (e.g.
            ``AddRenderObservation`` for an env whose images are its render).
        driving_force: ``driving_force(env.unwrapped) -> F floats``: the state a slow
            feature should find (ALE: from the console's RAM, ``ale_pong.py``).
        driving_force_names: the F names (only with ``driving_force``).
        actions: a `DiscreteActions` / `BoxActions` (None: ``default_action_map``).
        grayscale: convert colour frames by ITU-R 601 luma.
        crop: ``(top, left, height, width)`` in the env's pixels, before the resize.
        resize: ``(height, width)`` of the frames (how: ``resize_mode``).
        resize_mode: ``"bilinear"`` (antialiased, as torchvision and Pillow), ``"area"``
            (pixel-area averages, OpenCV's ``INTER_AREA``) or ``"max"`` (block maxima).
        frame_skip: env steps per agent step.
        max_pool: the frame is the max of the last two of the skipped steps (with
            ``frame_skip``: the standard Atari preprocessing; set the env's own frame skip
            to 1 then). Sticky actions are the env's (ALE: ``repeat_action_probability``).
        max_steps: agent steps per episode (truncation); None: the env's own limit.
        vectorization: ``"sync"`` (``SyncVectorEnv``, one process) or ``"async"`` (worker
            processes: then the factory and ``driving_force`` must be picklable).
        name: the display name in messages (default: the id).
        time_frame: as `VectorEnv`.
        device: where the frames go.
        seed: the first ``reset()`` seeds env i with ``seed + i`` (Gymnasium's rule);
            ``reset(seed)`` reseeds.
        dtype: the observations' dtype (half precision is computed in float32, then cast).
        reuse_buffers: as `VectorEnv`.
        final_obs: as `VectorEnv`.

    Raises:
        ImportError: Gymnasium is not installed (the message names the extra).
        torch_sfa.errors.ArgumentError: a bad option, naming it.
    """

    def __init__(
        self,
        env: str | Callable[..., Any],
        num_envs: int,
        *,
        env_kwargs: Mapping[str, Any] | None = None,
        wrappers: Sequence[Callable[[Any], Any]] = (),
        driving_force: Callable[[Any], Sequence[float]] | None = None,
        driving_force_names: Sequence[str] = (),
        actions: ActionMap | None = None,
        grayscale: bool = True,
        crop: tuple[int, int, int, int] | None = None,
        resize: tuple[int, int] | None = None,
        resize_mode: str = "bilinear",
        frame_skip: int = 1,
        max_pool: bool = False,
        max_steps: int | None = None,
        vectorization: str = "sync",
        name: str | None = None,
        time_frame: bool = False,
        device: torch.device | str | None = None,
        seed: int | None = None,
        dtype: torch.dtype = torch.float32,
        reuse_buffers: bool = False,
        final_obs: bool = True,
    ) -> None:
        require_gymnasium()
        from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

        self.name = name or (env if isinstance(env, str) else getattr(env, "__name__", "env"))
        owner = self.name
        self.num_envs = check_int(owner, "num_envs", num_envs, 1)
        self.dtype = check_dtype(owner, dtype)
        self.compute_dtype = torch.float32 if dtype in HALF_DTYPES else dtype
        frame_skip = check_int(owner, "frame_skip", frame_skip, 1)
        if max_steps is not None:
            max_steps = check_int(owner, "max_steps", max_steps, 1)
        check_choice(owner, "vectorization", vectorization, VECTORIZATIONS)
        self.resize_mode = check_choice(owner, "resize_mode", resize_mode, RESIZE_MODES)
        self.driving_force_names = tuple(str(n) for n in driving_force_names)
        if driving_force is None and self.driving_force_names:
            why = "name columns of a driving_force function, and none was given"
            raise ArgumentError(owner, "driving_force_names", driving_force_names, why)
        self.time_frame = bool(time_frame)
        self.device = torch.device(device) if device is not None else torch.device("cpu")
        self.seed = seed
        self.params: Any = None  # the task params it was built from (a GymTask sets them)
        self.reuse_buffers = bool(reuse_buffers)
        self.final_obs = bool(final_obs)
        factory = functools.partial(
            _make_one,
            env,
            dict(env_kwargs or {}),
            tuple(wrappers),
            frame_skip,
            bool(max_pool),
            max_steps,
            driving_force,
        )
        vector = SyncVectorEnv if vectorization == "sync" else AsyncVectorEnv
        self.envs = vector([factory] * self.num_envs, autoreset_mode=AutoresetMode.SAME_STEP)
        try:
            self._setup_frames(self.envs.single_observation_space, grayscale, crop, resize)
            self._luma = torch.tensor(LUMA, dtype=torch.float64, device=self.device)
            space = self.envs.single_action_space
            self.actions = actions if actions is not None else default_action_map(space, owner)
            self.actions.check(space, owner)
        except BaseException:
            self.envs.close()
            raise
        self._buffers: list[Tensor] = []
        self._next_buffer = 0
        self._frame: Tensor | None = None
        self._prev: Tensor | None = None
        self._force: Tensor | None = None
        self._reset_once = False

    # ------------------------------------------------------------- frames
    def _setup_frames(
        self,
        space: Any,
        grayscale: bool,
        crop: tuple[int, int, int, int] | None,
        resize: tuple[int, int] | None,
    ) -> None:
        """Check the observation space and fix the torch pipeline's shapes."""
        owner = self.name
        shape = tuple(getattr(space, "shape", None) or ())
        if len(shape) not in (2, 3) or (len(shape) == 3 and shape[2] not in (1, 3, 4)):
            why = "must be images (H, W) or (H, W, C), C in 1, 3, 4 (e.g. AddRenderObservation)"
            raise ArgumentError(owner, "observation_space", space, why)
        dtype = np.dtype(space.dtype)
        if dtype == np.uint8:
            self._low, self._scale = 0.0, 1.0 / 255.0
        else:
            low, high = np.min(space.low), np.max(space.high)
            if not (np.issubdtype(dtype, np.floating) and np.isfinite([low, high]).all()):
                why = (
                    "must be uint8 or a float Box with finite bounds (frames are scaled to [0, 1])"
                )
                raise ArgumentError(owner, "observation_space", space, why)
            self._low, self._scale = float(low), 1.0 / float(high - low)
        h, w = shape[:2]
        channels = shape[2] if len(shape) == 3 else 1
        self._channels = channels if len(shape) == 3 else 0
        self.grayscale = bool(grayscale) or channels == 1
        if crop is not None:
            top, left, ch, cw = (int(v) for v in crop)
            if top < 0 or left < 0 or ch < 1 or cw < 1 or top + ch > h or left + cw > w:
                why = f"must be (top, left, height, width) inside the {h}x{w} frame"
                raise ArgumentError(owner, "crop", crop, why)
            self._crop: tuple[int, int, int, int] | None = (top, left, ch, cw)
            h, w = ch, cw
        else:
            self._crop = None
        if resize is not None:
            rh, rw = (int(v) for v in resize)
            if rh < 1 or rw < 1:
                raise ArgumentError(owner, "resize", resize, "must be (height, width) >= 1")
            self._resize: tuple[int, int] | None = (rh, rw) if (rh, rw) != (h, w) else None
            h, w = rh, rw
        else:
            self._resize = None
        self.frame_shape = (h, w)
        out_channels = 1 if self.grayscale else channels
        if out_channels > 1 and self.time_frame:
            why = "needs grayscale frames (the time frame stacks frames as channels)"
            raise ArgumentError(owner, "time_frame", True, why)
        self._frame_shape = (h, w) if out_channels == 1 else (h, w, out_channels)

    @property
    def observation_shape(self) -> tuple[int, ...]:
        return (2, *self._frame_shape) if self.time_frame else self._frame_shape

    def frames(self, obs: Any) -> Tensor:
        """Raw observations ``(N, H0, W0[, C])`` (numpy, or a sequence of arrays) -> the
        frames ``(N, *frame)`` in ``[0, 1]``, ``dtype``, on ``device``.

        The crop comes first (a view of the raw bytes), then one conversion to float and the
        scale; grayscale and the antialiased resize are convex combinations of pixels, so
        the frames stay in ``[0, 1]`` without a clamp."""
        raw = np.stack(obs) if isinstance(obs, (list, tuple)) else np.asarray(obs)
        x = torch.from_numpy(raw)
        if self._crop is not None:
            top, left, h, w = self._crop
            x = x[:, top : top + h, left : left + w]
        work = torch.float64 if self.compute_dtype == torch.float64 else torch.float32
        x = x.to(self.device, work)
        if self._low:
            x = x.sub_(self._low)
        x = x.mul_(self._scale)
        if self._channels and self.grayscale:
            if self._channels >= 3:
                x = x[..., :3] @ self._luma.to(work)
            else:
                x = x[..., 0]
        elif self._channels == 4:
            x = x[..., :3]
        if self._resize is not None:
            img = x[:, None] if x.ndim == 3 else x.permute(0, 3, 1, 2)
            if self.resize_mode == "area":
                img = F.interpolate(img, self._resize, mode="area")
            elif self.resize_mode == "max":
                img = F.adaptive_max_pool2d(img, self._resize)
            else:
                img = F.interpolate(img, self._resize, mode="bilinear", antialias=True)
            x = img[:, 0] if x.ndim == 3 else img.permute(0, 2, 3, 1)
        return x.to(self.dtype)

    # -------------------------------------------------------------- API
    @property
    def driving_force(self) -> Tensor:
        """``(B, F)`` driving force of the current states (names in ``driving_force_names``)."""
        self._require_reset()
        return self._force

    def _forces(self, info: Mapping[str, Any]) -> Tensor:
        """The ``(B, F)`` driving force that ``gym_wrappers.DrivingForceInfo`` put in the
        vector env's ``info`` (``(B, 0)`` without a driving-force function)."""
        f = np.asarray(info["driving_force"], dtype=np.float32)
        f = torch.as_tensor(f, device=self.device)
        if f.shape != (self.num_envs, len(self.driving_force_names)):
            why = f"must give {len(self.driving_force_names)} values ({self.driving_force_names})"
            raise ArgumentError(self.name, "driving_force", tuple(f.shape[1:]), why)
        return f.to(self.compute_dtype)

    @torch.no_grad()
    def reset(
        self, seed: int | None = None, *, start_groups: Tensor | None = None
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Start a new episode in every env; ``seed`` (or, on the first reset, the
        constructor's) seeds env i with ``seed + i``. ``start_groups`` (``(B,)`` group ids,
        as ``VectorEnv.reset``): env i is seeded with ``seed + start_groups[i]`` instead, so
        the envs of a group start alike and draw alike (sticky actions included); it needs
        a seed."""
        if seed is None and not self._reset_once:
            seed = self.seed
        self._reset_once = True
        if start_groups is None:
            obs, info = self.envs.reset(seed=None if seed is None else int(seed))
        else:
            groups = check_groups(f"{self.name}.reset", start_groups, self.num_envs)
            if seed is None:
                why = "needs a seed: a group's envs start alike only when seeded alike"
                raise ArgumentError(f"{self.name}.reset", "start_groups", "seed=None", why)
            obs, info = self.envs.reset(seed=[int(seed) + g for g in groups.tolist()])
        self._frame = self._store(self.frames(obs))
        self._prev = self._frame
        self._force = self._forces(info)
        starts = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        return self._obs(), {"episode_starts": starts}

    @torch.no_grad()
    def step(
        self, action: Tensor, active: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor, Tensor, dict[str, Tensor]]:
        """One agent step of every env (see ``VectorEnv.step``; ``active``: the module
        docstring)."""
        self._require_reset()
        owner = f"{self.name}.step"
        action = check_action(owner, action, self.num_envs, self.device, self.compute_dtype)
        active = check_active(owner, active, self.num_envs, self.device)
        obs, reward, terminated, truncated, info = self.envs.step(self.actions(action))
        frame = self.frames(obs)
        force = self._forces(info)
        reward = torch.as_tensor(np.asarray(reward), device=self.device).to(self.compute_dtype)
        terminated = torch.as_tensor(np.asarray(terminated), device=self.device)
        truncated = torch.as_tensor(np.asarray(truncated), device=self.device)
        if active is not None:
            reward = torch.where(active, reward, 0.0)
            terminated, truncated = terminated & active, truncated & active
            frame = torch.where(active.view(-1, *[1] * (frame.ndim - 1)), frame, self._frame)
            force = torch.where(active[:, None], force, self._force)
        done = terminated | truncated
        before = self._frame
        self._frame = self._store(frame)
        if self.time_frame:
            prev = torch.where(done[:, None, None], self._frame, before)
            self._prev = (
                prev if active is None else torch.where(active[:, None, None], prev, self._prev)
            )
        self._force = force
        out, info_out = self._obs(), {"episode_starts": done}
        if self.final_obs and bool(done.any()):
            info_out.update(self._finals(out, done, info, before))
        return out, reward, terminated, truncated, info_out

    def _finals(
        self, obs: Tensor, done: Tensor, info: Mapping[str, Any], before: Tensor
    ) -> dict[str, Tensor]:
        """``final_obs`` / ``final_driving_force`` of the envs whose episode ended."""
        rows = done.nonzero().squeeze(1)
        idx = rows.cpu().numpy()
        last = self.frames([info["final_obs"][i] for i in idx])
        final_obs = obs.clone()
        final_obs[rows] = torch.stack((last, before[rows]), 1) if self.time_frame else last
        force = self._force.clone()
        if self.driving_force_names:
            ended = np.stack([info["final_info"]["driving_force"][i] for i in idx])
            force[rows] = torch.as_tensor(ended, device=self.device).to(force.dtype)
        return {"final_obs": final_obs, "_final_obs": done, "final_driving_force": force}

    def close(self) -> None:
        """Close the Gymnasium envs (worker processes with ``vectorization="async"``)."""
        self.envs.close()

    def __enter__(self) -> GymnasiumEnv:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------ helpers
    def _store(self, frame: Tensor) -> Tensor:
        if not self.reuse_buffers:
            return frame
        if not self._buffers:
            self._buffers = [torch.empty_like(frame) for _ in range(3)]
        buf = self._buffers[self._next_buffer]
        self._next_buffer = (self._next_buffer + 1) % len(self._buffers)
        return buf.copy_(frame)

    def _obs(self) -> Tensor:
        if self.time_frame:
            return torch.stack((self._frame, self._prev), dim=1)
        return self._frame

    def _require_reset(self) -> None:
        if self._frame is None:
            raise RuntimeError(f"{self.name}: call reset() before step() or reading the state")

    def __repr__(self) -> str:
        return (
            f"GymnasiumEnv({self.name!r}, num_envs={self.num_envs}, frame={self._frame_shape}, "
            f"actions={self.actions}, device={self.device})"
        )
