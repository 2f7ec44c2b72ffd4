"""Collect training sequences for the SFA phase with a random-walk policy (thesis 3.2).

A policy is any callable ``policy(obs, env) -> action`` with ``obs`` the current
observation ``(B, *env.observation_shape)`` and ``action`` ``(B,)`` floats in
``[-1, 1]``. ``RandomWalk`` is the default.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from torch_sfa.seeding import seeded_generator

from .base import VectorEnv
from .checks import check_int, check_number

Policy = Callable[[Tensor, VectorEnv], Tensor]


class RandomWalk:
    """Persistent random action: an Ornstein-Uhlenbeck process with random re-targets.

    ``a <- a + rate * (target - a) + noise * N(0, 1)``, clamped to ``[-1, 1]``; each
    step, with probability ``retarget_prob`` an environment draws a new ``target``
    uniformly from ``[-1, 1]``. The action stays correlated for about
    ``1 / retarget_prob`` steps, so the paddle runs into both walls and sweeps the
    whole height (a white-noise action would only jitter around the middle), and the
    cart is pushed steadily one way or jerked back, which tips the pole over the
    full range of angles. The noise term adds all the small, fast transitions.
    It holds its own generator, so it does not disturb the environment's.

    Args:
        rate: how fast the action follows its target, in (0, 1].
        noise: the std of the Gaussian term.
        retarget_prob: the per-step probability of a new target, in [0, 1].
        seed: seed of the walk's generator.
    """

    def __init__(
        self,
        *,
        rate: float = 0.3,
        noise: float = 0.3,
        retarget_prob: float = 0.05,
        seed: int | None = None,
    ) -> None:
        check_number("RandomWalk", "rate", rate, positive=True, maximum=1.0)
        check_number("RandomWalk", "noise", noise)
        check_number("RandomWalk", "retarget_prob", retarget_prob, maximum=1.0)
        self.rate, self.noise, self.retarget_prob = rate, noise, retarget_prob
        self.seed = seed
        self.generator: torch.Generator | None = None
        self.action: Tensor | None = None
        self.target: Tensor | None = None

    def reset(self, num_envs: int, device: torch.device, dtype: torch.dtype) -> None:
        """Start from action 0 with fresh uniform targets (reseeding if a seed was given)."""
        self.generator = seeded_generator(self.seed, device)
        self.action = torch.zeros(num_envs, device=device, dtype=dtype)
        self.target = self._uniform(num_envs, device, dtype)

    def _uniform(self, n: int, device: torch.device, dtype: torch.dtype) -> Tensor:
        u = torch.rand(n, generator=self.generator, device=device, dtype=dtype)
        return 2.0 * u - 1.0

    def __call__(self, obs: Tensor, env: VectorEnv) -> Tensor:
        b, device, dtype = env.num_envs, env.device, env.dtype
        if self.action is None or self.action.shape[0] != b or self.action.device != device:
            self.reset(b, device, dtype)
        assert self.action is not None and self.target is not None
        switch = torch.rand(b, generator=self.generator, device=device) < self.retarget_prob
        self.target = torch.where(switch, self._uniform(b, device, dtype), self.target)
        eps = torch.randn(b, generator=self.generator, device=device, dtype=dtype)
        a = self.action + self.rate * (self.target - self.action) + self.noise * eps
        self.action = a.clamp_(-1.0, 1.0)
        return self.action.clone()


@dataclass
class Collected:
    """Sequences from ``collect``; ``B`` environments, ``T`` steps.

    - ``frames`` ``(B, T, D)``: observation at time t, flattened (``D = H * W``, or
      ``2 * H * W`` with the time frame).
    - ``driving_force`` ``(B, T, F)``: the state that produced ``frames[:, t]``.
    - ``actions`` ``(B, T)``: the action taken after seeing ``frames[:, t]``.
    - ``rewards`` ``(B, T)``: the reward of that action.
    - ``episode_starts`` ``(B, T)`` bool: ``frames[:, t]`` is the first frame of an
      episode (always at ``t = 0``, and after every auto-reset).
    """

    frames: Tensor
    driving_force: Tensor
    actions: Tensor
    rewards: Tensor
    episode_starts: Tensor


@torch.no_grad()
def collect(
    env: VectorEnv, steps: int, policy: Policy | None = None, *, seed: int | None = None
) -> Collected:
    """Reset ``env`` (with ``seed``) and run ``policy`` for ``steps`` steps.

    ``policy=None`` uses ``RandomWalk(seed=...)``, seeded from ``seed`` (``seed + 1``)
    so that a seeded collection repeats exactly.

    Args:
        env: a `VectorEnv` or a `GymnasiumEnv` of B environments.
        steps: T, the steps recorded per environment.
        policy: ``policy(obs, env) -> (B,)`` actions in [-1, 1]; None: a `RandomWalk`.
        seed: seeds the env's reset and the default walk; None is not reproducible.

    Returns:
        A `Collected` of ``(B, T, ...)`` tensors on the env's device.

    Examples:
        ```python
        from torch_sfa.envs import Pong, collect

        data = collect(Pong(8, image_size=10), 200, seed=0)
        assert data.frames.shape == (8, 200, 100)  # (B, T, H*W)
        assert data.driving_force.shape == (8, 200, 5)
        assert bool(data.episode_starts[:, 0].all())  # every sequence starts an episode
        ```
    """
    check_int("collect", "steps", steps, 1)
    if policy is None:
        policy = RandomWalk(seed=None if seed is None else seed + 1)
    b, dev = env.num_envs, env.device
    d = math.prod(env.observation_shape)
    f = len(env.driving_force_names)
    frames = torch.empty(b, steps, d, device=dev, dtype=env.dtype)
    force = torch.empty(b, steps, f, device=dev, dtype=env.dtype)
    actions = torch.empty(b, steps, device=dev, dtype=env.dtype)
    rewards = torch.empty(b, steps, device=dev, dtype=env.dtype)
    starts = torch.empty(b, steps, device=dev, dtype=torch.bool)
    obs, info = env.reset(seed=seed)
    final_obs, env.final_obs = env.final_obs, False  # not read here: skip its copies
    try:
        for t in range(steps):
            frames[:, t] = obs.reshape(b, d)
            force[:, t] = env.driving_force
            starts[:, t] = info["episode_starts"]
            action = torch.as_tensor(policy(obs, env), device=dev, dtype=env.dtype)
            obs, reward, _, _, info = env.step(action)
            actions[:, t] = action
            rewards[:, t] = reward
    finally:
        env.final_obs = final_obs
    return Collected(frames, force, actions, rewards, starts)
