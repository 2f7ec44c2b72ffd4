"""A tiny deterministic vector env following the contract of docs/interfaces.md."""

from __future__ import annotations

import torch
from torch import Tensor


class TinyEnv:
    """Env i runs episodes of ``lengths[i]`` steps from ``starts[i]``; obs is (B, 2, 3).

    reward = 1 - (pos + action)^2 + 0.1 t; same-step auto-reset; inactive envs frozen.
    Counts every step call per env in ``stepped`` so tests can see what was stepped.
    """

    def __init__(self, lengths: Tensor, starts: Tensor) -> None:
        self.lengths = torch.as_tensor(lengths, dtype=torch.int64)
        self.starts = torch.as_tensor(starts, dtype=torch.float32)
        self.num_envs = len(self.lengths)
        self.device = torch.device("cpu")
        self.observation_shape = (2, 3)
        self.driving_force_names = ("pos", "t")
        self.last_seed = None
        self.stepped = torch.zeros(self.num_envs, dtype=torch.int64)

    def _obs(self) -> Tensor:
        obs = torch.full((self.num_envs, 2, 3), 0.5)
        obs[:, 0, 0] = self.pos
        obs[:, 1, 2] = self.t / 10
        return obs

    @property
    def driving_force(self) -> Tensor:
        return torch.stack([self.pos, self.t.float()], dim=1)

    def reset(self, seed: int | None = None):
        self.last_seed = seed
        self.pos = self.starts.clone()
        self.t = torch.zeros(self.num_envs, dtype=torch.int64)
        return self._obs(), {"episode_starts": torch.ones(self.num_envs, dtype=torch.bool)}

    def step(self, action: Tensor, active: Tensor | None = None):
        assert action.shape == (self.num_envs,)
        if active is None:
            active = torch.ones(self.num_envs, dtype=torch.bool)
        self.stepped += active
        reward = torch.where(active, 1 - (self.pos + action) ** 2 + 0.1 * self.t, 0.0)
        pos = torch.where(active, 0.9 * self.pos + 0.1 * action, self.pos)
        t = torch.where(active, self.t + 1, self.t)
        terminated = active & (t >= self.lengths)
        self.pos = torch.where(terminated, self.starts, pos)
        self.t = torch.where(terminated, 0, t)
        truncated = torch.zeros_like(terminated)
        return self._obs(), reward, terminated, truncated, {"episode_starts": terminated}
