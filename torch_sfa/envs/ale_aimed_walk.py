"""``AleAimedWalk``: the ALE Pong form of ``AimedWalk``, read from the console's RAM.

As on the synthetic Pong, a random policy misses nearly every ball: a third of its frames
have no ball in play (between points), and the ball is seen going one way only. On a
fraction ``aim_prob`` of the ball's approaches the paddle instead goes to where the ball
will cross its face (extrapolated from the ball's last step, reflected at the walls, as
``AimedWalk`` does with `pong.intercept_y`) + a random offset in ``[-aim_spread,
aim_spread]`` pixels, so rallies come into the data; between them the paddle wanders as
the random walk drives it (docs/results.md has what it buys). Going to the crossing
point, not following the ball, keeps the paddle's height apart from the ball's; with
``aim_lead`` (as `AimedWalk`'s) it goes there just in time and wanders before.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from torch_sfa.seeding import seeded_generator

from .aimed_walk import check_lead, just_in_time
from .ale_pong import (
    DRIVING_FORCE_NAMES,
    PADDLE_FACE_X,
    PADDLE_TO_BALL,
    PIXELS_PER_ACTION,
    WALLS_Y,
)
from .checks import check_number
from .collect import RandomWalk
from .pong import fold

_COL = {name: i for i, name in enumerate(DRIVING_FORCE_NAMES)}


class AleAimedWalk:
    """``RandomWalk`` for ALE Pong that meets the ball on a fraction of its approaches.

    An approach starts when the ball in play starts moving towards the player (``ball_x``
    growing; RAM units are pixels); an env then aims with probability ``aim_prob`` at
    ``crossing + offset`` (offset uniform in ``[-aim_spread, aim_spread]``) until the
    approach ends, where ``crossing`` is the ball's y at ``PADDLE_FACE_X`` if it keeps its
    last step's velocity, folded into ``WALLS_Y``: action
    ``clamp((paddle - target) / PIXELS_PER_ACTION, -1, 1)`` (up is positive; the paddle's
    RAM y is its top, ``PADDLE_TO_BALL`` pixels above the line of a centred ball). With
    ``aim_lead``, only while the ball's steps to the face are at most
    ``|paddle - target| / PIXELS_PER_ACTION + aim_lead`` (`just_in_time`). Holds its own
    generator."""

    def __init__(
        self,
        walk: RandomWalk,
        *,
        aim_prob: float = 0.2,
        aim_spread: float = 8.0,
        aim_lead: float | None = None,
        seed: int | None = None,
    ) -> None:
        check_number("AleAimedWalk", "aim_prob", aim_prob, maximum=1.0)
        check_number("AleAimedWalk", "aim_spread", aim_spread)
        self.walk, self.aim_prob, self.aim_spread, self.seed = walk, aim_prob, aim_spread, seed
        self.aim_lead = check_lead("AleAimedWalk", aim_lead)
        self.generator: torch.Generator | None = None
        self.aiming: Tensor | None = None
        self.offset: Tensor | None = None
        self.last_x: Tensor | None = None
        self.last_y: Tensor | None = None
        self.was_approaching: Tensor | None = None

    def reset(self, num_envs: int, device: torch.device, dtype: torch.dtype) -> None:
        """No env aims yet (reseeding if a seed was given)."""
        self.generator = seeded_generator(self.seed, device)
        self.aiming = torch.zeros(num_envs, device=device, dtype=torch.bool)
        self.offset = torch.zeros(num_envs, device=device, dtype=dtype)
        self.last_x = torch.full((num_envs,), float("inf"), device=device, dtype=dtype)
        self.last_y = torch.zeros(num_envs, device=device, dtype=dtype)
        self.was_approaching = torch.zeros(num_envs, device=device, dtype=torch.bool)

    def __call__(self, obs: Tensor, env: Any) -> Tensor:
        names = tuple(getattr(env, "driving_force_names", ()))
        if names != DRIVING_FORCE_NAMES:
            raise TypeError(f"AleAimedWalk: needs ALE Pong's driving force, got {names}")
        action = self.walk(obs, env)
        b, device, dtype = env.num_envs, env.device, action.dtype
        if self.aiming is None or self.aiming.shape[0] != b or self.aiming.device != device:
            self.reset(b, device, dtype)
        assert self.aiming is not None and self.offset is not None and self.last_x is not None
        assert self.was_approaching is not None and self.last_y is not None
        force = env.driving_force.to(dtype)
        x, in_play = force[:, _COL["ball_x"]], force[:, _COL["ball_in_play"]] > 0
        y = force[:, _COL["ball_y"]]
        approaching = in_play & (x > self.last_x)  # the first frame of a serve is not
        # where the ball crosses the paddle face at its last step's velocity (approaching:
        # the last step was in play, so last_x and last_y are the ball's)
        vx = torch.where(approaching, x - self.last_x, torch.ones_like(x))
        steps = ((PADDLE_FACE_X - x) / vx).clamp(min=0.0)
        crossing, _ = fold(y + steps * (y - self.last_y), *WALLS_Y)
        new = approaching & ~self.was_approaching
        draw = torch.rand(b, generator=self.generator, device=device) < self.aim_prob
        spread = torch.rand(b, generator=self.generator, device=device, dtype=dtype)
        self.offset = torch.where(new, (2.0 * spread - 1.0) * self.aim_spread, self.offset)
        self.aiming = torch.where(new, draw, self.aiming & approaching)
        self.was_approaching = approaching
        self.last_x = torch.where(in_play, x, torch.full_like(x, float("inf")))
        self.last_y = y
        target = crossing - PADDLE_TO_BALL + self.offset
        gap = force[:, _COL["paddle_y"]] - target
        aimed = (gap / PIXELS_PER_ACTION).clamp(-1.0, 1.0)
        aiming = self.aiming
        if self.aim_lead is not None:
            aiming = aiming & just_in_time(steps, gap, PIXELS_PER_ACTION, self.aim_lead)
        return torch.where(aiming, aimed, action)
