"""The per-env Gymnasium wrappers of ``GymnasiumEnv`` (imported only where gymnasium is:
the optional ``atari`` extra). Each runs inside the env's process, so the async vector
env needs nothing but a picklable factory."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import MaxAndSkipObservation, TimeLimit


class RepeatAction(gym.Wrapper):
    """Frame skip without max-pooling: the action ``skip`` times, rewards summed, stopping
    where the episode ends (Gymnasium's own skip wrapper always max-pools)."""

    def __init__(self, env: gym.Env, skip: int) -> None:
        super().__init__(env)
        self.skip = skip

    def step(self, action: Any) -> Any:
        total = 0.0
        for _ in range(self.skip):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, info


class DrivingForceInfo(gym.Wrapper):
    """``info["driving_force"]``: ``fn(env.unwrapped)`` after every reset and step, so the
    vector env gathers it like any info (and its ``final_info`` keeps an ended episode's)."""

    def __init__(self, env: gym.Env, fn: Callable[[Any], Sequence[float]] | None) -> None:
        super().__init__(env)
        self.fn = fn

    def _force(self) -> np.ndarray:
        if self.fn is None:
            return np.zeros(0, np.float32)
        return np.asarray(self.fn(self.env.unwrapped), dtype=np.float32).reshape(-1)

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        info["driving_force"] = self._force()
        return obs, info

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["driving_force"] = self._force()
        return obs, reward, terminated, truncated, info


def make_wrapped(
    env: str | Callable[..., Any],
    env_kwargs: Mapping[str, Any],
    wrappers: Sequence[Callable[[Any], Any]],
    frame_skip: int,
    max_pool: bool,
    max_steps: int | None,
    driving_force: Callable[[Any], Sequence[float]] | None,
) -> gym.Env:
    """One env: ``gymnasium.make(env, **env_kwargs)`` (or ``env(**env_kwargs)``), the user's
    ``wrappers``, frame skip (max-pooled with ``max_pool``), the step limit in agent steps,
    and the driving force in ``info``."""
    e = gym.make(env, **env_kwargs) if isinstance(env, str) else env(**env_kwargs)
    for wrap in wrappers:
        e = wrap(e)
    if frame_skip > 1:
        e = MaxAndSkipObservation(e, skip=frame_skip) if max_pool else RepeatAction(e, frame_skip)
    if max_steps is not None:
        e = TimeLimit(e, max_episode_steps=max_steps)
    return DrivingForceInfo(e, driving_force)
