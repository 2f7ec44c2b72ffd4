"""A Pong random walk that returns some of the balls, so the SFA data holds rallies.

The plain ``RandomWalk`` misses most balls: every episode restarts the ball at the
centre heading for the paddle, so the left half of the court is seen far more often
than the right half, and the slowest ball-x feature comes out kinked (flat on the
left, steep on the right) with a linear r near 0.87-0.89 to ball x. The thesis asks
of the SFA-phase policy that it "include most possible state transitions"
(section 3.2); the rally states (ball going right, bouncing on the back wall,
coming back) are among them. ``AimedWalk`` keeps the random walk's paddle motion,
but on a fraction ``aim_prob`` of the ball's approaches it steers the paddle to
where the ball will cross the paddle face, off by a random ``aim_spread`` so hits
land all along the paddle. Between aimed approaches the paddle wanders as before,
so the paddle stays only weakly correlated with the ball (r about 0.2). With
``aim_lead`` the paddle aims just in time: only from the step at which it must start
moving to get there (its distance over its speed) plus ``aim_lead`` steps, so it wanders
for most of an aimed approach too (`just_in_time`).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from torch_sfa.seeding import seeded_generator

from .base import VectorEnv
from .checks import check_dynamics, check_number
from .collect import RandomWalk
from .pong import PONG, intercept_y, steps_to_face


class AimedWalk:
    """``RandomWalk`` for Pong that aims at the ball on a fraction of its approaches.

    Each time a ball starts heading for the paddle (after a reset or after the back
    wall), an environment decides with probability ``aim_prob`` to aim this time and
    draws an offset uniform in ``[-aim_spread, aim_spread]`` units. While it aims and
    the ball approaches, the action is the fastest move towards ``intercept_y +
    offset`` (``clamp(distance / paddle_speed, -1, 1)``); otherwise it is the random
    walk's action. An offset within half the paddle length (10 units by default)
    still hits whenever the paddle can get there in time. Holds its own generator.

    Args:
        walk: the `RandomWalk` used while not aiming.
        aim_prob: the share of approaches it aims at, in [0, 1].
        aim_spread: the largest aiming offset, in Pong units.
        aim_lead: aim only in the last steps of an approach: while the ball's steps to
            the paddle face are at most the paddle's steps to the target plus this many
            (`just_in_time`); None: the whole approach.
        seed: seed of the aiming draws.
    """

    def __init__(
        self,
        walk: RandomWalk,
        *,
        aim_prob: float = 0.2,
        aim_spread: float = 10.0,
        aim_lead: float | None = None,
        seed: int | None = None,
    ) -> None:
        check_number("AimedWalk", "aim_prob", aim_prob, maximum=1.0)
        check_number("AimedWalk", "aim_spread", aim_spread)
        self.walk, self.aim_prob, self.aim_spread, self.seed = walk, aim_prob, aim_spread, seed
        self.aim_lead = check_lead("AimedWalk", aim_lead)
        self.generator: torch.Generator | None = None
        self.aiming: Tensor | None = None
        self.offset: Tensor | None = None
        self.was_approaching: Tensor | None = None

    def reset(self, num_envs: int, device: torch.device, dtype: torch.dtype) -> None:
        """No environment aims yet (reseeding if a seed was given)."""
        self.generator = seeded_generator(self.seed, device)
        self.aiming = torch.zeros(num_envs, device=device, dtype=torch.bool)
        self.offset = torch.zeros(num_envs, device=device, dtype=dtype)
        self.was_approaching = torch.zeros(num_envs, device=device, dtype=torch.bool)

    def __call__(self, obs: Tensor, env: VectorEnv) -> Tensor:
        check_dynamics("AimedWalk", env, PONG, "aims at Pong's ball")
        action = self.walk(obs, env)
        b, device, dtype = env.num_envs, env.device, env.dtype
        if self.aiming is None or self.aiming.shape[0] != b or self.aiming.device != device:
            self.reset(b, device, dtype)
        assert self.aiming is not None and self.offset is not None
        assert self.was_approaching is not None
        state, p = env.state, env.params
        approaching = state.dir_x < 0
        new_approach = approaching & (~self.was_approaching | (state.steps == 0))
        draw = torch.rand(b, generator=self.generator, device=device) < self.aim_prob
        spread = torch.rand(b, generator=self.generator, device=device, dtype=dtype)
        self.aiming = torch.where(new_approach, draw, self.aiming)
        self.offset = torch.where(new_approach, (2.0 * spread - 1.0) * self.aim_spread, self.offset)
        self.was_approaching = approaching
        target = intercept_y(state, p) + self.offset
        speed = max(p.paddle_speed, 1e-9)
        aimed = ((target - state.paddle_y) / speed).clamp(-1.0, 1.0)
        aiming = approaching & self.aiming
        if self.aim_lead is not None:
            gap = target - state.paddle_y
            aiming = aiming & just_in_time(steps_to_face(state, p), gap, speed, self.aim_lead)
        return torch.where(aiming, aimed.to(action.dtype), action)


def check_lead(owner: str, aim_lead: Any) -> float | None:
    """``aim_lead``: None (aim for the whole approach) or a finite number >= 0."""
    return None if aim_lead is None else check_number(owner, "aim_lead", aim_lead)


def just_in_time(steps: Tensor, gap: Tensor, speed: float, lead: float) -> Tensor:
    """Whether to aim now: the ball reaches the paddle face in ``steps`` agent steps, the
    paddle is ``gap`` from its target and moves at most ``speed`` per step, so it must be
    moving by ``steps = |gap| / speed``; ``lead`` steps earlier than that."""
    return steps <= gap.abs() / speed + lead
